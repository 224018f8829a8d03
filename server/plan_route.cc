// MapServiceImpl's PlanRoute (adit.v1.MapService): one planner per connected component, its
// C-space following the map versions (server/map_service.h says where the map comes from: the
// live view's tiles, else the submaps). The request is read and validated (errors name the
// field), the component's planner found (the planner cache), its map brought to the version
// planned on, then the route planned and answered.
// Thread-safety: handlers run on many gRPC threads; the planner cache is guarded by
// planners_mutex_, each planner by its own mutex (plans of one component are serialised),
// checked by clang's -Wthread-safety.
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <optional>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/synchronization/mutex.h"
#include "backend/global_map.h"
#include "backend/types/map_snapshot.h"
#include "backend/planning/terrain.h"
#include "backend/planning/tiled_costs.h"
#include "backend/tiled_map.h"
#include "server/graph_worker.h"
#include "server/grpc_util.h"
#include "server/map_publisher.h"
#include "server/map_service.h"
#include "server/submap_store.h"

namespace adit::server {
namespace {

// A validated request: the robot, the snapshot it was read against and what to plan.
struct RouteQuery {
  int32_t robot = -1;
  std::shared_ptr<const backend::MapSnapshot> snapshot;
  int32_t component = -1;  // the robot's in `snapshot`
  backend::planning::PlanRequest plan;
};

// The go-ahead goal: go_ahead_m along the direction of the robot's last go_ahead_fit_m of
// travel (`poses`: its whole trajectory).
absl::Status AimAhead(const adit::v1::PlanRouteRequest& request,
                      const std::vector<core::TimedPose2>& poses,
                      backend::planning::PlanRequest* plan) {
  // The positions over the robot's last go_ahead_fit_m of travel, oldest first.
  const double fit_m = request.go_ahead_fit_m() > 0 ? request.go_ahead_fit_m() : 3.0;
  std::vector<Eigen::Vector2d> recent = {{poses.back().pose.x(), poses.back().pose.y()}};
  double travelled = 0;
  for (size_t i = poses.size() - 1; i > 0 && travelled < fit_m; --i) {
    const Eigen::Vector2d p(poses[i - 1].pose.x(), poses[i - 1].pose.y());
    travelled += (p - recent.back()).norm();
    recent.push_back(p);
  }
  std::reverse(recent.begin(), recent.end());
  absl::StatusOr<core::Pose2> goal = backend::planning::GoAheadGoal(recent, request.go_ahead_m());
  if (!goal.ok()) {
    return absl::FailedPreconditionError(absl::StrCat(
        "go_ahead_m: no direction from the robot's recent poses: ", goal.status().message()));
  }
  plan->goal_m = Eigen::Vector2d(goal->x(), goal->y());
  plan->goal_theta_rad = goal->theta();
  return absl::OkStatus();
}

absl::StatusOr<RouteQuery> ReadRouteRequest(const adit::v1::PlanRouteRequest& request,
                                            const SubmapStore& store, const GraphWorker& worker) {
  if (request.robot().empty()) return Invalid("robot", "required");
  const std::optional<int32_t> robot = store.FindRobot(request.robot());
  if (!robot) return absl::NotFoundError(absl::StrCat("robot: unknown robot '", request.robot(), "'"));
  const std::pair<const char*, double> values[] = {
      {"goal_x_m", request.goal_x_m()},          {"goal_y_m", request.goal_y_m()},
      {"goal_theta_rad", request.goal_theta_rad()}, {"start.x_m", request.start().x_m()},
      {"start.y_m", request.start().y_m()},      {"start.theta_rad", request.start().theta_rad()},
      {"go_ahead_m", request.go_ahead_m()},      {"go_ahead_fit_m", request.go_ahead_fit_m()}};
  for (const auto& [name, v] : values) {
    if (!std::isfinite(v)) return Invalid(name, "not finite");
  }
  RouteQuery query;
  query.robot = *robot;
  query.snapshot = worker.snapshot();
  const backend::MapSnapshot& snapshot = *query.snapshot;
  query.component = snapshot.ComponentOf(*robot);
  if (request.go_ahead_m() < 0) return Invalid("go_ahead_m", "must be >= 0");
  if (request.go_ahead_fit_m() < 0) return Invalid("go_ahead_fit_m", "must be >= 0");
  core::Pose2 start(request.start().x_m(), request.start().y_m(), request.start().theta_rad());
  // The robot's poses: its latest for the start, the whole trajectory for the go-ahead fit.
  const std::vector<core::TimedPose2> poses =
      request.go_ahead_m() > 0 ? backend::ScanTrajectory(snapshot, *robot)
      : request.has_start()    ? std::vector<core::TimedPose2>{}
                               : backend::ScanTrajectoryTail(snapshot, *robot, 1);
  if ((!request.has_start() || request.go_ahead_m() > 0) && poses.empty()) {
    return absl::FailedPreconditionError(
        absl::StrCat("robot: '", request.robot(), "' has no pose in the map yet"));
  }
  if (!request.has_start()) start = poses.back().pose;
  query.plan = backend::planning::PlanRequest{
      start, Eigen::Vector2d(request.goal_x_m(), request.goal_y_m()), std::nullopt};
  if (request.has_goal_theta()) query.plan.goal_theta_rad = request.goal_theta_rad();
  if (request.go_ahead_m() > 0) {
    if (absl::Status s = AimAhead(request, poses, &query.plan); !s.ok()) return s;
  }
  return query;
}

// What bringing a planner's map to a version changed (the response's map_* fields).
struct MapChange {
  bool updated = false;
  int64_t tiles_changed = 0;
  int64_t blocks_changed = 0;
};

}  // namespace

// One component's planner: its C-space follows the map versions.
struct MapServiceImpl::ComponentPlanner {
  ComponentPlanner(const MapQueryOptions& options)
      : cspace(options.footprint, options.heading_bins), planner(&cspace, options.planner) {}

