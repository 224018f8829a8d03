// adit.v1.ExplorationService: the server tells each robot where to explore next (docs/design.md
// "Goal assignment for a fleet"). NextGoal finds the frontiers on the map of the robot's
// connected component (frontend/exploration's FindFrontiers on the component's global map at
// resolution_m, the map cached per (component, snapshot version)), ranks them with the
// coordination of server/exploration_service_goals.h, plans the best route_candidates with the
// component's C-space planner (MapServiceImpl::Route) and answers the best by
// discounted gain − beta × route cost, with its route.
// Thread-safety: gRPC calls handlers from many threads; the map cache is guarded by
// grids_mutex_, the assignments by decide_mutex_ (decisions take turns: two robots never take
// the same frontier), checked by clang's -Wthread-safety. Lock order: decide_mutex_, then the
// planner's locks inside MapServiceImpl::Route.
#pragma once

#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"

#include "adit/v1/exploration_service.grpc.pb.h"
#include "adit/v1/map_service.pb.h"
#include "frontend/exploration/exploration_grid.h"
#include "frontend/exploration/frontiers.h"
#include "server/auth.h"
#include "server/exploration_service_goals.h"
#include "server/serving_gate.h"

namespace adit::backend {
struct MapSnapshot;
}  // namespace adit::backend

namespace adit::server {

class GraphWorker;
class MapServiceImpl;
class SubmapStore;

// What a decision reads: the robots' ids, the graph's latest snapshot and the component's route
// planner (in the server: the store, the graph worker and MapServiceImpl::Route; a benchmark or
// test may give its own).
struct ExplorationSources {
  std::function<std::optional<int32_t>(const std::string& robot)> find_robot;
  std::function<std::shared_ptr<const backend::MapSnapshot>()> snapshot;
  std::function<absl::StatusOr<adit::v1::PlanRouteResponse>(const adit::v1::PlanRouteRequest&,
                                                            std::function<bool()> cancelled)>
      route;
  static ExplorationSources Of(SubmapStore* store, GraphWorker* worker, MapServiceImpl* maps);
};

struct ExplorationServiceOptions {
  GoalAssignerOptions assign;
  exploration::FrontierOptions frontiers;  // robot_radius_m, sensor_range_m, min_cells, ...
  double resolution_m = 0.2;               // of the map the frontiers are found on, [0.01, 1] m
  int cached_maps = 4;                     // (component, version) maps kept, [1, 64]
  int64_t max_map_cells = int64_t{16} << 20;  // a larger component map is refused
  absl::Status Validate() const;
};

class ExplorationServiceImpl final : public adit::v1::ExplorationService::Service {
 public:
  // `now_s` (monotonic seconds; empty: the steady clock) drives the goal leases.
  ExplorationServiceImpl(ExplorationSources sources, const Authenticator* authenticator,
                         const ExplorationServiceOptions& options,
                         const ServingGate* gate = nullptr, std::function<double()> now_s = {});

  grpc::Status NextGoal(grpc::ServerContext* context, const adit::v1::NextGoalRequest* request,
                        adit::v1::NextGoalResponse* response) override;

  // The decision for a request (no authentication); `cancelled` (may be null) stops the
  // route searches.
  absl::StatusOr<adit::v1::NextGoalResponse> Decide(const adit::v1::NextGoalRequest& request,
                                                    std::function<bool()> cancelled = nullptr)
      ABSL_LOCKS_EXCLUDED(decide_mutex_, grids_mutex_);

  // The goals held now, by robot id (tests, operations).
  std::map<int32_t, HeldGoal> HeldGoals() const ABSL_LOCKS_EXCLUDED(decide_mutex_);

 private:
  struct CachedGrid {
    int32_t component = -1;
    uint64_t version = 0;
    std::shared_ptr<const exploration::ExplorationGrid> grid;
  };
  // A validated request: the robot, the snapshot read, its component and where it stands.
  struct GoalQuery {
    int32_t robot = -1;
    std::shared_ptr<const backend::MapSnapshot> snapshot;
    int32_t component = -1;
    adit::v1::Pose2 start;
  };
  absl::StatusOr<GoalQuery> ReadRequest(const adit::v1::NextGoalRequest& request) const;
  absl::StatusOr<std::shared_ptr<const exploration::ExplorationGrid>> GridOf(
      const backend::MapSnapshot& snapshot, int32_t component) ABSL_LOCKS_EXCLUDED(grids_mutex_);
  // The C-space route from `start` to the candidate's goal.
  absl::StatusOr<adit::v1::PlanRouteResponse> RouteTo(const std::string& robot, const adit::v1::Pose2& start,
                                 const GoalCandidate& candidate,
                                 const std::function<bool()>& cancelled);
  // Plans the ranked candidates (at most route_candidates found routes, 2 × as many tries) and
  // assigns the best; false when none has a route.
  absl::StatusOr<bool> AssignBest(int32_t robot, const std::string& name, int32_t component,
                                  const adit::v1::Pose2& start,
                                  const std::vector<GoalCandidate>& candidates,
                                  const std::function<bool()>& cancelled,
                                  adit::v1::NextGoalResponse* response)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(decide_mutex_);

  ExplorationSources sources_;
  const Authenticator* authenticator_;  // NextGoal's; Decide does not authenticate
  ExplorationServiceOptions options_;
  const ServingGate* gate_;

  mutable absl::Mutex grids_mutex_;
  std::vector<CachedGrid> grids_ ABSL_GUARDED_BY(grids_mutex_);  // most recent last
  mutable absl::Mutex decide_mutex_;
  GoalAssigner assigner_ ABSL_GUARDED_BY(decide_mutex_);
};

}  // namespace adit::server
