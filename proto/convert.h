// Conversion between adit.v1 protobuf messages and the core / backend types, validating at the
// edge (docs/design.md: "the server converts protobuf to backend types at its edge, validating as it
// converts"). Every FromProto refuses non-finite numbers, out-of-range sizes and inconsistent
// fields with InvalidArgument whose message starts with the offending field's path, e.g.
// "submap.covariance: not symmetric positive-definite" or
// "submap.grid.cells: 1000 bytes for a 40x30 grid".
// Thread-safety: pure functions.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "adit/v1/common.pb.h"
#include "adit/v1/map_service.pb.h"
#include "backend/types/map_snapshot.h"
#include "core/occupancy_grid.h"
#include "core/pose2.h"
#include "core/submap.h"

namespace adit::proto_convert {

// Limits on what a client may upload. The defaults keep one submap well under the server's
// default maximum receive message size (32 MiB): 4 Mi cells (4 MiB) + 1 Mi points (8 MiB) +
// 100k scan poses (~3.5 MiB).
struct SubmapLimits {
  double min_resolution_m = 0.001;  // grid resolution must be in [min, max]
  double max_resolution_m = 10.0;
  int64_t max_grid_cells = int64_t{4} << 20;   // width * height (e.g. 2048 x 2048)
  int64_t max_points = int64_t{1} << 20;       // points_xy holds 2 floats per point
  int64_t max_scan_poses = 100000;
  int max_robot_name_length = 64;
  // Bounds on the coordinates a map is built from (finite is not enough: one submap 1e12 m
  // away makes every map of its component too large to draw at any resolution). A global map
  // at the coarsest resolution (10 m) within 64 Mi cells spans 80 km, so a submap's content
  // and the step between consecutive submaps are bounded well below that:
  double max_submap_extent_m = 1000;  // |x|, |y| in the submap frame: grid corners, scan poses, points
  double max_step_m = 1000;           // |x|, |y| of previous_from_this for index > 0
  double max_abs_position_m = 1e6;    // |x|, |y| of previous_from_this for index 0, local_pose

  // No limit at all: what the server restores stored submaps with (they passed validation when
  // they arrived; the limits may have been lowered since).
  static SubmapLimits Unlimited();
};

// The coordinate bounds above alone (FromProto checks them too): InvalidArgument naming the
// field, e.g. "submap.grid.geometry.origin_x_m: 1e+12 m is outside [-1000, 1000] m (...)".
// The server replays stored submaps through this to skip ones stored before the bounds existed.
absl::Status CheckCoordinateBounds(const adit::v1::Submap& in, const SubmapLimits& limits);

// The shortest text that reads back as exactly `v` ("10.0000001", not StrCat's "10"), for
// error messages that quote a refused value.
std::string ExactNumber(double v);

// Robot names: non-empty, at most `max_length` characters of [A-Za-z0-9_.-].
// `field` names the field in the error ("submap.robot", "robot", ...).
absl::Status ValidateRobotName(const std::string& name, const std::string& field,
                               int max_length = 64);

// --- Pose2 / TimedPose2 ---------------------------------------------------------------------
void ToProto(const core::Pose2& pose, adit::v1::Pose2* out);
void ToProto(const core::TimedPose2& pose, adit::v1::TimedPose2* out);
// InvalidArgument "<field>.x_m: not finite" etc.
absl::StatusOr<core::Pose2> FromProto(const adit::v1::Pose2& in, const std::string& field);
absl::StatusOr<core::TimedPose2> FromProto(const adit::v1::TimedPose2& in,
                                           const std::string& field);

// --- Matrix3 (row-major, 9 values) -----------------------------------------------------------
void ToProto(const Eigen::Matrix3d& m, adit::v1::Matrix3* out);
// Checks 9 finite values; with `require_spd` also symmetric positive-definite.
absl::StatusOr<Eigen::Matrix3d> FromProto(const adit::v1::Matrix3& in, const std::string& field,
                                          bool require_spd);

// --- Grid geometry and grids -----------------------------------------------------------------
void ToProto(const core::GridGeometry& geometry, adit::v1::GridGeometry* out);
// Finite origin, resolution in [limits.min_resolution_m, limits.max_resolution_m], width and
// height > 0 with width * height <= limits.max_grid_cells.
absl::StatusOr<core::GridGeometry> FromProto(const adit::v1::GridGeometry& in,
                                             const std::string& field,
                                             const SubmapLimits& limits);
// The Grid message (geometry + OccupancyGrid::ToBytes() cells).
void ToProto(const core::OccupancyGrid& grid, adit::v1::Grid* out);
absl::StatusOr<core::OccupancyGrid> FromProto(const adit::v1::Grid& in, const std::string& field,
                                              const SubmapLimits& limits,
                                              const core::OccupancyGridOptions& options = {});

// --- Submap ----------------------------------------------------------------------------------
void ToProto(const core::Submap& submap, const std::string& robot_name, adit::v1::Submap* out);
// Validates everything (see the file comment). The result's id.robot is 0: the server assigns
// the dense robot id; the robot's name is in.robot().
absl::StatusOr<core::Submap> FromProto(const adit::v1::Submap& in, const SubmapLimits& limits);

// --- Constraints -----------------------------------------------------------------------------
adit::v1::ConstraintType ToProto(backend::ConstraintType type);
adit::v1::ConstraintStatus ToProto(backend::ConstraintStatus status);
// The back-end's enums of a message's values; InvalidArgument naming `field` for UNSPECIFIED and
// for values this build does not know (a newer server's).
absl::StatusOr<backend::ConstraintType> FromProto(adit::v1::ConstraintType type, const std::string& field);
absl::StatusOr<backend::ConstraintStatus> FromProto(adit::v1::ConstraintStatus status,
                                                    const std::string& field);
// `from_robot` / `to_robot` are the names of constraint.from.robot / constraint.to.robot.
void ToProto(const backend::Constraint& constraint, const std::string& from_robot,
             const std::string& to_robot, adit::v1::GraphConstraint* out);

// --- Components ------------------------------------------------------------------------------
// A connected component of the pose graph (backend::MapSnapshot::robot_component): robots that
// share one map frame, named after its root (the robot with the smallest id). Poses of different
// components are in unrelated frames.

// Robot id → name (the server's SubmapStore names).
using RobotNamer = std::function<std::string(int32_t robot)>;

// The robots of `component` in `snapshot`, ascending id (empty when no robot of it has a submap).
std::vector<int32_t> RobotsOfComponent(const backend::MapSnapshot& snapshot, int32_t component);

// `component` = the name of the root of `robot`'s component, `joined_with` = the names of the
// other robots of that component (ascending id). A robot without a submap in `snapshot` is its own
// component, joined with none.
void SetComponent(const backend::MapSnapshot& snapshot, int32_t robot, const RobotNamer& name,
                  adit::v1::Trajectory* out);
void SetComponent(const backend::MapSnapshot& snapshot, int32_t robot, const RobotNamer& name,
                  adit::v1::RobotInfo* out);

}  // namespace adit::proto_convert
