// MapClient: the C++ client of an adit map server (adit.v1 RobotService and MapService).
// It connects to HOST:PORT (plain TCP, or TLS with a root certificate file), sends the bearer
// token as "authorization: Bearer TOKEN" metadata on every call, and gives every unary call a
// deadline (ClientOptions::rpc_timeout_s). Queries return plain C++ types (core::GridGeometry,
// core::OccupancyGrid, core::TimedPose2, ...); errors come back as absl::Status carrying the
// gRPC code (absl and gRPC codes are numerically equal) and the server's message.
// Submaps are streamed with SubmapUploader (client/submap_uploader.h), opened from a MapClient.
// Components: robots joined by active inter-robot constraints share one map frame (a connected
// component of the graph, named after its robot with the smallest id); poses of different
// components are in unrelated frames. Maps draw one component; trajectories, graph nodes and
// robots say which component they belong to (adit/v1/map_service.proto).
//
// Typical use:
//   ClientOptions options;  options.server = "127.0.0.1:50051";  options.token = "secret";
//   ASSIGN_OR_RETURN(auto client, MapClient::Connect(options));
//   ASSIGN_OR_RETURN(MapResult map, client->GetMap({.format = MapFormat::kPng}));
//
// Thread-safety: every method is safe to call from several threads at once (gRPC stubs and
// channels are thread-safe; MapClient holds no other mutable state).
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "backend/types/constraint.h"
#include "core/g2o_io.h"
#include "core/occupancy_grid.h"
#include "core/pose2.h"
#include "core/submap.h"

namespace grpc {
class Channel;
class ClientContext;
class Status;
}  // namespace grpc

namespace adit::client {

struct ClientOptions {
  std::string server;               // "HOST:PORT"
  std::string token;                // bearer token; empty = send no authorization metadata
  std::string tls_root_cert_file;   // PEM file of the server's CA; empty = plain TCP (no TLS)
  std::string tls_server_name;      // overrides the name checked against the certificate
  double rpc_timeout_s = 30;        // deadline of every unary call
  int max_receive_message_bytes = 256 << 20;  // maps can be large
  // gRPC's own reconnection backoff of the channel (a restarted server is found again within
  // about max_reconnect_backoff_s).
  double min_reconnect_backoff_s = 0.1;
  double max_reconnect_backoff_s = 2.0;

  absl::Status Validate() const;
};

struct RobotRegistration {
  std::string robot;
  int32_t robot_id = -1;
  int64_t next_submap_index = 0;  // number of submaps of this robot the server holds
};

struct FinishResult {
  int64_t submaps = 0;      // submaps of the robot in the server's graph
  uint64_t version = 0;     // snapshot version after the final optimisation
  double final_chi2 = 0;
  double optimize_s = 0;
};

struct RobotInfo {
  std::string robot;
  int32_t robot_id = -1;
  int64_t submaps = 0;
  std::string component;                 // root robot of its component (itself when alone)
  std::vector<std::string> joined_with;  // the other robots of its component
  int64_t submaps_in_graph = 0;          // of `submaps`, those in the server's graph
  int64_t submaps_queued = 0;            // stored, waiting for the graph (its backlog)
};

// The join of two robots as GetGraph reports it (proto/adit/v1/map_service.proto GraphJoin).
struct JoinInfo {
  std::string robot_a, robot_b;
  std::string component_a, component_b;
  std::string state;  // "pending", "accepted" or "revised"
  int32_t matches = 0;
  double spread_a_m = 0, spread_b_m = 0;
  double structure_ratio = 0;
};

enum class MapFormat { kGrid, kPng, kPgm };

// An axis-aligned box in the map frame.
struct Region {
  double min_x_m = 0, min_y_m = 0, max_x_m = 0, max_y_m = 0;
};

struct MapQuery {
  MapFormat format = MapFormat::kGrid;
  double resolution_m = 0;        // 0 = the server's default
  std::optional<Region> region;   // absent = the whole map
  // The component to draw: empty = the one with the most submaps; else this robot's component
  // (its submaps and those of the robots joined with it).
  std::string robot;
};

struct MapResult {
  uint64_t version = 0;           // snapshot version the map was made from
  core::GridGeometry geometry;    // resolution, origin (lower-left corner), size
  std::vector<uint8_t> cells;     // kGrid: OccupancyGrid::ToBytes() encoding, row-major from the bottom
  std::string image;              // kPng / kPgm: the encoded file (ROS map_server values)
  std::vector<std::string> robots;  // the robots drawn (the component's); empty: no submaps yet
  std::string component;          // root robot of the component drawn

