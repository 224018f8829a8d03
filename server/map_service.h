// adit.v1.MapService: queries of the current map, trajectories, graph, robots and stored
// submaps. Every query reads the latest immutable MapSnapshot (GraphWorker::snapshot()), so it
// never waits for an optimisation. GetMap draws one connected component of the graph (that of
// the request's robot, else the one with the most submaps: backend::LargestComponent); its
// results are cached by (snapshot version, component, request without the robot).
// Errors name the offending request field, e.g. "resolution_m: must be in [0.001, 10]".
// Memory: GetMap builds, GetTrajectories answers, /api/watch bodies and PlanRoute's grids share
// one byte budget (read_budget(), server/memory_budget.h: a call that does not fit waits, then
// RESOURCE_EXHAUSTED naming the budget); GetTrajectories answers each robot once however often
// it is named. PlanRoute keeps a planner per component (backend/planning) in a cache evicted by
// LRU within planner_cache_mb of that budget (each cached planner holds a lease of its grids'
// bytes; components that no longer exist are dropped); its C-space follows the map
// versions, rebuilding only the tiles a new version changed; plans of one component are serialised
// by that planner's mutex. At the live view's resolution the planner's map comes from the
// publisher's tiles (planning::TiledCostGrid: only the map tiles redrawn since the planner's
// version are converted, and only the C-space tiles whose window meets the cells whose cost
// changed are rebuilt). It plans on the latest view without waiting while the component is
// being planned on (within plan_follow_s of the last PlanRoute: the publisher follows the
// snapshots, its view at most one redraw behind); after a pause, or when the view lacks the
// component, it waits up to plan_wait_s for the publisher's next view when the latest is older
// than the graph's snapshot. The response's `version` is the map version planned on.
// Without a view of the robot's component the map is drawn from the submaps (AssembleGlobalMap).
// PlanRoute and its planner cache are in server/plan_route.cc.
// Thread-safety: handlers run on many gRPC threads; the cache has its own mutex, the planner
// cache too (each planner one more); the guarded fields are checked by clang's -Wthread-safety.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <list>
#include <map>
#include <memory>
#include <string>
#include <utility>

#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "adit/v1/map_service.grpc.pb.h"
#include "backend/planning/planner.h"
#include "server/auth.h"
#include "server/call_leases.h"
#include "server/memory_budget.h"
#include "server/robot_service.h"
#include "server/serving_gate.h"
#include "server/watch_slots.h"

namespace adit::backend {
class TiledMap;
struct MapSnapshot;
}  // namespace adit::backend

