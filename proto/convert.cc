#include "proto/convert.h"

#include <charconv>
#include <cmath>
#include <limits>

#include "absl/strings/str_cat.h"
#include "core/covariance.h"

namespace adit::proto_convert {
namespace {

absl::Status Invalid(const std::string& field, const std::string& what) {
  return absl::InvalidArgumentError(absl::StrCat(field, ": ", what));
}

absl::Status CheckFinite(double v, const std::string& field) {
  if (!std::isfinite(v)) return Invalid(field, "not finite");
  return absl::OkStatus();
}

// Sets the component fields of a Trajectory or a RobotInfo (the same two fields in both).
template <typename Message>
void SetComponentFields(const backend::MapSnapshot& snapshot, int32_t robot,
                        const RobotNamer& name, Message* out) {
  const int32_t component = snapshot.ComponentOf(robot);
  out->set_component(name(component));
  out->clear_joined_with();
  for (int32_t other : RobotsOfComponent(snapshot, component)) {
    if (other != robot) out->add_joined_with(name(other));
  }
}

absl::Status CheckBound(double v, double bound, const std::string& field, const char* frame) {
  if (std::abs(v) <= bound) return absl::OkStatus();
  return Invalid(field, absl::StrCat(ExactNumber(v), " m is outside [-", bound, ", ", bound,
                                     "] m (", frame, ")"));
}

}  // namespace

std::string ExactNumber(double v) {
  char text[32];
  const std::to_chars_result r = std::to_chars(text, text + sizeof(text), v);
  return std::string(text, r.ptr);
}

SubmapLimits SubmapLimits::Unlimited() {
  SubmapLimits wide;
  wide.min_resolution_m = 0;
  wide.max_resolution_m = std::numeric_limits<double>::max();
  wide.max_grid_cells = std::numeric_limits<int64_t>::max();
  wide.max_points = std::numeric_limits<int64_t>::max() / 4;
  wide.max_scan_poses = std::numeric_limits<int64_t>::max();
  wide.max_robot_name_length = std::numeric_limits<int>::max();
  wide.max_submap_extent_m = wide.max_step_m = wide.max_abs_position_m =
      std::numeric_limits<double>::infinity();
  return wide;
}

absl::Status CheckCoordinateBounds(const adit::v1::Submap& in, const SubmapLimits& limits) {
  constexpr const char* kSubmapFrame = "bound of a submap's own frame";
  const double extent = limits.max_submap_extent_m;
  const adit::v1::GridGeometry& g = in.grid().geometry();
  const std::pair<const char*, double> grid[] = {
      {"submap.grid.geometry.origin_x_m", g.origin_x_m()},
      {"submap.grid.geometry.origin_y_m", g.origin_y_m()},
      {"submap.grid.geometry (far corner x)", g.origin_x_m() + double(g.width()) * g.resolution_m()},
      {"submap.grid.geometry (far corner y)", g.origin_y_m() + double(g.height()) * g.resolution_m()}};
  for (const auto& [field, v] : grid) {
    if (auto s = CheckBound(v, extent, field, kSubmapFrame); !s.ok()) return s;
  }
  for (int i = 0; i < in.scan_poses_size(); ++i) {
    const adit::v1::Pose2& p = in.scan_poses(i).pose();
    const std::string field = absl::StrCat("submap.scan_poses[", i, "].pose");
    if (auto s = CheckBound(p.x_m(), extent, field + ".x_m", kSubmapFrame); !s.ok()) return s;
    if (auto s = CheckBound(p.y_m(), extent, field + ".y_m", kSubmapFrame); !s.ok()) return s;
  }
  for (int i = 0; i < in.points_xy_size(); ++i) {
    if (auto s = CheckBound(in.points_xy(i), extent, absl::StrCat("submap.points_xy[", i, "]"),
                            kSubmapFrame);
        !s.ok()) {
      return s;
    }
  }
  const bool first = in.index() == 0;
  const double step = first ? limits.max_abs_position_m : limits.max_step_m;
  const char* step_frame = first ? "bound of a position in the map frame"
                                 : "bound of the step from the previous submap";
  const adit::v1::Pose2& prev = in.previous_from_this();
  if (auto s = CheckBound(prev.x_m(), step, "submap.previous_from_this.x_m", step_frame); !s.ok()) {
    return s;
  }
  if (auto s = CheckBound(prev.y_m(), step, "submap.previous_from_this.y_m", step_frame); !s.ok()) {
    return s;
  }
  constexpr const char* kLocalFrame = "bound of a position in the robot's local frame";
  const double position = limits.max_abs_position_m;
  if (auto s = CheckBound(in.local_pose().x_m(), position, "submap.local_pose.x_m", kLocalFrame);
      !s.ok()) {
    return s;
  }
  return CheckBound(in.local_pose().y_m(), position, "submap.local_pose.y_m", kLocalFrame);
}

absl::Status ValidateRobotName(const std::string& name, const std::string& field,
                               int max_length) {
  if (name.empty()) return Invalid(field, "empty robot name");
  if (int64_t(name.size()) > max_length) {
    return Invalid(field, absl::StrCat("robot name longer than ", max_length, " characters"));
  }
  for (char c : name) {
    const bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
                    c == '_' || c == '.' || c == '-';
    if (!ok) return Invalid(field, "robot name may only contain [A-Za-z0-9_.-]");
  }
  return absl::OkStatus();
}

// --- Pose2 -----------------------------------------------------------------------------------

void ToProto(const core::Pose2& pose, adit::v1::Pose2* out) {
  out->set_x_m(pose.x());
  out->set_y_m(pose.y());
  out->set_theta_rad(pose.theta());
}

void ToProto(const core::TimedPose2& pose, adit::v1::TimedPose2* out) {
  out->set_time_s(pose.time_s);
  ToProto(pose.pose, out->mutable_pose());
}

absl::StatusOr<core::Pose2> FromProto(const adit::v1::Pose2& in, const std::string& field) {
  if (auto s = CheckFinite(in.x_m(), field + ".x_m"); !s.ok()) return s;
  if (auto s = CheckFinite(in.y_m(), field + ".y_m"); !s.ok()) return s;
  if (auto s = CheckFinite(in.theta_rad(), field + ".theta_rad"); !s.ok()) return s;
  return core::Pose2(in.x_m(), in.y_m(), in.theta_rad());
}

absl::StatusOr<core::TimedPose2> FromProto(const adit::v1::TimedPose2& in,
                                           const std::string& field) {
  if (auto s = CheckFinite(in.time_s(), field + ".time_s"); !s.ok()) return s;
  auto pose = FromProto(in.pose(), field + ".pose");
  if (!pose.ok()) return pose.status();
  return core::TimedPose2{in.time_s(), *pose};
}

// --- Matrix3 ---------------------------------------------------------------------------------

void ToProto(const Eigen::Matrix3d& m, adit::v1::Matrix3* out) {
  out->clear_values();
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) out->add_values(m(r, c));
  }
}

