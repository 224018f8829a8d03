// MapServiceImpl's PlanRoute (adit.v1.MapService): one planner per connected component, its
// C-space following the map versions (server/map_service.h says where the map comes from: the
// live view's tiles, else the submaps). The request is read and validated (errors name the
// field), the component's planner found (the planner cache), its map brought to the version
// planned on, then the route planned and answered.
// Memory (docs/operations.md "Read budget"): a plan holds a lease of the read budget for the
// map it draws (MapBytes) and for its search (SearchBytes: the distance field, the C-space tiles
// up to plan_tiles_mb, the search's nodes); a map that can never fit is refused before anything
// is allocated. Between calls a planner keeps a lease of the bytes it holds (its grids, tiles,
// distance field); the cache evicts idle planners, least recently used first, beyond
// planner_cache_mb, and drops those of components that no longer exist.
// Time: the planner stops at its time budget (PlannerOptions::max_plan_s) and when the call is
// cancelled; a plan waits at most max_plan_s + plan_wait_s for its component's planner.
// Thread-safety: handlers run on many gRPC threads; the planner cache is guarded by
// planners_mutex_, each planner by its own mutex (plans of one component take turns),
// checked by clang's -Wthread-safety. Lock order: a planner's mutex, then planners_mutex_.
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <functional>
#include <numbers>
#include <optional>
#include <set>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/synchronization/mutex.h"
#include "backend/global_map.h"
#include "backend/types/map_snapshot.h"
#include "backend/planning/terrain.h"
#include "backend/planning/tiled_costs.h"
#include "backend/tiled_map.h"
#include "proto/convert.h"
#include "server/graph_worker.h"
#include "server/grpc_util.h"
#include "server/map_publisher.h"
#include "server/map_service.h"
#include "server/submap_store.h"

namespace adit::server {
namespace {

// A new map for the planner, per cell: the occupancy grid it is drawn from (8 B, GetMap's
// figure) and the planner's cost grid and C-space integral images (CSpace::GridBytes).
int64_t MapBytes(int64_t cells) {
  return cells * 8 + backend::planning::CSpace::GridBytes(cells);
}
// A search: the distance field (a float and a flag per map cell), the C-space tiles it may build
// (all of the map's, at most plan_tiles_mb) and its nodes (about 112 B each with the closed set
// and the open queue; one per lattice state, at most kSearchNodes: the searches measured hold far
// fewer, e.g. 178 k expansions in 3 s on a 100 x 2.4 m corridor peaked at 33 MB in all).
int64_t SearchBytes(const backend::planning::CSpace& cspace, const MapQueryOptions& options) {
  constexpr int64_t kNodeBytes = 112, kSearchNodes = int64_t{1} << 19;
  const int64_t w = cspace.grid().width(), h = cspace.grid().height();
  const int64_t tiles = ((w + 63) / 64) * ((h + 63) / 64);
  const int64_t tile_bytes = std::min(
      options.plan_tiles_mb << 20,
      tiles * backend::planning::CSpace::TileBytes(cspace.heading_bins()));
  const int64_t stride = std::max<int64_t>(
      1, std::lround(options.planner.state_cell_m / options.default_resolution_m));
  const int64_t states = (w / stride + 1) * (h / stride + 1) * cspace.heading_bins();
  return w * h * 5 + tile_bytes + std::min(states, kSearchNodes) * kNodeBytes;
}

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
  // Angles are normalised to (-π, π]; beyond ±1e6 rad that means nothing (refused).
  const std::pair<const char*, double> angles[] = {
      {"goal_theta_rad", request.goal_theta_rad()}, {"start.theta_rad", request.start().theta_rad()}};
  for (const auto& [name, v] : angles) {
    if (std::abs(v) > backend::planning::kMaxAngleRad) {
      return Invalid(name, absl::StrCat("an angle must be within ±", backend::planning::kMaxAngleRad,
                                        " rad, got ", proto_convert::ExactNumber(v)));
    }
  }
  const auto normalised = [](double theta) { return std::remainder(theta, 2 * std::numbers::pi); };
  RouteQuery query;
  query.robot = *robot;
  query.snapshot = worker.snapshot();
  const backend::MapSnapshot& snapshot = *query.snapshot;
  query.component = snapshot.ComponentOf(*robot);
  if (request.go_ahead_m() < 0) return Invalid("go_ahead_m", "must be >= 0");
  if (request.go_ahead_fit_m() < 0) return Invalid("go_ahead_fit_m", "must be >= 0");
  core::Pose2 start(request.start().x_m(), request.start().y_m(),
                    normalised(request.start().theta_rad()));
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
  if (request.has_goal_theta()) query.plan.goal_theta_rad = normalised(request.goal_theta_rad());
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
      : cspace(options.footprint, options.heading_bins), planner(&cspace, options.planner) {
    cspace.set_max_tiles(std::max<int64_t>(
        1, (options.plan_tiles_mb << 20) /
               backend::planning::CSpace::TileBytes(options.heading_bins)));
  }