namespace adit::server {

class GraphWorker;
class MapPublisher;
class SubmapStore;

// The snapshot's joins (backend::SummarizeJoins) into `out`'s joins, robots named by `name`
// (GetGraph's and the web page's /api/joins).
void JoinsToProto(const backend::MapSnapshot& snapshot,
                  const std::function<std::string(int32_t)>& name,
                  adit::v1::GetGraphResponse* out);

struct MapQueryOptions {
  double default_resolution_m = 0.05;
  double min_resolution_m = 0.001;
  double max_resolution_m = 10.0;
  int64_t max_map_cells = int64_t{64} << 20;  // AssembleGlobalMap limit (ResourceExhausted)
  // The read budget, MiB (--read-budget-mb): what GetMap builds (8 B per cell), GetTrajectories
  // answers, /api/watch bodies and PlanRoute's grids (the planner cache's included) hold at once.
  // A call that does not fit waits up to read_budget_wait_s for room, then RESOURCE_EXHAUSTED.
  int64_t read_budget_mb = 1024;
  double read_budget_wait_s = 10.0;
  // Of the read budget, the planners kept between calls (LRU by component), MiB, and the C-space
  // tiles one planner keeps (built as the search reaches them; beyond: dropped and rebuilt).
  int64_t planner_cache_mb = 256;
  int64_t plan_tiles_mb = 64;
  int cache_entries = 8;                       // GetMap results kept (per snapshot version)
  // WatchMap streams open at once (each holds a gRPC thread), of which one token may hold
  // max_watchers_per_token (without a tokens file: the loopback clients together); a watcher
  // whose update is not accepted for watch_write_deadline_s is dropped, and when all are taken
  // the one stalled longest makes room (server/watch_slots.h). Beyond: RESOURCE_EXHAUSTED.
  int max_watchers = 32;
  int max_watchers_per_token = 8;
  double watch_write_deadline_s = 30.0;
  // PlanRoute: the robots' footprint and the planner (the map is planned on at
  // default_resolution_m).
  backend::planning::FootprintOptions footprint;
  int heading_bins = 64;
  backend::planning::PlannerOptions planner;
  // Plan on the live view's tiles when there is a publisher (false: always AssembleGlobalMap).
  bool plan_on_tiles = true;
  // A component planned on within this long takes the latest view without waiting for a newer
  // one (keep it below the publisher's idle time, ServerOptions::map_publisher.idle_after_s).
  double plan_follow_s = 5.0;
  // Otherwise, when the latest view is older than the graph's snapshot or lacks the component,
  // PlanRoute waits up to this long for the publisher's next view (a paused one catches up).
  double plan_wait_s = 1.0;
  // The read budget's, the planner cache's and the planner's ranges (errors name the flag).
  absl::Status Validate() const;
};

class MapServiceImpl final : public adit::v1::MapService::Service {
 public:
  // `gate` (may be null: always open) answers UNAVAILABLE while the server restores;
  // `publisher` (may be null) holds the live view's tiles.
  MapServiceImpl(SubmapStore* store, GraphWorker* worker, const Authenticator* authenticator,
                 const MapQueryOptions& options, const ServingGate* gate = nullptr,
                 MapPublisher* publisher = nullptr);

  grpc::Status GetMap(grpc::ServerContext* context, const adit::v1::GetMapRequest* request,
                      adit::v1::GetMapResponse* response) override;
  grpc::Status GetTrajectories(grpc::ServerContext* context,
                               const adit::v1::GetTrajectoriesRequest* request,
                               adit::v1::GetTrajectoriesResponse* response) override;
  grpc::Status GetGraph(grpc::ServerContext* context, const adit::v1::GetGraphRequest* request,
                        adit::v1::GetGraphResponse* response) override;
  grpc::Status ListRobots(grpc::ServerContext* context,
                          const adit::v1::ListRobotsRequest* request,
                          adit::v1::ListRobotsResponse* response) override;
  grpc::Status GetSubmap(grpc::ServerContext* context, const adit::v1::GetSubmapRequest* request,
                         adit::v1::GetSubmapResponse* response) override;
  grpc::Status PlanRoute(grpc::ServerContext* context, const adit::v1::PlanRouteRequest* request,
                         adit::v1::PlanRouteResponse* response) override;
  grpc::Status WatchMap(grpc::ServerContext* context, const adit::v1::WatchMapRequest* request,
                        grpc::ServerWriter<adit::v1::WatchMapUpdate>* writer) override;

  // The robots' activity for the live view's status (set once, before serving).
  void SetRobotActivity(std::function<std::map<int32_t, RobotActivity>()> activity) {
    activity_ = std::move(activity);
  }
  int watchers() const { return watch_slots_.open(); }
  WatchSlots& watch_slots() { return watch_slots_; }
  // The read budget shared by GetMap, GetTrajectories, PlanRoute and the web server's /api/watch.
  MemoryBudget& read_budget() { return read_budget_; }
  // Leases held until their call's answer is sent; the server installs its interceptor.
  CallLeases& call_leases() { return call_leases_; }
  // Planners cached and the bytes of the read budget they hold (tests, operations).
  int planners_cached() const ABSL_LOCKS_EXCLUDED(planners_mutex_);
  int64_t planner_cache_bytes() const ABSL_LOCKS_EXCLUDED(planners_mutex_);