absl::StatusOr<Eigen::Matrix3d> FromProto(const adit::v1::Matrix3& in, const std::string& field,
                                          bool require_spd) {
  if (in.values_size() != 9) {
    return Invalid(field, absl::StrCat(in.values_size(), " values, expected 9 (row-major 3x3)"));
  }
  Eigen::Matrix3d m;
  for (int i = 0; i < 9; ++i) {
    if (!std::isfinite(in.values(i))) {
      return Invalid(absl::StrCat(field, ".values[", i, "]"), "not finite");
    }
    m(i / 3, i % 3) = in.values(i);
  }
  if (require_spd && !core::IsSymmetricPositiveDefinite(m)) {
    return Invalid(field, "not symmetric positive-definite");
  }
  return m;
}

// --- Grids -----------------------------------------------------------------------------------

void ToProto(const core::GridGeometry& geometry, adit::v1::GridGeometry* out) {
  out->set_resolution_m(geometry.resolution_m);
  out->set_origin_x_m(geometry.origin_m.x());
  out->set_origin_y_m(geometry.origin_m.y());
  out->set_width(geometry.width);
  out->set_height(geometry.height);
}

absl::StatusOr<core::GridGeometry> FromProto(const adit::v1::GridGeometry& in,
                                             const std::string& field,
                                             const SubmapLimits& limits) {
  const double res = in.resolution_m();
  if (!std::isfinite(res) || res <= 0 || res < limits.min_resolution_m ||
      res > limits.max_resolution_m) {
    return Invalid(field + ".resolution_m",
                   absl::StrCat("must be in [", limits.min_resolution_m, ", ",
                                limits.max_resolution_m, "], got ", ExactNumber(res)));
  }
  if (auto s = CheckFinite(in.origin_x_m(), field + ".origin_x_m"); !s.ok()) return s;
  if (auto s = CheckFinite(in.origin_y_m(), field + ".origin_y_m"); !s.ok()) return s;
  if (in.width() <= 0) return Invalid(field + ".width", absl::StrCat("must be > 0, got ", in.width()));
  if (in.height() <= 0) {
    return Invalid(field + ".height", absl::StrCat("must be > 0, got ", in.height()));
  }
  const int64_t cells = int64_t{in.width()} * int64_t{in.height()};
  if (cells > limits.max_grid_cells) {
    return Invalid(field, absl::StrCat(in.width(), "x", in.height(), " = ", cells,
                                       " cells, more than the limit of ", limits.max_grid_cells));
  }
  core::GridGeometry g;
  g.resolution_m = res;
  g.origin_m = Eigen::Vector2d(in.origin_x_m(), in.origin_y_m());
  g.width = in.width();
  g.height = in.height();
  return g;
}