  // Brings the map to the tiles' version when it is older: only the tiles redrawn since are
  // converted (an incremental C-space update when the last map came from tiles too).
  absl::StatusOr<MapChange> FollowTiles(const backend::TiledMap& tiled, int64_t max_map_cells,
                                        CellBudget& budget) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mutex);
  // Draws the map of `component` from the snapshot's submaps when the version differs.
  absl::StatusOr<MapChange> DrawSubmaps(const backend::MapSnapshot& snapshot, int32_t component,
                                        const MapQueryOptions& options, CellBudget& budget)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mutex);

  absl::Mutex mutex;
  uint64_t version ABSL_GUARDED_BY(mutex) = 0;
  bool has_map ABSL_GUARDED_BY(mutex) = false;
  bool from_tiles ABSL_GUARDED_BY(mutex) = false;  // the C-space's grid is tiled_costs.grid()
  std::atomic<int64_t> last_plan_ns{0};  // steady clock of the last PlanRoute (no mutex)
  backend::planning::TiledCostGrid tiled_costs ABSL_GUARDED_BY(mutex);
  backend::planning::CSpace cspace ABSL_GUARDED_BY(mutex);
  backend::planning::Planner planner ABSL_GUARDED_BY(mutex);
};

absl::StatusOr<MapChange> MapServiceImpl::ComponentPlanner::FollowTiles(
    const backend::TiledMap& tiled, int64_t max_map_cells, CellBudget& budget) {
  if (has_map && version >= tiled.version()) return MapChange{};
  absl::StatusOr<core::GridGeometry> geometry =
      backend::planning::TiledCostGrid::GeometryOf(tiled, max_map_cells);
  if (!geometry.ok()) return geometry.status();
  absl::StatusOr<CellBudget::Lease> lease =
      budget.Acquire(int64_t{geometry->width} * geometry->height);
  if (!lease.ok()) return lease.status();
  absl::StatusOr<backend::planning::TiledCostUpdate> update =
      tiled_costs.Follow(tiled, max_map_cells);
  if (!update.ok()) return update.status();
  if (has_map && from_tiles && update->incremental) {
    cspace.Update(update->grid, tiled.version(), update->changed);
  } else {
    cspace.Update(update->grid, tiled.version());  // compares the tiles' windows
  }
  version = tiled.version();
  has_map = true;
  from_tiles = true;
  return MapChange{true, update->tiles_changed, update->incremental ? update->blocks_changed : -1};
}

