#include "client/map_client.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <fstream>
#include <map>
#include <sstream>
#include <tuple>
#include <utility>

#include <grpcpp/grpcpp.h>

#include "absl/strings/str_cat.h"
#include "adit/v1/map_service.grpc.pb.h"
#include "adit/v1/robot_service.grpc.pb.h"
#include "client/submap_uploader.h"
#include "proto/convert.h"

namespace adit::client {
namespace {

int Milliseconds(double seconds) {
  return int(std::clamp(seconds * 1000.0, 1.0, 3.6e6));
}

absl::StatusOr<std::string> ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::NotFoundError(absl::StrCat("cannot read ", path));
  std::stringstream buffer;
  buffer << in.rdbuf();
  return buffer.str();
}

// Geometry of a map answer. Unlike a submap's, a global map may be empty (0 x 0) and large.
absl::StatusOr<core::GridGeometry> GeometryFromProto(const v1::GridGeometry& in) {
  core::GridGeometry g;
  g.resolution_m = in.resolution_m();
  g.origin_m = {in.origin_x_m(), in.origin_y_m()};
  g.width = in.width();
  g.height = in.height();
  if (!std::isfinite(g.origin_m.x()) || !std::isfinite(g.origin_m.y()) ||
      !std::isfinite(g.resolution_m) || g.resolution_m <= 0 || g.width < 0 || g.height < 0) {
    return absl::DataLossError(absl::StrCat("server sent an invalid map geometry: resolution ",
                                            g.resolution_m, " m, size ", g.width, "x", g.height));
  }
  return g;
}

// Server answers are checked too: a malformed answer is DATA_LOSS, not a crash.
absl::Status AnswerError(const absl::Status& status) {
  return absl::DataLossError(absl::StrCat("malformed server answer: ", std::string(status.message())));
}

}  // namespace

absl::Status ToAbslStatus(const grpc::Status& status) {
  if (status.ok()) return absl::OkStatus();
  return absl::Status(absl::StatusCode(int(status.error_code())), status.error_message());
}

