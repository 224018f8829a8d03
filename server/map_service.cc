#include "server/map_service.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <optional>
#include <set>
#include <thread>
#include <vector>

#include <grpc/grpc.h>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "backend/global_map.h"
#include "backend/loop_closure/join_evidence.h"
#include "backend/types/map_snapshot.h"
#include "backend/tiled_map.h"
#include "core/map_io.h"
#include "proto/convert.h"
#include "server/graph_worker.h"
#include "server/grpc_util.h"
#include "server/live_map.h"
#include "server/map_publisher.h"
#include "server/submap_store.h"

namespace adit::server {
namespace {

// A pose of GetTrajectories' answer until it is sent: the scan trajectory's TimedPose2 (32 B),
// the answer's TimedPose2 and Pose2 messages (~150 B with the allocator's overhead) and its
// serialised bytes (~31 B); measured ~260 B (read_budget_bench, 100 calls at once), rounded up.
constexpr int64_t kTrajectoryBytesPerPose = 288;

}  // namespace

absl::Status MapQueryOptions::Validate() const {
  if (read_budget_mb < 1 || read_budget_mb > (int64_t{1} << 30)) {
    return absl::InvalidArgumentError("--read-budget-mb: must be in [1, 2^30] MiB");
  }
  if (!(read_budget_wait_s >= 0 && read_budget_wait_s <= 600)) {
    return absl::InvalidArgumentError("--read-budget-wait-s: must be in [0, 600] s");
  }
  if (planner_cache_mb < 0 || planner_cache_mb > read_budget_mb) {
    return absl::InvalidArgumentError(absl::StrCat(
        "--planner-cache-mb: must be in [0, --read-budget-mb = ", read_budget_mb, "] MiB"));
  }
  if (plan_tiles_mb < 1 || plan_tiles_mb > read_budget_mb) {
    return absl::InvalidArgumentError("plan_tiles_mb: must be in [1, --read-budget-mb] MiB");
  }
  if (absl::Status s = planner.Validate(); !s.ok()) {
    return absl::InvalidArgumentError(absl::StrCat("planner.", s.message()));
  }
  return absl::OkStatus();
}

MapServiceImpl::MapServiceImpl(SubmapStore* store, GraphWorker* worker,
                               const Authenticator* authenticator, const MapQueryOptions& options,
                               const ServingGate* gate, MapPublisher* publisher)
    : store_(store),
      worker_(worker),
      authenticator_(authenticator),
      options_(options),
      gate_(gate),
      read_budget_("read budget (--read-budget-mb)", options.read_budget_mb << 20,
                   options.read_budget_wait_s),
      publisher_(publisher),
      watch_slots_(WatchSlotOptions{options.max_watchers, options.max_watchers_per_token,
                                    options.watch_write_deadline_s}) {}

absl::Status MapServiceImpl::Authorize(const grpc::ServerContext& context) const {
  auto principal = AuthenticateCall(*authenticator_, context);
  if (!principal.ok()) return principal.status();
  if (absl::Status s = CanRead(*principal); !s.ok()) return s;
  return gate_ != nullptr ? gate_->Check() : absl::OkStatus();
}

std::string MapServiceImpl::WatcherPrincipal(const grpc::ServerContext& context) const {
  if (!authenticator_->has_tokens()) return "loopback";
  const auto& metadata = context.client_metadata();
  const auto it = metadata.find("authorization");
  if (it == metadata.end()) return std::string();
  // The token as Authenticate reads it: "bearer" in any case and spaces name the same token.
  absl::string_view value(it->second.data(), it->second.size());
  constexpr absl::string_view kBearer = "bearer ";
  if (value.size() >= kBearer.size() &&
      absl::EqualsIgnoreCase(value.substr(0, kBearer.size()), kBearer)) {
    value.remove_prefix(kBearer.size());
  }
  return std::string(absl::StripAsciiWhitespace(value));
}

std::string MapServiceImpl::WatcherName(const grpc::ServerContext& context) const {
  absl::StatusOr<Principal> principal = AuthenticateCall(*authenticator_, context);
  if (!principal.ok() || principal->loopback_only_mode) {
    return "the loopback clients (no tokens file)";
  }
  if (principal->role == Role::kRobot) {
    return absl::StrCat("the robot token of '", principal->robot, "'");
  }
  return absl::StrCat("this ", ToString(principal->role), " token");
}

void JoinsToProto(const backend::MapSnapshot& snapshot,
                  const std::function<std::string(int32_t)>& name,
                  adit::v1::GetGraphResponse* out) {
  for (const backend::JoinSummary& j : backend::SummarizeJoins(snapshot)) {
    adit::v1::GraphJoin* join = out->add_joins();
    join->set_robot_a(name(j.robot_a));
    join->set_robot_b(name(j.robot_b));
    join->set_component_a(name(j.component_a));
    join->set_component_b(name(j.component_b));
    switch (j.state) {
      case backend::JoinState::kPending: join->set_state(adit::v1::JOIN_STATE_PENDING); break;
      case backend::JoinState::kAccepted: join->set_state(adit::v1::JOIN_STATE_ACCEPTED); break;
      case backend::JoinState::kRevised: join->set_state(adit::v1::JOIN_STATE_REVISED); break;
    }
    join->set_matches(j.matches);
    join->set_spread_a_m(j.spread_a_m);
    join->set_spread_b_m(j.spread_b_m);
    join->set_structure_ratio(j.structure_ratio);
  }
}

void MapServiceImpl::FillGraphHead(const backend::MapSnapshot& snapshot,
                                   adit::v1::GetGraphResponse* response) const {
  response->set_version(snapshot.version);
  response->set_final_chi2(snapshot.stats.final_chi2);
  response->set_last_update_s(snapshot.stats.last_update_s);
  JoinsToProto(snapshot, [this](int32_t id) { return RobotName(id); }, response);
}

adit::v1::GetGraphResponse MapServiceImpl::Joins() const {
  adit::v1::GetGraphResponse response;
  FillGraphHead(*worker_->snapshot(), &response);
  return response;
}

std::string MapServiceImpl::RobotName(int32_t id) const {
  auto name = store_->RobotName(id);
  return name ? *name : absl::StrCat("robot-", id);
}

int64_t MapServiceImpl::map_builds() const {
  absl::MutexLock lock(&cache_mutex_);
  return map_builds_;
}

int64_t MapServiceImpl::maps_from_tiles() const {
  absl::MutexLock lock(&cache_mutex_);
  return maps_from_tiles_;
}

namespace {

// A map larger than --max-map-cells is the request's fault, and no retry helps: INVALID_ARGUMENT
// naming what to change (the region, else the resolution). RESOURCE_EXHAUSTED stays for a map
// that fits but must wait for the cells of the builds running now (CellBudget).
absl::Status TooLarge(const adit::v1::GetMapRequest& request, const absl::Status& status) {
  if (status.code() != absl::StatusCode::kResourceExhausted) return status;
  return request.has_region()
             ? Invalid("region_min_x_m..region_max_y_m",
                       absl::StrCat(status.message(), " (--max-map-cells): ask for a smaller "
                                    "region or a coarser resolution_m"))
             : Invalid("resolution_m", absl::StrCat(status.message(), " (--max-map-cells): ask "
                                                    "for a coarser resolution_m or a region"));
}

}  // namespace

absl::StatusOr<std::shared_ptr<const adit::v1::GetMapResponse>> MapServiceImpl::BuildMap(
    const adit::v1::GetMapRequest& request) {
  // Validate the request.
  const adit::v1::MapFormat format = request.format() == adit::v1::MAP_FORMAT_UNSPECIFIED
                                         ? adit::v1::MAP_FORMAT_GRID
                                         : request.format();
  if (format != adit::v1::MAP_FORMAT_GRID && format != adit::v1::MAP_FORMAT_PNG &&
      format != adit::v1::MAP_FORMAT_PGM) {
    return Invalid("format", absl::StrCat("unknown map format ", int(request.format())));
  }
  double resolution_m = request.resolution_m();
  if (resolution_m == 0) resolution_m = options_.default_resolution_m;
  if (!std::isfinite(resolution_m) || !(resolution_m >= options_.min_resolution_m) ||
      resolution_m > options_.max_resolution_m) {
    return Invalid("resolution_m", absl::StrCat("must be in [", options_.min_resolution_m, ", ",
                                                options_.max_resolution_m, "], got ",
                                                proto_convert::ExactNumber(request.resolution_m())));
  }
  backend::GlobalMapOptions map_options;
  map_options.resolution_m = resolution_m;
  map_options.max_cells = options_.max_map_cells;
  if (request.has_region()) {
    const std::pair<const char*, double> values[] = {
        {"region_min_x_m", request.region_min_x_m()},
        {"region_min_y_m", request.region_min_y_m()},
        {"region_max_x_m", request.region_max_x_m()},
        {"region_max_y_m", request.region_max_y_m()}};
    for (const auto& [name, v] : values) {
      if (!std::isfinite(v)) return Invalid(name, "not finite");
    }
    if (!(request.region_max_x_m() > request.region_min_x_m())) {
      return Invalid("region_max_x_m", "must be greater than region_min_x_m");
    }
    if (!(request.region_max_y_m() > request.region_min_y_m())) {
      return Invalid("region_max_y_m", "must be greater than region_min_y_m");
    }
    map_options.region_min_m = Eigen::Vector2d(request.region_min_x_m(), request.region_min_y_m());
    map_options.region_max_m = Eigen::Vector2d(request.region_max_x_m(), request.region_max_y_m());
  }
  std::optional<int32_t> robot;
  if (!request.robot().empty()) {
    robot = store_->FindRobot(request.robot());
    if (!robot) return absl::NotFoundError(absl::StrCat("robot: unknown robot '", request.robot(), "'"));
  }

  std::shared_ptr<const backend::MapSnapshot> snapshot = worker_->snapshot();
  // At the tiles' resolution the live view's tiles are cut: the same cells, costing what the
  // region holds, without waiting; at an integer multiple of it (0.1 m from 0.05 m tiles) they
  // are sampled (TiledMap::AssembleCoarse: AssembleGlobalMap's geometry, and its cells for an
  // odd multiple; for an even one those of the map shifted by half a tile cell), instead of
  // drawing every submap, when the view shows the current snapshot. While the publisher follows the graph its latest view is at
  // most one redraw behind, and the answer is that view's (its version in the response); when it
  // idles its view may be old, so this call wakes it (the next ones are cut from its tiles) and
  // is drawn from the current snapshot's submaps, unless the view shows that snapshot already.
  std::shared_ptr<const MapView> view;
  const std::optional<int> coarse =
      publisher_ != nullptr
          ? backend::TileResolutionFactor(publisher_->options().resolution_m, resolution_m)
          : std::nullopt;
  if (publisher_ != nullptr && snapshot->version > 0 &&
      (resolution_m == publisher_->options().resolution_m || coarse)) {
    const bool following = publisher_->following();
    publisher_->Touch();
    std::shared_ptr<const MapView> latest = publisher_->latest();
    // A coarser resolution is sampled from a view of the current snapshot only: such reads were
    // always of the latest version (drawn from the submaps), and stay so.
    if (latest->version() > 0 &&
        ((following && !coarse) || latest->version() == snapshot->version)) {
      const int32_t component =
          robot ? latest->snapshot->ComponentOf(*robot) : backend::LargestComponent(*latest->snapshot);
      // A robot the view does not know yet (or no tiles of its component): the submaps.
      if (latest->MapOf(component) != nullptr) {
        view = std::move(latest);
        snapshot = view->snapshot;  // the version the tiles show
      }
    }
  }
  // One component only: the robot's, or the largest (-1: no submaps yet).
  map_options.component = robot ? snapshot->ComponentOf(*robot) : backend::LargestComponent(*snapshot);
  // Cache key: snapshot version + the component drawn + the normalised request (robots of one
  // component share the entry: they draw the same map).
  adit::v1::GetMapRequest normalised = request;
  normalised.set_format(format);
  normalised.set_resolution_m(resolution_m);
  normalised.clear_robot();
  const std::string key = absl::StrCat(snapshot->version, "|", map_options.component, "|",
                                       normalised.SerializeAsString());
  const auto cached = [&]() -> std::shared_ptr<const adit::v1::GetMapResponse> {
    absl::MutexLock lock(&cache_mutex_);
    for (auto it = cache_.begin(); it != cache_.end(); ++it) {
      if (it->first == key) {
        cache_.splice(cache_.begin(), cache_, it);
        return cache_.front().second;
      }
    }
    return nullptr;
  };
  if (auto hit = cached()) return hit;

  absl::StatusOr<core::GridGeometry> geometry = backend::GlobalMapGeometry(*snapshot, map_options);
  if (!geometry.ok()) return TooLarge(request, geometry.status());
  // A build holds about 8 B per cell: the grid's log-odds and known flags, its bytes, the answer.
  absl::StatusOr<MemoryBudget::Lease> lease = read_budget_.Acquire(
      int64_t{8} * geometry->width * geometry->height,
      absl::StrCat("GetMap of ", geometry->width, " x ", geometry->height, " cells"));
  // Larger than the whole budget: no retry helps, a client error like a map over the cells cap.
  if (!lease.ok() && MemoryBudget::NeverFits(lease.status())) return TooLarge(request, lease.status());
  if (!lease.ok()) return lease.status();
  if (auto hit = cached()) return hit;  // built by a call that held the budget meanwhile
  const std::shared_ptr<const backend::TiledMap> tiled =
      view != nullptr ? view->MapOf(map_options.component) : nullptr;
  absl::StatusOr<core::OccupancyGrid> grid =
      tiled == nullptr ? backend::AssembleGlobalMap(*snapshot, map_options)
      : coarse         ? tiled->AssembleCoarse(*coarse, resolution_m, map_options.region_min_m,
                                               map_options.region_max_m, map_options.max_cells)
                       : tiled->Assemble(map_options.region_min_m, map_options.region_max_m,
                                         map_options.max_cells);
  if (!grid.ok()) return TooLarge(request, grid.status());
  auto response = std::make_shared<adit::v1::GetMapResponse>();
  response->set_version(snapshot->version);
  const std::vector<int32_t> drawn = proto_convert::RobotsOfComponent(*snapshot, map_options.component);
  for (int32_t r : drawn) response->add_robots(RobotName(r));
  if (!drawn.empty()) response->set_component(RobotName(map_options.component));
  proto_convert::ToProto(grid->geometry(), response->mutable_geometry());
  if (format == adit::v1::MAP_FORMAT_GRID) {
    proto_convert::ToProto(*grid, response->mutable_grid());
  } else if (grid->width() > 0 && grid->height() > 0) {
    const core::MapImage image = core::RenderMap(*grid);
    if (format == adit::v1::MAP_FORMAT_PGM) {
      response->set_image(core::EncodePgm(image));
    } else {
      absl::StatusOr<std::string> png = core::EncodePng(image);
      if (!png.ok()) return png.status();
      response->set_image(std::move(*png));
    }
  }  // an empty map (no submaps yet) has an empty image
  std::shared_ptr<const adit::v1::GetMapResponse> frozen = std::move(response);
  {
    absl::MutexLock lock(&cache_mutex_);
    ++map_builds_;
    if (tiled != nullptr) ++maps_from_tiles_;
    cache_.emplace_front(key, frozen);
    while (int(cache_.size()) > std::max(0, options_.cache_entries)) cache_.pop_back();
  }
  return frozen;
}

grpc::Status MapServiceImpl::GetMap(grpc::ServerContext* context,
                                    const adit::v1::GetMapRequest* request,
                                    adit::v1::GetMapResponse* response) {
  if (auto s = Authorize(*context); !s.ok()) return ToGrpc(s);
  auto map = BuildMap(*request);
  if (!map.ok()) return ToGrpc(map.status());
  *response = **map;
  return grpc::Status::OK;
}

grpc::Status MapServiceImpl::WatchMap(grpc::ServerContext* context,
                                      const adit::v1::WatchMapRequest* request,
                                      grpc::ServerWriter<adit::v1::WatchMapUpdate>* writer) {
  if (auto s = Authorize(*context); !s.ok()) return ToGrpc(s);
  if (publisher_ == nullptr) return ToGrpc(absl::UnimplementedError("this server has no live view"));
  WatchOptions watch;
  if (request->trajectory_tail() < 0 || request->trajectory_tail() > 100000) {
    return ToGrpc(Invalid("trajectory_tail", "must be in [0, 100000]"));
  }
  watch.trajectory_tail = request->trajectory_tail() == 0 ? 200 : request->trajectory_tail();
  const double interval_s = request->min_interval_s() == 0 ? 0.2 : request->min_interval_s();
  if (!(interval_s >= 0.01 && interval_s <= 60)) {
    return ToGrpc(Invalid("min_interval_s", "must be 0 (0.2 s) or in [0.01, 60]"));
  }
  if (!request->robot().empty()) {
    watch.robot = store_->FindRobot(request->robot());
    if (!watch.robot) {
      return ToGrpc(absl::NotFoundError(absl::StrCat("robot: unknown robot '", request->robot(), "'")));
    }
  }
  watch.since_version = request->since_version();
  // Admission: watchers hold a gRPC thread each; one token holds a bounded share of them.
  absl::StatusOr<std::unique_ptr<WatchSlots::Slot>> slot = watch_slots_.Admit(
      WatcherPrincipal(*context), WatcherName(*context),
      [call = context->c_call()](const absl::Status& status) {
        // Sent ahead of the data the client did not read; the blocked Write fails.
        grpc_call_cancel_with_status(call, static_cast<grpc_status_code>(status.code()),
                                     std::string(status.message()).c_str(), nullptr);
      });
  if (!slot.ok()) return ToGrpc(slot.status());

  WatchSession session(watch, LiveMapSources{store_, activity_,
                                              [worker = worker_] { return worker->QueuedByRobot(); }});
  using Clock = std::chrono::steady_clock;
  const auto slice = std::chrono::milliseconds(250);  // cancellation is noticed within one
  const auto interval = std::chrono::duration_cast<Clock::duration>(
      std::chrono::duration<double>(interval_s));
  // The first update shows at least the graph's current snapshot (the publisher may have been
  // idle until this watcher came).
  const uint64_t current = worker_->snapshot()->version;
  std::shared_ptr<const MapView> view = publisher_->WaitNewer(current == 0 ? 0 : current - 1,
                                                              Clock::now() + slice);
  while (view->version() + 1 <= current && !context->IsCancelled()) {
    view = publisher_->WaitNewer(current - 1, Clock::now() + slice);
  }
  Clock::time_point last_sent{};
  while (!context->IsCancelled()) {
    if (std::optional<adit::v1::WatchMapUpdate> update = session.Next(*view)) {
      (*slot)->BeginWrite();  // blocks while the client does not read: the deadline is watched
      const bool written = writer->Write(*update);
      (*slot)->EndWrite();
      if (!written) break;  // the client went away, or it was dropped
      last_sent = Clock::now();
    }
    // Rate limit, then the next version (whatever the newest is by then).
    while (!context->IsCancelled() && Clock::now() < last_sent + interval) {
      std::this_thread::sleep_for(std::min<Clock::duration>(last_sent + interval - Clock::now(), slice));
    }
    view = publisher_->WaitNewer(session.version(), Clock::now() + slice);
  }
  return grpc::Status::OK;
}

grpc::Status MapServiceImpl::GetTrajectories(grpc::ServerContext* context,
                                             const adit::v1::GetTrajectoriesRequest* request,
                                             adit::v1::GetTrajectoriesResponse* response) {
  if (auto s = Authorize(*context); !s.ok()) return ToGrpc(s);
  std::vector<int32_t> robots;
  if (request->robots().empty()) {
    for (const StoredRobot& r : store_->Robots()) robots.push_back(r.id);
  } else {
    std::set<int32_t> named;  // a robot named twice is answered once
    for (int i = 0; i < request->robots_size(); ++i) {
      auto id = store_->FindRobot(request->robots(i));
      if (!id) {
        return ToGrpc(absl::NotFoundError(
            absl::StrCat("robots[", i, "]: unknown robot '", request->robots(i), "'")));
      }
      if (named.insert(*id).second) robots.push_back(*id);
    }
  }
  const std::shared_ptr<const backend::MapSnapshot> snapshot = worker_->snapshot();
  // Charged before it is built: each pose costs about kTrajectoryBytesPerPose.
  int64_t poses = 0;
  for (int32_t robot : robots) {
    for (auto it = snapshot->submaps.lower_bound(core::SubmapId{robot, 0});
         it != snapshot->submaps.end() && it->first.robot == robot; ++it) {
      poses += int64_t(it->second->scan_poses.size()) + 1;
    }
  }
  absl::StatusOr<MemoryBudget::Lease> lease =
      read_budget_.Acquire(poses * kTrajectoryBytesPerPose,
                           absl::StrCat("GetTrajectories of ", poses, " poses"));
  if (!lease.ok()) return ToGrpc(lease.status());
  response->set_version(snapshot->version);
  const proto_convert::RobotNamer name = [this](int32_t id) { return RobotName(id); };
  for (int32_t robot : robots) {
    adit::v1::Trajectory* t = response->add_trajectories();
    t->set_robot(RobotName(robot));
    proto_convert::SetComponent(*snapshot, robot, name, t);
    for (const core::TimedPose2& p : backend::ScanTrajectory(*snapshot, robot)) {
      proto_convert::ToProto(p, t->add_poses());
    }
    for (auto it = snapshot->submap_poses.lower_bound(core::SubmapId{robot, 0});
         it != snapshot->submap_poses.end() && it->first.robot == robot; ++it) {
      adit::v1::TimedPose2* p = t->add_submap_poses();
      const auto submap = snapshot->submaps.find(it->first);
      p->set_time_s(submap != snapshot->submaps.end() ? submap->second->first_scan_time_s : 0.0);
      proto_convert::ToProto(it->second, p->mutable_pose());
    }
  }
  call_leases_.Hold(context, *std::move(lease));  // until the answer has been sent
  return grpc::Status::OK;
}

grpc::Status MapServiceImpl::GetGraph(grpc::ServerContext* context,
                                      const adit::v1::GetGraphRequest* request,
                                      adit::v1::GetGraphResponse* response) {
  if (auto s = Authorize(*context); !s.ok()) return ToGrpc(s);
  const std::shared_ptr<const backend::MapSnapshot> snapshot = worker_->snapshot();
  FillGraphHead(*snapshot, response);
  if (request->joins_only()) return grpc::Status::OK;
  for (const auto& [id, pose] : snapshot->submap_poses) {
    adit::v1::GraphNode* node = response->add_nodes();
    node->set_robot(RobotName(id.robot));
    node->set_index(id.index);
    proto_convert::ToProto(pose, node->mutable_pose());
    node->set_component(RobotName(snapshot->ComponentOf(id.robot)));
  }
  for (const backend::Constraint& c : snapshot->constraints) {
    proto_convert::ToProto(c, RobotName(c.from.robot), RobotName(c.to.robot),
                           response->add_constraints());
  }
  return grpc::Status::OK;
}

grpc::Status MapServiceImpl::ListRobots(grpc::ServerContext* context,
                                        const adit::v1::ListRobotsRequest* request,
                                        adit::v1::ListRobotsResponse* response) {
  if (auto s = Authorize(*context); !s.ok()) return ToGrpc(s);
  const std::shared_ptr<const backend::MapSnapshot> snapshot = worker_->snapshot();
  const proto_convert::RobotNamer name = [this](int32_t id) { return RobotName(id); };
  const std::map<int32_t, int64_t> queued = worker_->QueuedByRobot();
  int64_t backlog = 0;
  for (const StoredRobot& r : store_->Robots()) {
    adit::v1::RobotInfo* info = response->add_robots();
    info->set_robot(r.name);
    info->set_robot_id(r.id);
    info->set_submaps(r.submaps);
    info->set_submaps_in_graph(SubmapsInGraph(*snapshot, r.id));
    if (const auto q = queued.find(r.id); q != queued.end()) {
      info->set_submaps_queued(q->second);
      backlog += q->second;
    }
    proto_convert::SetComponent(*snapshot, r.id, name, info);
  }
  response->set_submaps_queued(backlog);
  return grpc::Status::OK;
}

grpc::Status MapServiceImpl::GetSubmap(grpc::ServerContext* context,
                                       const adit::v1::GetSubmapRequest* request,
                                       adit::v1::GetSubmapResponse* response) {
  if (auto s = Authorize(*context); !s.ok()) return ToGrpc(s);
  auto id = store_->FindRobot(request->robot());
  if (!id) {
    return ToGrpc(absl::NotFoundError(absl::StrCat("robot: unknown robot '", request->robot(), "'")));
  }
  absl::StatusOr<std::string> bytes = store_->GetSubmapBytes(*id, request->index());
  if (!bytes.ok()) {
    if (absl::IsNotFound(bytes.status())) {
      return ToGrpc(absl::NotFoundError(
          absl::StrCat("index: robot '", request->robot(), "' has no submap ", request->index())));
    }
    return ToGrpc(bytes.status());
  }
  if (!response->mutable_submap()->ParseFromString(*bytes)) {
    return ToGrpc(absl::DataLossError(absl::StrCat("stored submap ", request->robot(), "/",
                                                   request->index(), " does not parse")));
  }
  return grpc::Status::OK;
}

}  // namespace adit::server