  // Brings the map to the tiles' version when it is older: only the tiles redrawn since are
  // converted (an incremental C-space update when the last map came from tiles too).
  absl::StatusOr<MapChange> FollowTiles(const backend::TiledMap& tiled, int64_t max_map_cells,
                                        MemoryBudget& budget) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mutex);
  // Draws the map of `component` from the snapshot's submaps when the version differs.
  absl::StatusOr<MapChange> DrawSubmaps(const backend::MapSnapshot& snapshot, int32_t component,
                                        const MapQueryOptions& options, MemoryBudget& budget)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mutex);
  // The bytes it holds between plans: the grids, the C-space tiles, the distance field.
  int64_t HeldBytes() const ABSL_EXCLUSIVE_LOCKS_REQUIRED(mutex);
  // Sets `held` to HeldBytes() after a plan, without waiting; false when that is more than
  // `cap` or the budget has no room now (the lease is then returned: drop this planner).
  bool Recharge(MemoryBudget& budget, int64_t cap) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mutex);
  // Brings the map to the version planned on (`tiled`: the live view's, else drawn from the
  // submaps), then plans under the read budget; the response without its `seconds`.
  absl::StatusOr<adit::v1::PlanRouteResponse> Plan(const RouteQuery& query,
                                                   const backend::TiledMap* tiled,
                                                   const MapQueryOptions& options,
                                                   MemoryBudget& budget,
                                                   std::function<bool()> cancelled)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mutex);
  // Waits up to `wait_s` for the plans before this one to end; false: still busy.
  bool TakeTurn(double wait_s) ABSL_LOCKS_EXCLUDED(turn_mutex);
  void EndTurn() ABSL_LOCKS_EXCLUDED(turn_mutex);

  absl::Mutex turn_mutex;
  bool busy ABSL_GUARDED_BY(turn_mutex) = false;
  absl::Mutex mutex;
  uint64_t version ABSL_GUARDED_BY(mutex) = 0;
  bool has_map ABSL_GUARDED_BY(mutex) = false;
  bool from_tiles ABSL_GUARDED_BY(mutex) = false;  // the C-space's grid is tiled_costs.grid()
  std::atomic<int64_t> last_plan_ns{0};  // steady clock of the last PlanRoute (no mutex)
  // The read budget's lease of HeldBytes(), and that figure for the cache (no mutex).
  MemoryBudget::Lease held ABSL_GUARDED_BY(mutex);
  std::atomic<int64_t> held_bytes{0};
  backend::planning::TiledCostGrid tiled_costs ABSL_GUARDED_BY(mutex);
  backend::planning::CSpace cspace ABSL_GUARDED_BY(mutex);
  backend::planning::Planner planner ABSL_GUARDED_BY(mutex);
};

bool MapServiceImpl::ComponentPlanner::TakeTurn(double wait_s) {
  const auto free = [this]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(turn_mutex) { return !busy; };
  absl::MutexLock lock(&turn_mutex);
  if (!turn_mutex.AwaitWithTimeout(absl::Condition(&free), absl::Seconds(wait_s))) return false;
  busy = true;
  return true;
}

void MapServiceImpl::ComponentPlanner::EndTurn() {
  absl::MutexLock lock(&turn_mutex);
  busy = false;
}

int64_t MapServiceImpl::ComponentPlanner::HeldBytes() const {
  int64_t bytes = cspace.MemoryBytes() + planner.CachedBytes();
  const std::shared_ptr<const backend::planning::CostGrid> tiled = tiled_costs.grid();
  if (tiled != nullptr && !(from_tiles && has_map && &cspace.grid() == tiled.get())) {
    bytes += int64_t(tiled->cost.size()) * 5;  // a grid the C-space no longer plans on
  }
  return bytes;
}