absl::Status ClientOptions::Validate() const {
  const size_t colon = server.rfind(':');
  if (server.empty() || colon == std::string::npos || colon == 0 || colon + 1 == server.size()) {
    return absl::InvalidArgumentError(
        absl::StrCat("server: expected HOST:PORT, got '", server, "'"));
  }
  if (!(rpc_timeout_s > 0)) return absl::InvalidArgumentError("rpc_timeout_s: must be > 0");
  if (max_receive_message_bytes <= 0) {
    return absl::InvalidArgumentError("max_receive_message_bytes: must be > 0");
  }
  if (!(min_reconnect_backoff_s > 0) || !(max_reconnect_backoff_s >= min_reconnect_backoff_s)) {
    return absl::InvalidArgumentError(
        "reconnect backoff: need 0 < min_reconnect_backoff_s <= max_reconnect_backoff_s");
  }
  for (char c : token) {
    if (c < 0x20 || c > 0x7e) {
      return absl::InvalidArgumentError("token: must be printable ASCII");
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<core::OccupancyGrid> MapResult::ToOccupancyGrid() const {
  const size_t expected = size_t(geometry.width) * size_t(geometry.height);
  if (cells.size() != expected) {
    return absl::InvalidArgumentError(absl::StrCat("map cells: ", cells.size(), " bytes for a ",
                                                   geometry.width, "x", geometry.height, " grid"));
  }
  core::OccupancyGridOptions options;
  options.resolution_m = geometry.resolution_m;
  return core::OccupancyGrid::FromBytes(options, geometry, cells);
}

std::string LargestComponent(const TrajectoriesResult& result) {
  std::vector<std::pair<std::string, size_t>> submaps;  // component → submaps, first-seen order
  for (const RobotTrajectory& t : result.trajectories) {
    auto it = std::find_if(submaps.begin(), submaps.end(),
                           [&](const auto& c) { return c.first == t.component; });
    if (it == submaps.end()) it = submaps.insert(submaps.end(), {t.component, 0});
    it->second += t.submap_poses.size();
  }
  std::string best;
  size_t most = 0;
  for (const auto& [component, count] : submaps) {
    if (count > most) {
      best = component;
      most = count;
    }
  }
  return best;
}

ComponentTrajectory MergeComponent(const TrajectoriesResult& result, const std::string& component) {
  ComponentTrajectory out;
  for (const RobotTrajectory& t : result.trajectories) {
    if (t.component != component) continue;
    out.robots.push_back(t.robot);
    out.scan_poses.insert(out.scan_poses.end(), t.scan_poses.begin(), t.scan_poses.end());
  }
  std::stable_sort(out.scan_poses.begin(), out.scan_poses.end(),
                   [](const core::TimedPose2& a, const core::TimedPose2& b) { return a.time_s < b.time_s; });
  return out;
}

absl::StatusOr<core::PoseGraphFile> ToPoseGraphFile(
    const GraphResult& graph, std::vector<std::pair<std::string, int64_t>>* first_vertex_of_robot) {
  std::vector<const GraphNode*> nodes;
  nodes.reserve(graph.nodes.size());
  for (const GraphNode& node : graph.nodes) nodes.push_back(&node);
  std::sort(nodes.begin(), nodes.end(), [](const GraphNode* a, const GraphNode* b) {
    return std::tie(a->robot, a->index) < std::tie(b->robot, b->index);
  });
  core::PoseGraphFile file;
  std::map<std::pair<std::string, int64_t>, int64_t> ids;
  if (first_vertex_of_robot != nullptr) first_vertex_of_robot->clear();
  for (const GraphNode* node : nodes) {
    const int64_t id = int64_t(ids.size());
    if (!ids.emplace(std::make_pair(node->robot, node->index), id).second) {
      return absl::InvalidArgumentError(
          absl::StrCat("graph: node ", node->robot, "/", node->index, " appears twice"));
    }
    if (first_vertex_of_robot != nullptr &&
        (first_vertex_of_robot->empty() || first_vertex_of_robot->back().first != node->robot)) {
      first_vertex_of_robot->emplace_back(node->robot, id);
    }
    file.vertices[id] = node->map_from_submap;
  }
  for (const GraphConstraint& c : graph.constraints) {
    if (c.status != ConstraintStatus::kActive) continue;
    const auto from = ids.find({c.from_robot, c.from_index});
    const auto to = ids.find({c.to_robot, c.to_index});
    if (from == ids.end() || to == ids.end()) {
      return absl::InvalidArgumentError(absl::StrCat(
          "graph: constraint ", c.id, " joins ", c.from_robot, "/", c.from_index, " and ",
          c.to_robot, "/", c.to_index, ", which is not a node of the graph"));
    }
    core::PoseGraphFile::Edge edge;
    edge.from = from->second;
    edge.to = to->second;
    edge.measurement = c.from_to;
    edge.information = c.information;
    file.edges.push_back(edge);
  }
  return file;
}

struct MapClient::Stubs {
  std::unique_ptr<v1::RobotService::Stub> robot;
  std::unique_ptr<v1::MapService::Stub> map;
};

absl::StatusOr<std::unique_ptr<MapClient>> MapClient::Connect(const ClientOptions& options) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(options.max_receive_message_bytes);
  args.SetInt(GRPC_ARG_INITIAL_RECONNECT_BACKOFF_MS, Milliseconds(options.min_reconnect_backoff_s));
  args.SetInt(GRPC_ARG_MIN_RECONNECT_BACKOFF_MS, Milliseconds(options.min_reconnect_backoff_s));
  args.SetInt(GRPC_ARG_MAX_RECONNECT_BACKOFF_MS, Milliseconds(options.max_reconnect_backoff_s));
  // Keepalive pings during calls, so a call without a deadline (FinishTrajectory waits for the
  // server's graph to catch up, which may take minutes) still fails when the server is gone.
  // The server permits a ping every 10 s (server/map_server.cc).
  args.SetInt(GRPC_ARG_KEEPALIVE_TIME_MS, 20000);
  args.SetInt(GRPC_ARG_KEEPALIVE_TIMEOUT_MS, 10000);
  args.SetInt(GRPC_ARG_HTTP2_MAX_PINGS_WITHOUT_DATA, 0);
  std::shared_ptr<grpc::ChannelCredentials> credentials;
  if (options.tls_root_cert_file.empty()) {
    credentials = grpc::InsecureChannelCredentials();
  } else {
    absl::StatusOr<std::string> pem = ReadFile(options.tls_root_cert_file);
    if (!pem.ok()) {
      return absl::InvalidArgumentError(
          absl::StrCat("tls_root_cert_file: ", std::string(pem.status().message())));
    }
    grpc::SslCredentialsOptions ssl;
    ssl.pem_root_certs = *pem;
    credentials = grpc::SslCredentials(ssl);
    if (!options.tls_server_name.empty()) args.SetSslTargetNameOverride(options.tls_server_name);
  }
  auto channel = grpc::CreateCustomChannel(options.server, credentials, args);
  if (channel == nullptr) {
    return absl::UnavailableError(absl::StrCat("cannot create a channel to ", options.server));
  }
  return std::make_unique<MapClient>(std::move(channel), options);
}

MapClient::MapClient(std::shared_ptr<grpc::Channel> channel, ClientOptions options)
    : channel_(std::move(channel)), options_(std::move(options)), stubs_(new Stubs) {
  stubs_->robot = v1::RobotService::NewStub(channel_);
  stubs_->map = v1::MapService::NewStub(channel_);
}

MapClient::~MapClient() = default;

void MapClient::PrepareContext(grpc::ClientContext* context, double timeout_s) const {
  if (!options_.token.empty()) context->AddMetadata("authorization", "Bearer " + options_.token);
  if (timeout_s > 0) {
    context->set_deadline(std::chrono::system_clock::now() +
                          std::chrono::microseconds(int64_t(timeout_s * 1e6)));
  }
}

absl::StatusOr<RobotRegistration> MapClient::RegisterRobot(const std::string& robot) const {
  grpc::ClientContext context;
  PrepareContext(&context, options_.rpc_timeout_s);
  v1::RegisterRobotRequest request;
  request.set_robot(robot);
  v1::RegisterRobotResponse response;
  if (absl::Status s = ToAbslStatus(stubs_->robot->RegisterRobot(&context, request, &response));
      !s.ok()) {
    return s;
  }
  RobotRegistration registration;
  registration.robot = response.robot().empty() ? robot : response.robot();
  registration.robot_id = response.robot_id();
  registration.next_submap_index = response.next_submap_index();
  return registration;
}

absl::StatusOr<FinishResult> MapClient::FinishTrajectory(const std::string& robot,
                                                         double timeout_s) const {
  grpc::ClientContext context;
  PrepareContext(&context, timeout_s);
  v1::FinishTrajectoryRequest request;
  request.set_robot(robot);
  v1::FinishTrajectoryResponse response;
  if (absl::Status s =
          ToAbslStatus(stubs_->robot->FinishTrajectory(&context, request, &response));
      !s.ok()) {
    return s;
  }
  FinishResult result;
  result.submaps = response.submaps();
  result.version = response.version();
  result.final_chi2 = response.final_chi2();
  result.optimize_s = response.optimize_s();
  return result;
}

absl::StatusOr<MapResult> MapClient::GetMap(const MapQuery& query) const {
  v1::GetMapRequest request;
  switch (query.format) {
    case MapFormat::kGrid: request.set_format(v1::MAP_FORMAT_GRID); break;
    case MapFormat::kPng: request.set_format(v1::MAP_FORMAT_PNG); break;
    case MapFormat::kPgm: request.set_format(v1::MAP_FORMAT_PGM); break;
  }
  request.set_resolution_m(query.resolution_m);
  if (query.region.has_value()) {
    request.set_has_region(true);
    request.set_region_min_x_m(query.region->min_x_m);
    request.set_region_min_y_m(query.region->min_y_m);
    request.set_region_max_x_m(query.region->max_x_m);
    request.set_region_max_y_m(query.region->max_y_m);
  }
  request.set_robot(query.robot);
  grpc::ClientContext context;
  PrepareContext(&context, options_.rpc_timeout_s);
  v1::GetMapResponse response;
  if (absl::Status s = ToAbslStatus(stubs_->map->GetMap(&context, request, &response)); !s.ok()) {
    return s;
  }
  MapResult result;
  result.version = response.version();
  result.robots.assign(response.robots().begin(), response.robots().end());
  result.component = response.component();
  const v1::GridGeometry& geometry =
      response.has_geometry() ? response.geometry() : response.grid().geometry();
  absl::StatusOr<core::GridGeometry> g = GeometryFromProto(geometry);
  if (!g.ok()) return g.status();
  result.geometry = *g;
  if (query.format == MapFormat::kGrid) {
    const std::string& cells = response.grid().cells();
    result.cells.assign(cells.begin(), cells.end());
    if (result.cells.size() != size_t(g->width) * size_t(g->height)) {
      return AnswerError(absl::InvalidArgumentError(
          absl::StrCat("grid.cells: ", cells.size(), " bytes for a ", g->width, "x", g->height,
                       " grid")));
    }
  } else {
    result.image = response.image();
  }
  return result;
}

absl::StatusOr<RouteResult> MapClient::PlanRoute(const RouteQuery& query) const {
  v1::PlanRouteRequest request;
  request.set_robot(query.robot);
  if (query.start) {
    request.mutable_start()->set_x_m(query.start->x());
    request.mutable_start()->set_y_m(query.start->y());
    request.mutable_start()->set_theta_rad(query.start->theta());
  }
  request.set_goal_x_m(query.goal_x_m);
  request.set_goal_y_m(query.goal_y_m);
  if (query.goal_theta_rad) {
    request.set_has_goal_theta(true);
    request.set_goal_theta_rad(*query.goal_theta_rad);
  }
  request.set_go_ahead_m(query.go_ahead_m);
  grpc::ClientContext context;
  PrepareContext(&context, options_.rpc_timeout_s);
  v1::PlanRouteResponse response;
  if (absl::Status s = ToAbslStatus(stubs_->map->PlanRoute(&context, request, &response)); !s.ok()) {
    return s;
  }
  RouteResult result;
  result.found = response.found();
  result.reason = response.reason();
  for (const v1::Pose2& p : response.path()) result.path.emplace_back(p.x_m(), p.y_m(), p.theta_rad());
  result.reverse.assign(response.reverse().begin(), response.reverse().end());
  result.length_m = response.length_m();
  result.cost = response.cost();
  result.seconds = response.seconds();
  result.goal_radius_m = response.goal_radius_m();
  result.version = response.version();
  result.map_update_s = response.map_update_s();
  result.map_tiles_changed = response.map_tiles_changed();
  result.map_blocks_changed = response.map_blocks_changed();
  result.cspace_tiles_built = response.cspace_tiles_built();
  result.start = core::Pose2(response.start().x_m(), response.start().y_m(), response.start().theta_rad());
  result.goal = core::Pose2(response.goal().x_m(), response.goal().y_m(), response.goal().theta_rad());
  return result;
}

absl::StatusOr<TrajectoriesResult> MapClient::GetTrajectories(
    const std::vector<std::string>& robots) const {
  v1::GetTrajectoriesRequest request;
  for (const std::string& robot : robots) request.add_robots(robot);
  grpc::ClientContext context;
  PrepareContext(&context, options_.rpc_timeout_s);
  v1::GetTrajectoriesResponse response;
  if (absl::Status s = ToAbslStatus(stubs_->map->GetTrajectories(&context, request, &response));
      !s.ok()) {
    return s;
  }
  TrajectoriesResult result;
  result.version = response.version();
  for (const v1::Trajectory& t : response.trajectories()) {
    RobotTrajectory& out = result.trajectories.emplace_back();
    out.robot = t.robot();
    out.component = t.component();
    out.joined_with.assign(t.joined_with().begin(), t.joined_with().end());
    out.scan_poses.reserve(t.poses_size());
    for (int i = 0; i < t.poses_size(); ++i) {
      auto pose = proto_convert::FromProto(t.poses(i), absl::StrCat("trajectories.poses[", i, "]"));
      if (!pose.ok()) return AnswerError(pose.status());
      out.scan_poses.push_back(*pose);
    }
    out.submap_poses.reserve(t.submap_poses_size());
    for (int i = 0; i < t.submap_poses_size(); ++i) {
      auto pose = proto_convert::FromProto(t.submap_poses(i),
                                           absl::StrCat("trajectories.submap_poses[", i, "]"));
      if (!pose.ok()) return AnswerError(pose.status());
      out.submap_poses.push_back(*pose);
    }
  }
  return result;
}

absl::StatusOr<GraphResult> MapClient::GetGraph() const {
  grpc::ClientContext context;
  PrepareContext(&context, options_.rpc_timeout_s);
  v1::GetGraphResponse response;
  if (absl::Status s =
          ToAbslStatus(stubs_->map->GetGraph(&context, v1::GetGraphRequest(), &response));
      !s.ok()) {
    return s;
  }
  GraphResult result;
  result.version = response.version();
  result.final_chi2 = response.final_chi2();
  result.last_update_s = response.last_update_s();
  result.nodes.reserve(response.nodes_size());
  for (int i = 0; i < response.nodes_size(); ++i) {
    const v1::GraphNode& n = response.nodes(i);
    auto pose = proto_convert::FromProto(n.pose(), absl::StrCat("nodes[", i, "].pose"));
    if (!pose.ok()) return AnswerError(pose.status());
    result.nodes.push_back(GraphNode{n.robot(), n.index(), *pose, n.component()});
  }
  result.constraints.reserve(response.constraints_size());
  for (int i = 0; i < response.constraints_size(); ++i) {
    const v1::GraphConstraint& c = response.constraints(i);
    const std::string field = absl::StrCat("constraints[", i, "]");
    auto from_to = proto_convert::FromProto(c.from_to(), field + ".from_to");
    if (!from_to.ok()) return AnswerError(from_to.status());
    auto information =
        proto_convert::FromProto(c.information(), field + ".information", /*require_spd=*/false);
    if (!information.ok()) return AnswerError(information.status());
    GraphConstraint& out = result.constraints.emplace_back();
    out.id = c.id();
    out.from_robot = c.from_robot();
    out.from_index = c.from_index();
    out.to_robot = c.to_robot();
    out.to_index = c.to_index();
    out.from_to = *from_to;
    out.information = *information;
    auto type = proto_convert::FromProto(c.type(), field + ".type");
    if (!type.ok()) return AnswerError(type.status());
    auto status = proto_convert::FromProto(c.status(), field + ".status");
    if (!status.ok()) return AnswerError(status.status());
    out.type = *type;
    out.status = *status;
  }
  return result;
}

absl::StatusOr<std::vector<RobotInfo>> MapClient::ListRobots() const {
  grpc::ClientContext context;
  PrepareContext(&context, options_.rpc_timeout_s);
  v1::ListRobotsResponse response;
  if (absl::Status s =
          ToAbslStatus(stubs_->map->ListRobots(&context, v1::ListRobotsRequest(), &response));
      !s.ok()) {
    return s;
  }
  std::vector<RobotInfo> robots;
  for (const v1::RobotInfo& r : response.robots()) {
    robots.push_back(RobotInfo{r.robot(), r.robot_id(), r.submaps(), r.component(),
                               {r.joined_with().begin(), r.joined_with().end()},
                               r.submaps_in_graph(), r.submaps_queued()});
  }
  return robots;
}

absl::StatusOr<std::vector<JoinInfo>> MapClient::ListJoins() const {
  grpc::ClientContext context;
  PrepareContext(&context, options_.rpc_timeout_s);
  v1::GetGraphRequest request;
  request.set_joins_only(true);
  v1::GetGraphResponse response;
  if (absl::Status s = ToAbslStatus(stubs_->map->GetGraph(&context, request, &response)); !s.ok()) {
    return s;
  }
  std::vector<JoinInfo> joins;
  for (const v1::GraphJoin& j : response.joins()) {
    const char* state = j.state() == v1::JOIN_STATE_ACCEPTED  ? "accepted"
                        : j.state() == v1::JOIN_STATE_REVISED ? "revised"
                        : j.state() == v1::JOIN_STATE_PENDING ? "pending"
                                                              : "unknown";
    joins.push_back(JoinInfo{j.robot_a(), j.robot_b(), j.component_a(), j.component_b(), state,
                             j.matches(), j.spread_a_m(), j.spread_b_m(), j.structure_ratio()});
  }
  return joins;
}

absl::StatusOr<core::Submap> MapClient::GetSubmap(const std::string& robot, int64_t index) const {
  grpc::ClientContext context;
  PrepareContext(&context, options_.rpc_timeout_s);
  v1::GetSubmapRequest request;
  request.set_robot(robot);
  request.set_index(index);
  v1::GetSubmapResponse response;
  if (absl::Status s = ToAbslStatus(stubs_->map->GetSubmap(&context, request, &response));
      !s.ok()) {
    return s;
  }
  absl::StatusOr<core::Submap> submap =
      proto_convert::FromProto(response.submap(), proto_convert::SubmapLimits());
  if (!submap.ok()) return AnswerError(submap.status());
  return submap;
}

absl::StatusOr<std::unique_ptr<SubmapUploader>> MapClient::OpenUploader(
    const std::string& robot, const UploaderOptions& options) const {
  return SubmapUploader::Open(channel_, options_, robot, options);
}

}  // namespace adit::client