  // The route for a request (no authentication). `cancelled` (may be null) is polled between
  // expansions: true stops the search (CANCELLED).
  absl::StatusOr<adit::v1::PlanRouteResponse> Route(const adit::v1::PlanRouteRequest& request,
                                                    std::function<bool()> cancelled = nullptr)
      ABSL_LOCKS_EXCLUDED(planners_mutex_);

  // GetGraph's answer with joins_only (no authentication): the latest snapshot's version, χ²
  // and joins (the web page's /api/joins).
  adit::v1::GetGraphResponse Joins() const;

  // The map for a request (no authentication), through the cache.
  absl::StatusOr<std::shared_ptr<const adit::v1::GetMapResponse>> BuildMap(
      const adit::v1::GetMapRequest& request) ABSL_LOCKS_EXCLUDED(cache_mutex_);
  int64_t map_builds() const ABSL_LOCKS_EXCLUDED(cache_mutex_);  // cache misses so far (tests)
  // Of which cut from the live view's tiles.
  int64_t maps_from_tiles() const ABSL_LOCKS_EXCLUDED(cache_mutex_);

 private:
  struct ComponentPlanner;  // server/plan_route.cc
  absl::Status Authorize(const grpc::ServerContext& context) const;
  std::string RobotName(int32_t id) const;
  // GetGraph's version, χ², update time and joins.
  void FillGraphHead(const backend::MapSnapshot& snapshot, adit::v1::GetGraphResponse* response) const;
  // WatchMap's cap key: the call's bearer token (without a tokens file: "loopback", all of
  // them together), and its name in messages (never the token).
  std::string WatcherPrincipal(const grpc::ServerContext& context) const;
  std::string WatcherName(const grpc::ServerContext& context) const;
  // The component's planner (created on first use, made the most recently used); drops the
  // planners of components that are not in `snapshot`.
  std::shared_ptr<ComponentPlanner> PlannerOf(int32_t component,
                                              const backend::MapSnapshot& snapshot)
      ABSL_LOCKS_EXCLUDED(planners_mutex_);
  // Drops `drop` (may be null) from the cache, then evicts idle planners, least recently used
  // first, while the cache holds more than planner_cache_mb.
  void TrimPlanners(const ComponentPlanner* drop) ABSL_LOCKS_EXCLUDED(planners_mutex_);
  // The live view's tiles to plan on (nullptr: draw from the submaps).
  std::shared_ptr<const backend::TiledMap> PlanningTiles(int32_t robot, int32_t component,
                                                         uint64_t snapshot_version,
                                                         ComponentPlanner& planner);

  SubmapStore* store_;
  GraphWorker* worker_;
  const Authenticator* authenticator_;
  MapQueryOptions options_;
  const ServingGate* gate_;
  MemoryBudget read_budget_;
  CallLeases call_leases_;  // after read_budget_: its leases are returned first
  mutable absl::Mutex cache_mutex_;
  // Most recently used first: (key, response); the key includes the snapshot version.
  std::list<std::pair<std::string, std::shared_ptr<const adit::v1::GetMapResponse>>> cache_
      ABSL_GUARDED_BY(cache_mutex_);
  int64_t map_builds_ ABSL_GUARDED_BY(cache_mutex_) = 0;
  int64_t maps_from_tiles_ ABSL_GUARDED_BY(cache_mutex_) = 0;
  MapPublisher* publisher_;
  std::function<std::map<int32_t, RobotActivity>()> activity_;
  WatchSlots watch_slots_;  // WatchMap's admission and write deadline
  mutable absl::Mutex planners_mutex_;
  // Most recently used first: (component root, its planner).
  std::list<std::pair<int32_t, std::shared_ptr<ComponentPlanner>>> planners_
      ABSL_GUARDED_BY(planners_mutex_);
};

}  // namespace adit::server