  // The grid of a kGrid result (InvalidArgument if the cells do not match the geometry).
  absl::StatusOr<core::OccupancyGrid> ToOccupancyGrid() const;
};

// In the map frame of the robot's component.
struct RobotTrajectory {
  std::string robot;
  std::vector<core::TimedPose2> scan_poses;    // map_from_scan of every scan, in scan order
  std::vector<core::TimedPose2> submap_poses;  // map_from_submap (time = its first scan)
  std::string component;                       // root robot of its component
  std::vector<std::string> joined_with;        // the other robots of its component
};

struct TrajectoriesResult {
  uint64_t version = 0;
  std::vector<RobotTrajectory> trajectories;
};

// The component of `result` with the most submaps, ties to the one listed first: for the answer
// about every robot (listed in robot id order) that is the component GetMap draws without a
// robot. Empty when no trajectory has a submap.
std::string LargestComponent(const TrajectoriesResult& result);

// The robots of `component` in `result` (in its order) and their per-scan poses merged by
// timestamp (a stable merge: equal times keep the robots' order).
struct ComponentTrajectory {
  std::vector<std::string> robots;
  std::vector<core::TimedPose2> scan_poses;
};
ComponentTrajectory MergeComponent(const TrajectoriesResult& result, const std::string& component);

// The back-end's constraint enums (backend/types/constraint.h), not a mirror of them.
using backend::ConstraintStatus;
using backend::ConstraintType;
using backend::ToString;

struct GraphNode {
  std::string robot;
  int64_t index = 0;
  core::Pose2 map_from_submap;  // in the map frame of its component
  std::string component;        // root robot of its component
};

struct GraphConstraint {
  int64_t id = -1;
  std::string from_robot;
  int64_t from_index = 0;
  std::string to_robot;
  int64_t to_index = 0;
  core::Pose2 from_to;  // measured pose of `to` in the frame of `from` (g2o's Z_ij)
  Eigen::Matrix3d information = Eigen::Matrix3d::Identity();
  ConstraintType type = ConstraintType::kSequential;
  ConstraintStatus status = ConstraintStatus::kActive;
};

struct GraphResult {
  uint64_t version = 0;
  std::vector<GraphNode> nodes;
  std::vector<GraphConstraint> constraints;
  double final_chi2 = 0;
  double last_update_s = 0;
};

// A route request (MapService.PlanRoute): on `robot`'s component map, from `start` (default: the
// robot's latest pose) to the goal (any heading when goal_theta_rad is absent).
struct RouteQuery {
  std::string robot;
  std::optional<core::Pose2> start;
  double goal_x_m = 0, goal_y_m = 0;
  std::optional<double> goal_theta_rad;
  double go_ahead_m = 0;  // > 0: go ahead this far along the robot's recent direction instead
};

struct RouteResult {
  bool found = false;
  std::string reason;               // when !found
  std::vector<core::Pose2> path;    // start first, map frame of the robot's component
  std::vector<bool> reverse;        // per pose: reached driving in reverse
  double length_m = 0, cost = 0, seconds = 0, goal_radius_m = 0;
  uint64_t version = 0;
  core::Pose2 start, goal;
  double map_update_s = 0;        // part of `seconds` that brought the planner's map to `version`
  int64_t map_tiles_changed = 0;  // live-view tiles rewritten (-1: drawn from the submaps)
  int64_t map_blocks_changed = 0; // 16 x 16-cell blocks whose cost changed (-1: not known)
  int64_t cspace_tiles_built = 0; // C-space tiles built by the call
};

// The g2o view of a graph: one vertex per node with dense ids 0, 1, ... in (robot name, index)
// order, one edge per ACTIVE constraint (rejected and candidate ones are left out).
// `first_vertex_of_robot` (optional) receives the id of each robot's first node.
// InvalidArgument when an active constraint names a node that is not in the graph.
absl::StatusOr<core::PoseGraphFile> ToPoseGraphFile(
    const GraphResult& graph, std::vector<std::pair<std::string, int64_t>>* first_vertex_of_robot =
                                  nullptr);

// The absl::Status of a gRPC status: same code, same message.
absl::Status ToAbslStatus(const grpc::Status& status);

class SubmapUploader;
struct UploaderOptions;

class MapClient {
 public:
  // Creates the channel (it connects lazily: the first call reports an unreachable server).
  static absl::StatusOr<std::unique_ptr<MapClient>> Connect(const ClientOptions& options);
  // Over an existing channel (tests, in-process servers); options.server is informational.
  MapClient(std::shared_ptr<grpc::Channel> channel, ClientOptions options);
  ~MapClient();
  MapClient(const MapClient&) = delete;
  MapClient& operator=(const MapClient&) = delete;

  // Creates the robot if it is new; tells a (re)connecting robot where to resume.
  absl::StatusOr<RobotRegistration> RegisterRobot(const std::string& robot) const;
  // Waits until the server has every acknowledged submap of `robot` in its graph and has run a
  // full optimisation; `timeout_s` bounds the wait (the optimisation of a large map takes time).
  absl::StatusOr<FinishResult> FinishTrajectory(const std::string& robot, double timeout_s) const;
  absl::StatusOr<MapResult> GetMap(const MapQuery& query) const;
  // `robots` empty = every robot.
  absl::StatusOr<TrajectoriesResult> GetTrajectories(
      const std::vector<std::string>& robots = {}) const;
  absl::StatusOr<GraphResult> GetGraph() const;
  absl::StatusOr<std::vector<RobotInfo>> ListRobots() const;
  // Every robot pair's join (GetGraph with joins_only: no nodes or constraints on the wire).
  absl::StatusOr<std::vector<JoinInfo>> ListJoins() const;
  // One stored submap exactly as the server stored it (validated; id.robot is 0, the name is
  // `robot`).
  absl::StatusOr<core::Submap> GetSubmap(const std::string& robot, int64_t index) const;
  absl::StatusOr<RouteResult> PlanRoute(const RouteQuery& query) const;

  // Registers `robot` and opens its upload stream (client/submap_uploader.h). The uploader
  // shares this client's channel and does not need the MapClient to outlive it.
  absl::StatusOr<std::unique_ptr<SubmapUploader>> OpenUploader(
      const std::string& robot, const UploaderOptions& options) const;

  const ClientOptions& options() const { return options_; }
  const std::shared_ptr<grpc::Channel>& channel() const { return channel_; }
  // Adds the authorization metadata and, when timeout_s > 0, a deadline to `context`.
  void PrepareContext(grpc::ClientContext* context, double timeout_s) const;

 private:
  struct Stubs;
  std::shared_ptr<grpc::Channel> channel_;
  ClientOptions options_;
  std::unique_ptr<Stubs> stubs_;
};

}  // namespace adit::client