absl::StatusOr<MapChange> MapServiceImpl::ComponentPlanner::DrawSubmaps(
    const backend::MapSnapshot& snapshot, int32_t component, const MapQueryOptions& options,
    CellBudget& budget) {
  if (has_map && version == snapshot.version) return MapChange{};
  backend::GlobalMapOptions map_options;
  map_options.resolution_m = options.default_resolution_m;
  map_options.max_cells = options.max_map_cells;
  map_options.component = component;
  // The planner's map counts against the same budget as GetMap's builds.
  absl::StatusOr<core::GridGeometry> geometry = backend::GlobalMapGeometry(snapshot, map_options);
  if (!geometry.ok()) return geometry.status();
  absl::StatusOr<CellBudget::Lease> lease =
      budget.Acquire(int64_t{geometry->width} * geometry->height);
  if (!lease.ok()) return lease.status();
  absl::StatusOr<core::OccupancyGrid> grid = backend::AssembleGlobalMap(snapshot, map_options);
  if (!grid.ok()) return grid.status();
  cspace.Update(
      std::make_shared<backend::planning::CostGrid>(backend::planning::CostFromOccupancy(*grid)),
      snapshot.version);
  version = snapshot.version;
  has_map = true;
  from_tiles = false;
  return MapChange{true, -1, -1};
}

std::shared_ptr<MapServiceImpl::ComponentPlanner> MapServiceImpl::PlannerOf(int32_t component) {
  absl::MutexLock lock(&planners_mutex_);
  std::shared_ptr<ComponentPlanner>& slot = planners_[component];
  if (!slot) slot = std::make_shared<ComponentPlanner>(options_);
  return slot;
}

std::shared_ptr<const backend::TiledMap> MapServiceImpl::PlanningTiles(
    int32_t robot, int32_t component, uint64_t snapshot_version, ComponentPlanner& planner) {
  // The live view's tiles of the robot's component. The latest view, without waiting, when this
  // component was planned on within plan_follow_s (those calls touched the publisher, so it is
  // following the snapshots and its latest view is at most one redraw behind); otherwise, when
  // the latest view is older than the graph's snapshot or lacks the component, the publisher's
  // next view (a paused publisher catches up), up to plan_wait_s.
  if (!options_.plan_on_tiles || publisher_ == nullptr || snapshot_version == 0 ||
      options_.default_resolution_m != publisher_->options().resolution_m) {
    return nullptr;
  }
  publisher_->Touch();
  std::shared_ptr<const MapView> view = publisher_->latest();
  const int64_t now_ns = std::chrono::duration_cast<std::chrono::nanoseconds>(
                             std::chrono::steady_clock::now().time_since_epoch())
                             .count();
  const int64_t last_ns = planner.last_plan_ns.exchange(now_ns);
  const bool followed = last_ns != 0 && double(now_ns - last_ns) * 1e-9 < options_.plan_follow_s;
  auto usable = [&] {
    return view->version() > 0 && view->snapshot->ComponentOf(robot) == component &&
           view->MapOf(component) != nullptr;
  };
  if (view->version() < snapshot_version && (!followed || !usable())) {
    view = publisher_->WaitNewer(
        view->version(), std::chrono::steady_clock::now() +
                             std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                                 std::chrono::duration<double>(options_.plan_wait_s)));
  }
  // The same component in the view's snapshot (a join or split since: draw from the submaps).
  return usable() ? view->MapOf(component) : nullptr;
}