void ToProto(const core::OccupancyGrid& grid, adit::v1::Grid* out) {
  ToProto(grid.geometry(), out->mutable_geometry());
  const std::vector<uint8_t> bytes = grid.ToBytes();
  out->set_cells(std::string(bytes.begin(), bytes.end()));
}

absl::StatusOr<core::OccupancyGrid> FromProto(const adit::v1::Grid& in, const std::string& field,
                                              const SubmapLimits& limits,
                                              const core::OccupancyGridOptions& options) {
  if (!in.has_geometry()) return Invalid(field + ".geometry", "missing");
  auto geometry = FromProto(in.geometry(), field + ".geometry", limits);
  if (!geometry.ok()) return geometry.status();
  const int64_t expected = int64_t{geometry->width} * geometry->height;
  if (int64_t(in.cells().size()) != expected) {
    return Invalid(field + ".cells", absl::StrCat(in.cells().size(), " bytes for a ",
                                                  geometry->width, "x", geometry->height, " grid"));
  }
  core::OccupancyGridOptions o = options;
  o.resolution_m = geometry->resolution_m;
  const std::vector<uint8_t> cells(in.cells().begin(), in.cells().end());
  return core::OccupancyGrid::FromBytes(o, *geometry, cells);
}

// --- Submap ----------------------------------------------------------------------------------

void ToProto(const core::Submap& submap, const std::string& robot_name, adit::v1::Submap* out) {
  out->Clear();
  out->set_robot(robot_name);
  out->set_index(submap.id.index);
  out->set_first_scan_time_s(submap.first_scan_time_s);
  out->set_last_scan_time_s(submap.last_scan_time_s);
  ToProto(submap.grid_geometry, out->mutable_grid()->mutable_geometry());
  out->mutable_grid()->set_cells(submap.grid_cells.DecodeToString());
  out->mutable_points_xy()->Reserve(int(2 * submap.points.size()));
  for (const core::Point2& p : submap.points) {
    out->add_points_xy(p.x());
    out->add_points_xy(p.y());
  }
  out->mutable_scan_poses()->Reserve(int(submap.scan_poses.size()));
  for (const core::TimedPose2& p : submap.scan_poses) ToProto(p, out->add_scan_poses());
  ToProto(submap.previous_from_this, out->mutable_previous_from_this());
  ToProto(submap.covariance, out->mutable_covariance());
  ToProto(submap.local_pose, out->mutable_local_pose());
}