absl::StatusOr<MapChange> MapServiceImpl::ComponentPlanner::FollowTiles(
    const backend::TiledMap& tiled, int64_t max_map_cells, MemoryBudget& budget) {
  if (has_map && version >= tiled.version()) return MapChange{};
  absl::StatusOr<core::GridGeometry> geometry =
      backend::planning::TiledCostGrid::GeometryOf(tiled, max_map_cells);
  if (!geometry.ok()) return geometry.status();
  absl::StatusOr<MemoryBudget::Lease> lease =
      budget.Acquire(MapBytes(int64_t{geometry->width} * geometry->height),
                     absl::StrCat("PlanRoute's map of ", geometry->width, " x ",
                                  geometry->height, " cells"));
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
    MemoryBudget& budget) {
  if (has_map && version == snapshot.version) return MapChange{};
  backend::GlobalMapOptions map_options;
  map_options.resolution_m = options.default_resolution_m;
  map_options.max_cells = options.max_map_cells;
  map_options.component = component;
  absl::StatusOr<core::GridGeometry> geometry = backend::GlobalMapGeometry(snapshot, map_options);
  if (!geometry.ok()) return geometry.status();
  absl::StatusOr<MemoryBudget::Lease> lease =
      budget.Acquire(MapBytes(int64_t{geometry->width} * geometry->height),
                     absl::StrCat("PlanRoute's map of ", geometry->width, " x ",
                                  geometry->height, " cells"));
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

std::shared_ptr<MapServiceImpl::ComponentPlanner> MapServiceImpl::PlannerOf(
    int32_t component, const backend::MapSnapshot& snapshot) {
  std::vector<std::shared_ptr<ComponentPlanner>> dropped;  // destroyed after the lock
  absl::MutexLock lock(&planners_mutex_);
  std::set<int32_t> roots;
  for (const auto& [robot, root] : snapshot.robot_component) roots.insert(root);
  std::shared_ptr<ComponentPlanner> found;
  for (auto it = planners_.begin(); it != planners_.end();) {
    if (it->first == component) {
      found = it->second;
      it = planners_.erase(it);
    } else if (!roots.count(it->first) && it->second.use_count() == 1) {
      dropped.push_back(std::move(it->second));  // a component that joined another or is gone
      it = planners_.erase(it);
    } else {
      ++it;
    }
  }
  if (!found) found = std::make_shared<ComponentPlanner>(options_);
  planners_.emplace_front(component, found);
  return found;
}

bool MapServiceImpl::ComponentPlanner::Recharge(MemoryBudget& budget, int64_t cap) {
  const int64_t bytes = HeldBytes();
  bool kept = bytes <= cap;
  if (kept && held.bytes() > 0) {
    kept = held.Resize(bytes);  // never waits: a plan that ends does not queue
  } else if (kept) {
    absl::StatusOr<MemoryBudget::Lease> lease =
        budget.Acquire(bytes, "the planner cache", /*wait_s=*/0);
    kept = lease.ok();
    if (kept) held = *std::move(lease);
  }
  if (!kept) held.Release();
  held_bytes = kept ? bytes : 0;
  return kept;
}

void MapServiceImpl::TrimPlanners(const ComponentPlanner* drop) {
  const int64_t cap = options_.planner_cache_mb << 20;
  std::vector<std::shared_ptr<ComponentPlanner>> dropped;  // destroyed after the lock
  absl::MutexLock lock(&planners_mutex_);
  int64_t total = 0;
  for (const auto& [component, cached] : planners_) total += cached->held_bytes;
  // `drop` (it did not fit), then idle planners (nobody else holds them), least recently used
  // first, while the cache holds more than its cap.
  for (auto it = planners_.end(); it != planners_.begin();) {
    --it;
    if (it->second.get() != drop && !(total > cap && it->second.use_count() == 1)) continue;
    total -= it->second->held_bytes;
    dropped.push_back(std::move(it->second));
    it = planners_.erase(it);
  }
}

int MapServiceImpl::planners_cached() const {
  absl::MutexLock lock(&planners_mutex_);
  return int(planners_.size());
}

int64_t MapServiceImpl::planner_cache_bytes() const {
  absl::MutexLock lock(&planners_mutex_);
  int64_t total = 0;
  for (const auto& [component, cached] : planners_) total += cached->held_bytes;
  return total;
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

absl::StatusOr<adit::v1::PlanRouteResponse> MapServiceImpl::ComponentPlanner::Plan(
    const RouteQuery& query, const backend::TiledMap* tiled, const MapQueryOptions& options,
    MemoryBudget& budget, std::function<bool()> cancelled) {
  const auto t_map = std::chrono::steady_clock::now();
  absl::StatusOr<MapChange> change =
      tiled != nullptr ? FollowTiles(*tiled, options.max_map_cells, budget)
                       : DrawSubmaps(*query.snapshot, query.component, options, budget);
  if (!change.ok()) return change.status();
  const double map_update_s =
      change->updated
          ? std::chrono::duration<double>(std::chrono::steady_clock::now() - t_map).count()
          : 0.0;
  // The search's memory: its distance field, the C-space tiles it builds, its nodes.
  absl::StatusOr<MemoryBudget::Lease> search_lease = budget.Acquire(
      SearchBytes(cspace, options),
      absl::StrCat("PlanRoute's search on ", cspace.grid().width(), " x ",
                   cspace.grid().height(), " cells"));
  if (!search_lease.ok()) return search_lease.status();
  const int64_t tiles_before = cspace.tiles_built();
  absl::StatusOr<backend::planning::PlanResult> result =
      planner.Plan(query.plan, backend::planning::PlanControl{std::move(cancelled)});
  if (!result.ok()) return result.status();
  adit::v1::PlanRouteResponse response = RouteResponse(*result);
  response.set_version(version);
  response.set_map_update_s(map_update_s);
  response.set_map_tiles_changed(change->tiles_changed);
  response.set_map_blocks_changed(change->blocks_changed);
  response.set_cspace_tiles_built(cspace.tiles_built() - tiles_before);
  const core::Pose2& start = query.plan.start;
  response.mutable_start()->set_x_m(start.x());
  response.mutable_start()->set_y_m(start.y());
  response.mutable_start()->set_theta_rad(start.theta());
  response.mutable_goal()->set_x_m(query.plan.goal_m.x());
  response.mutable_goal()->set_y_m(query.plan.goal_m.y());
  response.mutable_goal()->set_theta_rad(query.plan.goal_theta_rad.value_or(0.0));
  return response;
}

absl::StatusOr<adit::v1::PlanRouteResponse> MapServiceImpl::Route(
    const adit::v1::PlanRouteRequest& request, std::function<bool()> cancelled) {
  const auto t0 = std::chrono::steady_clock::now();
  absl::StatusOr<RouteQuery> query = ReadRouteRequest(request, *store_, *worker_);
  if (!query.ok()) return query.status();
  const std::shared_ptr<ComponentPlanner> planner_of_component =
      PlannerOf(query->component, *query->snapshot);
  ComponentPlanner& planner = *planner_of_component;
  const std::shared_ptr<const backend::TiledMap> tiled =
      PlanningTiles(query->robot, query->component, query->snapshot->version, planner);
  // Plans of one component take turns; one waits for the plan before it at most that plan's
  // time budget (and its wait for the map).
  const double turn_wait_s = options_.planner.max_plan_s + options_.plan_wait_s;
  if (!planner.TakeTurn(turn_wait_s)) {
    return absl::UnavailableError(absl::StrCat(
        "PlanRoute: another plan of this component held its planner for more than ", turn_wait_s,
        " s (the planner's time budget, --plan-time-budget-s, + plan_wait_s); retry"));
  }
  absl::StatusOr<adit::v1::PlanRouteResponse> response;
  bool kept = false;
  {
    absl::MutexLock lock(&planner.mutex);
    response = planner.Plan(*query, tiled.get(), options_, read_budget_, std::move(cancelled));
    kept = planner.Recharge(read_budget_, options_.planner_cache_mb << 20);
  }
  planner.EndTurn();
  TrimPlanners(kept ? nullptr : &planner);
  if (!response.ok()) return response.status();
  response->set_seconds(
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  return response;
}

grpc::Status MapServiceImpl::PlanRoute(grpc::ServerContext* context,
                                       const adit::v1::PlanRouteRequest* request,
                                       adit::v1::PlanRouteResponse* response) {
  auto principal = AuthenticateForRobot(*authenticator_, *context, request->robot(), "plan");
  if (!principal.ok()) return ToGrpc(principal.status());
  if (gate_ != nullptr) {
    if (absl::Status s = gate_->Check(); !s.ok()) return ToGrpc(s);
  }
  auto route = Route(*request, [context] { return context->IsCancelled(); });
  if (!route.ok()) return ToGrpc(route.status());
  *response = std::move(*route);
  return grpc::Status::OK;
}

}  // namespace adit::server