namespace {

// The plan's fields of the response (the route, its length, cost and goal radius).
adit::v1::PlanRouteResponse RouteResponse(const backend::planning::PlanResult& result) {
  adit::v1::PlanRouteResponse response;
  response.set_found(result.found);
  response.set_reason(result.reason);
  for (const backend::planning::PathPose& p : result.path) {
    adit::v1::Pose2* pose = response.add_path();
    pose->set_x_m(p.x_m);
    pose->set_y_m(p.y_m);
    pose->set_theta_rad(p.theta_rad);
    response.add_reverse(p.reverse);
  }
  response.set_length_m(result.length_m);
  response.set_cost(result.cost);
  response.set_goal_radius_m(result.goal_radius_m);
  return response;
}

}  // namespace

absl::StatusOr<adit::v1::PlanRouteResponse> MapServiceImpl::Route(
    const adit::v1::PlanRouteRequest& request) {
  const auto t0 = std::chrono::steady_clock::now();
  absl::StatusOr<RouteQuery> query = ReadRouteRequest(request, *store_, *worker_);
  if (!query.ok()) return query.status();
  const backend::MapSnapshot& snapshot = *query->snapshot;
  const std::shared_ptr<ComponentPlanner> planner_of_component = PlannerOf(query->component);
  ComponentPlanner& planner = *planner_of_component;
  const std::shared_ptr<const backend::TiledMap> tiled =
      PlanningTiles(query->robot, query->component, snapshot.version, planner);
  absl::MutexLock lock(&planner.mutex);
  const auto t_map = std::chrono::steady_clock::now();
  absl::StatusOr<MapChange> change =
      tiled != nullptr
          ? planner.FollowTiles(*tiled, options_.max_map_cells, build_budget_)
          : planner.DrawSubmaps(snapshot, query->component, options_, build_budget_);
  if (!change.ok()) return change.status();
  const double map_update_s =
      change->updated
          ? std::chrono::duration<double>(std::chrono::steady_clock::now() - t_map).count()
          : 0.0;
  const uint64_t map_version = planner.version;
  const int64_t tiles_before = planner.cspace.tiles_built();
  absl::StatusOr<backend::planning::PlanResult> result = planner.planner.Plan(query->plan);
  if (!result.ok()) return result.status();
  adit::v1::PlanRouteResponse response = RouteResponse(*result);
  response.set_version(map_version);
  response.set_map_update_s(map_update_s);
  response.set_map_tiles_changed(change->tiles_changed);
  response.set_map_blocks_changed(change->blocks_changed);
  response.set_cspace_tiles_built(planner.cspace.tiles_built() - tiles_before);
  const core::Pose2& start = query->plan.start;
  response.mutable_start()->set_x_m(start.x());
  response.mutable_start()->set_y_m(start.y());
  response.mutable_start()->set_theta_rad(start.theta());
  response.mutable_goal()->set_x_m(query->plan.goal_m.x());
  response.mutable_goal()->set_y_m(query->plan.goal_m.y());
  response.mutable_goal()->set_theta_rad(query->plan.goal_theta_rad.value_or(0.0));
  response.set_seconds(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  return response;
}

grpc::Status MapServiceImpl::PlanRoute(grpc::ServerContext* context,
                                       const adit::v1::PlanRouteRequest* request,
                                       adit::v1::PlanRouteResponse* response) {
  auto principal = AuthenticateCall(*authenticator_, *context);
  if (!principal.ok()) return ToGrpc(principal.status());
  if (principal->role == Role::kRobot && principal->robot != request->robot()) {
    return ToGrpc(absl::PermissionDeniedError(
        absl::StrCat("robot: a robot token may plan only for its own robot '", principal->robot, "'")));
  }
  if (gate_ != nullptr) {
    if (absl::Status s = gate_->Check(); !s.ok()) return ToGrpc(s);
  }
  auto route = Route(*request);
  if (!route.ok()) return ToGrpc(route.status());
  *response = std::move(*route);
  return grpc::Status::OK;
}

}  // namespace adit::server