absl::StatusOr<core::Submap> FromProto(const adit::v1::Submap& in, const SubmapLimits& limits) {
  if (auto s = ValidateRobotName(in.robot(), "submap.robot", limits.max_robot_name_length);
      !s.ok()) {
    return s;
  }
  if (in.index() < 0) {
    return Invalid("submap.index", absl::StrCat("must be >= 0, got ", in.index()));
  }
  core::Submap out;
  out.id.robot = 0;
  out.id.index = in.index();

  if (auto s = CheckFinite(in.first_scan_time_s(), "submap.first_scan_time_s"); !s.ok()) return s;
  if (auto s = CheckFinite(in.last_scan_time_s(), "submap.last_scan_time_s"); !s.ok()) return s;
  if (in.first_scan_time_s() > in.last_scan_time_s()) {
    return Invalid("submap.last_scan_time_s",
                   absl::StrCat("before first_scan_time_s (", ExactNumber(in.last_scan_time_s()),
                                " < ", ExactNumber(in.first_scan_time_s()), ")"));
  }
  out.first_scan_time_s = in.first_scan_time_s();
  out.last_scan_time_s = in.last_scan_time_s();

  // Grid.
  if (!in.has_grid() || !in.grid().has_geometry()) {
    return Invalid("submap.grid.geometry", "missing");
  }
  auto geometry = FromProto(in.grid().geometry(), "submap.grid.geometry", limits);
  if (!geometry.ok()) return geometry.status();
  const int64_t expected_cells = int64_t{geometry->width} * geometry->height;
  if (int64_t(in.grid().cells().size()) != expected_cells) {
    return Invalid("submap.grid.cells", absl::StrCat(in.grid().cells().size(), " bytes for a ",
                                                     geometry->width, "x", geometry->height,
                                                     " grid"));
  }
  out.grid_geometry = *geometry;
  out.grid_cells = core::GridCells(in.grid().cells());

  // Points.
  if (in.points_xy_size() % 2 != 0) {
    return Invalid("submap.points_xy",
                   absl::StrCat("odd number of values (", in.points_xy_size(), "), expected x, y pairs"));
  }
  if (int64_t(in.points_xy_size()) > 2 * limits.max_points) {
    return Invalid("submap.points_xy", absl::StrCat(in.points_xy_size() / 2,
                                                    " points, more than the limit of ",
                                                    limits.max_points));
  }
  out.points.reserve(size_t(in.points_xy_size() / 2));
  for (int i = 0; i < in.points_xy_size(); i += 2) {
    const float x = in.points_xy(i), y = in.points_xy(i + 1);
    if (!std::isfinite(x) || !std::isfinite(y)) {
      return Invalid(absl::StrCat("submap.points_xy[", std::isfinite(x) ? i + 1 : i, "]"),
                     "not finite");
    }
    out.points.emplace_back(x, y);
  }

  // Scan poses.
  if (in.scan_poses_size() == 0) return Invalid("submap.scan_poses", "empty");
  if (int64_t(in.scan_poses_size()) > limits.max_scan_poses) {
    return Invalid("submap.scan_poses", absl::StrCat(in.scan_poses_size(),
                                                     " poses, more than the limit of ",
                                                     limits.max_scan_poses));
  }
  out.scan_poses.reserve(size_t(in.scan_poses_size()));
  for (int i = 0; i < in.scan_poses_size(); ++i) {
    auto p = FromProto(in.scan_poses(i), absl::StrCat("submap.scan_poses[", i, "]"));
    if (!p.ok()) return p.status();
    out.scan_poses.push_back(*p);
  }

  // Sequential constraint and first guess.
  auto previous_from_this = FromProto(in.previous_from_this(), "submap.previous_from_this");
  if (!previous_from_this.ok()) return previous_from_this.status();
  out.previous_from_this = *previous_from_this;
  auto covariance = FromProto(in.covariance(), "submap.covariance", /*require_spd=*/true);
  if (!covariance.ok()) return covariance.status();
  out.covariance = *covariance;
  auto local_pose = FromProto(in.local_pose(), "submap.local_pose");
  if (!local_pose.ok()) return local_pose.status();
  out.local_pose = *local_pose;
  if (auto s = CheckCoordinateBounds(in, limits); !s.ok()) return s;
  return out;
}

// --- Constraints -----------------------------------------------------------------------------

