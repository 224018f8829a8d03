#include "server/exploration_service.h"

#include <chrono>
#include <cmath>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "backend/global_map.h"
#include "backend/types/map_snapshot.h"
#include "server/graph_worker.h"
#include "server/grpc_util.h"
#include "server/map_service.h"
#include "server/submap_store.h"

namespace adit::server {
namespace {

using adit::v1::NextGoalResponse;

// The 1 m cell of a goal (map frame): a frontier's id while its goal stays in it.
uint64_t FrontierId(const Eigen::Vector2d& goal_m) {
  const auto qx = uint32_t(int32_t(std::floor(goal_m.x())));
  const auto qy = uint32_t(int32_t(std::floor(goal_m.y())));
  return (uint64_t(qx) << 32) | qy;
}

std::vector<GoalCandidate> Candidates(const exploration::FrontierSearch& search) {
  std::vector<GoalCandidate> out;
  for (const exploration::Frontier& f : search.frontiers) {
    if (!f.reachable) continue;
    out.push_back({FrontierId(f.goal_m), f.goal_m, f.facing_rad, f.gain_m2, f.path_cost_m});
  }
  return out;
}

std::function<double()> SteadyClock() {
  const auto t0 = std::chrono::steady_clock::now();
  return [t0] { return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(); };
}

}  // namespace

absl::Status ExplorationServiceOptions::Validate() const {
  if (absl::Status s = assign.Validate(); !s.ok()) return s;
  if (absl::Status s = frontiers.Validate(); !s.ok()) return s;
  if (!(resolution_m >= 0.01 && resolution_m <= 1)) {
    return absl::InvalidArgumentError(
        absl::StrCat("resolution_m: must be in [0.01, 1] m, got ", resolution_m));
  }
  if (cached_maps < 1 || cached_maps > 64) {
    return absl::InvalidArgumentError(absl::StrCat("cached_maps: must be in [1, 64], got ", cached_maps));
  }
  if (max_map_cells < 1) return absl::InvalidArgumentError("max_map_cells: must be >= 1");
  return absl::OkStatus();
}

ExplorationSources ExplorationSources::Of(SubmapStore* store, GraphWorker* worker,
                                          MapServiceImpl* maps) {
  ExplorationSources sources;
  sources.find_robot = [store](const std::string& robot) { return store->FindRobot(robot); };
  sources.snapshot = [worker] { return worker->snapshot(); };
  sources.route = [maps](const adit::v1::PlanRouteRequest& request,
                         std::function<bool()> cancelled) {
    return maps->Route(request, std::move(cancelled));
  };
  return sources;
}

ExplorationServiceImpl::ExplorationServiceImpl(ExplorationSources sources,
                                               const Authenticator* authenticator,
                                               const ExplorationServiceOptions& options,
                                               const ServingGate* gate,
                                               std::function<double()> now_s)
    : sources_(std::move(sources)),
      authenticator_(authenticator),
      options_(options),
      gate_(gate),
      assigner_(options.assign, now_s ? std::move(now_s) : SteadyClock()) {}

std::map<int32_t, HeldGoal> ExplorationServiceImpl::HeldGoals() const {
  absl::MutexLock lock(&decide_mutex_);
  return assigner_.held();
}

absl::StatusOr<std::shared_ptr<const exploration::ExplorationGrid>> ExplorationServiceImpl::GridOf(
    const backend::MapSnapshot& snapshot, int32_t component) {
  {
    absl::MutexLock lock(&grids_mutex_);
    for (const CachedGrid& cached : grids_) {
      if (cached.component == component && cached.version == snapshot.version) return cached.grid;
    }
  }
  backend::GlobalMapOptions map_options;
  map_options.resolution_m = options_.resolution_m;
  map_options.component = component;
  map_options.max_cells = options_.max_map_cells;
  absl::StatusOr<core::OccupancyGrid> map = backend::AssembleGlobalMap(snapshot, map_options);
  if (!map.ok()) return map.status();
  auto grid = std::make_shared<const exploration::ExplorationGrid>(
      exploration::ExplorationGrid::FromOccupancyGrid(*map));
  absl::MutexLock lock(&grids_mutex_);
  grids_.push_back({component, snapshot.version, grid});
  if (int(grids_.size()) > options_.cached_maps) grids_.erase(grids_.begin());
  return grid;
}

absl::StatusOr<adit::v1::PlanRouteResponse> ExplorationServiceImpl::RouteTo(
    const std::string& robot, const adit::v1::Pose2& start, const GoalCandidate& candidate,
    const std::function<bool()>& cancelled) {
  adit::v1::PlanRouteRequest request;
  request.set_robot(robot);
  *request.mutable_start() = start;
  request.set_goal_x_m(candidate.goal_m.x());
  request.set_goal_y_m(candidate.goal_m.y());
  return sources_.route(request, cancelled);
}

namespace {

void SetRoute(const adit::v1::PlanRouteResponse& route, const GoalCandidate& goal,
              NextGoalResponse* response) {
  response->set_reason(NextGoalResponse::FRONTIER);
  response->mutable_goal()->set_x_m(goal.goal_m.x());
  response->mutable_goal()->set_y_m(goal.goal_m.y());
  response->mutable_goal()->set_theta_rad(goal.heading_rad);
  response->mutable_route()->CopyFrom(route.path());
  response->set_route_length_m(route.length_m());
  response->set_route_cost(route.cost());
  response->set_frontier_id(goal.id);
  response->set_frontier_gain_m2(goal.gain_m2);
}

}  // namespace

absl::StatusOr<bool> ExplorationServiceImpl::AssignBest(
    int32_t robot, const std::string& name, int32_t component, const adit::v1::Pose2& start,
    const std::vector<GoalCandidate>& candidates, const std::function<bool()>& cancelled,
    NextGoalResponse* response) {
  const std::vector<ScoredCandidate> ranked = assigner_.Rank(robot, component, candidates);
  const int wanted = options_.assign.route_candidates;
  std::optional<ScoredCandidate> best;
  std::optional<adit::v1::PlanRouteResponse> best_route;
  int found = 0, tries = 0;
  for (const ScoredCandidate& scored : ranked) {
    if (found >= wanted || tries >= 2 * wanted) break;
    // The grid cost is about a lower bound of the route's: later candidates would not win.
    if (best && scored.utility <= best->utility) break;
    ++tries;
    absl::StatusOr<adit::v1::PlanRouteResponse> routed = RouteTo(name, start, scored.candidate, cancelled);
    if (!routed.ok()) return routed.status();
    if (!routed->found()) {
      assigner_.Blacklist(robot, scored.candidate.goal_m);
      continue;
    }
    ++found;
    const ScoredCandidate rescored = assigner_.Rescore(scored, routed->cost());
    if (!best || rescored.utility > best->utility) {
      best = rescored;
      best_route = *std::move(routed);
    }
  }
  if (!best) return false;
  assigner_.Assign(robot, component, *best);
  SetRoute(*best_route, best->candidate, response);
  response->set_utility(best->utility);
  response->set_detail(absl::StrFormat(
      "frontier: gain %.1f m² (%.0f %% kept by the discount around the other robots' goals), "
      "route %.1f m, cost %.1f; %d of %d frontiers planned",
      best->candidate.gain_m2, 100 * best->discount, best_route->length_m(), best_route->cost(),
      tries, int(ranked.size())));
  return true;
}

absl::StatusOr<ExplorationServiceImpl::GoalQuery> ExplorationServiceImpl::ReadRequest(
    const adit::v1::NextGoalRequest& request) const {
  if (absl::Status s = options_.Validate(); !s.ok()) return s;
  if (request.robot().empty()) return Invalid("robot", "required");
  GoalQuery query;
  const std::optional<int32_t> robot = sources_.find_robot(request.robot());
  if (!robot) return absl::NotFoundError(absl::StrCat("robot: unknown robot '", request.robot(), "'"));
  query.robot = *robot;
  if (request.has_start()) {
    const adit::v1::Pose2& s = request.start();
    if (!std::isfinite(s.x_m()) || !std::isfinite(s.y_m()) || !std::isfinite(s.theta_rad())) {
      return Invalid("start", "not finite");
    }
  }
  query.snapshot = sources_.snapshot();
  query.component = query.snapshot->ComponentOf(*robot);
  if (!query.snapshot->robot_component.contains(*robot)) {
    return absl::FailedPreconditionError(absl::StrCat(
        "robot: the component of '", request.robot(), "' (component ", query.component,
        ") has no map yet: upload submaps first"));
  }
  query.start = request.start();
  if (!request.has_start()) {
    const std::vector<core::TimedPose2> tail =
        backend::ScanTrajectoryTail(*query.snapshot, *robot, 1);
    if (tail.empty()) {
      return absl::FailedPreconditionError(
          absl::StrCat("robot: '", request.robot(), "' has no pose in the map yet"));
    }
    query.start.set_x_m(tail.back().pose.x());
    query.start.set_y_m(tail.back().pose.y());
    query.start.set_theta_rad(tail.back().pose.theta());
  }
  return query;
}

absl::StatusOr<NextGoalResponse> ExplorationServiceImpl::Decide(
    const adit::v1::NextGoalRequest& request, std::function<bool()> cancelled) {
  const auto t0 = std::chrono::steady_clock::now();
  absl::StatusOr<GoalQuery> query = ReadRequest(request);
  if (!query.ok()) return query.status();
  const int32_t robot = query->robot;
  const int32_t component = query->component;
  const backend::MapSnapshot* snapshot = query->snapshot.get();
  const adit::v1::Pose2& start = query->start;
  absl::StatusOr<std::shared_ptr<const exploration::ExplorationGrid>> grid =
      GridOf(*snapshot, component);
  if (!grid.ok()) return grid.status();
  const exploration::FrontierSearch search =
      exploration::FindFrontiers(**grid, {start.x_m(), start.y_m()}, options_.frontiers);
  const std::vector<GoalCandidate> candidates = Candidates(search);

  NextGoalResponse response;
  response.set_robot(request.robot());
  response.set_component(component);
  response.set_map_version(snapshot->version);
  response.set_frontiers(int32_t(search.frontiers.size()));
  {
    absl::MutexLock lock(&decide_mutex_);
    assigner_.Expire();
    if (request.goal_not_reached()) {
      if (std::optional<HeldGoal> held = assigner_.HeldBy(robot)) {
        assigner_.Blacklist(robot, held->candidate.goal_m);
      }
    }
    const std::string withdrawn = assigner_.Withdraw(robot, component);
    response.set_withdrawn(!withdrawn.empty());
    bool answered = false;
    if (std::optional<HeldGoal> kept = assigner_.Keep(robot, candidates)) {
      absl::StatusOr<adit::v1::PlanRouteResponse> routed = RouteTo(request.robot(), start, kept->candidate, cancelled);
      if (!routed.ok()) return routed.status();
      if (routed->found()) {
        SetRoute(*routed, kept->candidate, &response);
        response.set_utility(kept->utility);
        response.set_kept(true);
        response.set_detail(absl::StrFormat("frontier: the robot's goal, kept (gain %.1f m²)",
                                            kept->candidate.gain_m2));
        answered = true;
      } else {
        assigner_.Blacklist(robot, kept->candidate.goal_m);
      }
    }
    if (!answered) {
      absl::StatusOr<bool> assigned = AssignBest(robot, request.robot(), component, start,
                                                 candidates, cancelled, &response);
      if (!assigned.ok()) return assigned.status();
      answered = *assigned;
    }
    if (!answered) {
      assigner_.Release(robot);
      const bool none = search.frontiers.empty();
      response.set_reason(none ? NextGoalResponse::NO_FRONTIERS : NextGoalResponse::UNREACHABLE);
      response.set_detail(
          none ? "no_frontiers: nothing left to explore on this component's map"
               : absl::StrFormat("unreachable: %d frontiers, none this robot may take has a route "
                                 "(taken by other robots, given up, or no route)",
                                 int(search.frontiers.size())));
    }
    if (!withdrawn.empty()) response.set_detail(absl::StrCat(withdrawn, "; ", response.detail()));
  }
  response.set_seconds(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  return response;
}

grpc::Status ExplorationServiceImpl::NextGoal(grpc::ServerContext* context,
                                              const adit::v1::NextGoalRequest* request,
                                              adit::v1::NextGoalResponse* response) {
  auto principal = AuthenticateForRobot(*authenticator_, *context, request->robot(), "ask goals");
  if (!principal.ok()) return ToGrpc(principal.status());
  if (gate_ != nullptr) {
    if (absl::Status s = gate_->Check(); !s.ok()) return ToGrpc(s);
  }
  auto decided = Decide(*request, [context] { return context->IsCancelled(); });
  if (!decided.ok()) return ToGrpc(decided.status());
  *response = std::move(*decided);
  return grpc::Status::OK;
}

}  // namespace adit::server