adit::v1::ConstraintType ToProto(backend::ConstraintType type) {
  switch (type) {
    case backend::ConstraintType::kSequential: return adit::v1::CONSTRAINT_TYPE_SEQUENTIAL;
    case backend::ConstraintType::kLoopClosure: return adit::v1::CONSTRAINT_TYPE_LOOP_CLOSURE;
    case backend::ConstraintType::kInterRobot: return adit::v1::CONSTRAINT_TYPE_INTER_ROBOT;
    case backend::ConstraintType::kPrior: return adit::v1::CONSTRAINT_TYPE_PRIOR;
  }
  return adit::v1::CONSTRAINT_TYPE_UNSPECIFIED;
}

adit::v1::ConstraintStatus ToProto(backend::ConstraintStatus status) {
  switch (status) {
    case backend::ConstraintStatus::kActive: return adit::v1::CONSTRAINT_STATUS_ACTIVE;
    case backend::ConstraintStatus::kRejected: return adit::v1::CONSTRAINT_STATUS_REJECTED;
    case backend::ConstraintStatus::kCandidate: return adit::v1::CONSTRAINT_STATUS_CANDIDATE;
  }
  return adit::v1::CONSTRAINT_STATUS_UNSPECIFIED;
}

absl::StatusOr<backend::ConstraintType> FromProto(adit::v1::ConstraintType type, const std::string& field) {
  switch (type) {
    case adit::v1::CONSTRAINT_TYPE_SEQUENTIAL: return backend::ConstraintType::kSequential;
    case adit::v1::CONSTRAINT_TYPE_LOOP_CLOSURE: return backend::ConstraintType::kLoopClosure;
    case adit::v1::CONSTRAINT_TYPE_INTER_ROBOT: return backend::ConstraintType::kInterRobot;
    case adit::v1::CONSTRAINT_TYPE_PRIOR: return backend::ConstraintType::kPrior;
    default:
      return absl::InvalidArgumentError(absl::StrCat(field, ": unknown constraint type ", int(type)));
  }
}

absl::StatusOr<backend::ConstraintStatus> FromProto(adit::v1::ConstraintStatus status,
                                                    const std::string& field) {
  switch (status) {
    case adit::v1::CONSTRAINT_STATUS_ACTIVE: return backend::ConstraintStatus::kActive;
    case adit::v1::CONSTRAINT_STATUS_REJECTED: return backend::ConstraintStatus::kRejected;
    case adit::v1::CONSTRAINT_STATUS_CANDIDATE: return backend::ConstraintStatus::kCandidate;
    default:
      return absl::InvalidArgumentError(
          absl::StrCat(field, ": unknown constraint status ", int(status)));
  }
}

void ToProto(const backend::Constraint& constraint, const std::string& from_robot,
             const std::string& to_robot, adit::v1::GraphConstraint* out) {
  out->set_id(constraint.id.value);
  out->set_from_robot(from_robot);
  out->set_from_index(constraint.from.index);
  out->set_to_robot(to_robot);
  out->set_to_index(constraint.to.index);
  ToProto(constraint.from_to, out->mutable_from_to());
  ToProto(constraint.information, out->mutable_information());
  out->set_type(ToProto(constraint.type));
  out->set_status(ToProto(constraint.status));
  out->set_level(constraint.level);
  out->set_log_likelihood(constraint.log_likelihood);
  out->set_accept_cost(constraint.accept_cost);
}

// --- Components ------------------------------------------------------------------------------

std::vector<int32_t> RobotsOfComponent(const backend::MapSnapshot& snapshot, int32_t component) {
  std::vector<int32_t> robots;
  for (const auto& [robot, root] : snapshot.robot_component) {  // ascending robot id
    if (root == component) robots.push_back(robot);
  }
  return robots;
}

void SetComponent(const backend::MapSnapshot& snapshot, int32_t robot, const RobotNamer& name,
                  adit::v1::Trajectory* out) {
  SetComponentFields(snapshot, robot, name, out);
}

void SetComponent(const backend::MapSnapshot& snapshot, int32_t robot, const RobotNamer& name,
                  adit::v1::RobotInfo* out) {
  SetComponentFields(snapshot, robot, name, out);
}

}  // namespace adit::proto_convert
