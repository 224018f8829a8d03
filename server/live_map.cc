#include "server/live_map.h"

#include <algorithm>
#include <set>

#include "backend/global_map.h"
#include "proto/convert.h"
#include "server/submap_store.h"

namespace adit::server {

int64_t SubmapsInGraph(const backend::MapSnapshot& snapshot, int32_t robot) {
  int64_t n = 0;
  for (auto it = snapshot.submaps.lower_bound(core::SubmapId{robot, 0});
       it != snapshot.submaps.end() && it->first.robot == robot; ++it) {
    ++n;
  }
  return n;
}

WatchSession::WatchSession(const WatchOptions& options, LiveMapSources sources)
    : options_(options), sources_(std::move(sources)), version_(options.since_version) {}

int64_t WatchSession::EstimateUpdateBytes(const MapView& view) const {
  // Wire bytes per item, rounded up: a tail pose (time, x, y, θ and the tags), a robot's status
  // without its tail, a loop closure (names, indices, two poses), a tile's header.
  constexpr int64_t kPose = 48, kRobot = 160, kLoopClosure = 160, kTile = 32;
  const backend::MapSnapshot& snapshot = *view.snapshot;
  const int32_t component = options_.robot ? snapshot.ComponentOf(*options_.robot)
                                            : backend::LargestComponent(snapshot);
  int64_t bytes = 256;
  const std::shared_ptr<const backend::TiledMap> map = view.MapOf(component);
  if (map != nullptr) {
    const bool all = first_ || component != component_;
    for (const auto& tile : map->ChangedSince(all ? 0 : version_)) {
      bytes += kTile + int64_t(tile->compressed.zlib().size());
    }
  }
  const size_t tail = size_t(std::max(1, options_.trajectory_tail));
  for (int32_t robot : proto_convert::RobotsOfComponent(snapshot, component)) {
    size_t poses = 0;
    for (auto it = snapshot.submaps.lower_bound(core::SubmapId{robot, 0});
         it != snapshot.submaps.end() && it->first.robot == robot && poses < tail; ++it) {
      poses += it->second->scan_poses.size();
    }
    bytes += kRobot + kPose * int64_t(std::min(poses, tail));
  }
  for (const backend::Constraint& c : snapshot.constraints) {
    if (c.type == backend::ConstraintType::kLoopClosure ||
        c.type == backend::ConstraintType::kInterRobot) {
      bytes += kLoopClosure;
    }
  }
  return bytes + 32 * int64_t(snapshot.robot_component.size());
}

std::optional<adit::v1::WatchMapUpdate> WatchSession::Next(const MapView& view) {
  const backend::MapSnapshot& snapshot = *view.snapshot;
  if (!first_ && view.version() == version_) return std::nullopt;
  const int32_t component = options_.robot ? snapshot.ComponentOf(*options_.robot)
                                            : backend::LargestComponent(snapshot);
  const auto name = [&](int32_t id) {
    std::optional<std::string> n =
        sources_.store != nullptr ? sources_.store->RobotName(id) : std::nullopt;
    return n ? *n : std::to_string(id);
  };
  // Full: the first update (unless the watcher resumes a version it holds of this component:
  // it cannot say which, so a resume follows the component it asks for) or a new component.
  const bool full =
      (first_ && options_.since_version == 0) || (!first_ && component != component_) ||
      (first_ && options_.since_version > view.version());  // a version this server never had
  first_ = false;
  adit::v1::WatchMapUpdate update;
  update.set_version(view.version());
  if (component >= 0) update.set_component(name(component));
  update.set_full(full);
  const std::shared_ptr<const backend::TiledMap> map = view.MapOf(component);
  update.set_resolution_m(map ? map->options().resolution_m : 0);
  update.set_tile_size_cells(map ? map->options().tile_size_cells : 0);
  if (map != nullptr) {
    for (const auto& tile : map->ChangedSince(full ? 0 : version_)) {
      if (full && tile->cells.empty()) continue;  // a full set has no clears
      adit::v1::MapTile* out = update.add_tiles();
      out->set_tile_x(tile->tile_x);
      out->set_tile_y(tile->tile_y);
      out->set_version(tile->version);
      const std::string_view zlib = tile->compressed.zlib();
      out->set_cells_zlib(zlib.data(), zlib.size());
    }
  }

  // Robots of the component: status, pose, tail.
  const std::map<int32_t, RobotActivity> activity =
      sources_.activity ? sources_.activity() : std::map<int32_t, RobotActivity>{};
  const std::map<int32_t, int64_t> queued =
      sources_.queued ? sources_.queued() : std::map<int32_t, int64_t>{};
  const auto now = std::chrono::steady_clock::now();
  for (int32_t robot : proto_convert::RobotsOfComponent(snapshot, component)) {
    adit::v1::RobotStatus* status = update.add_robots();
    status->set_robot(name(robot));
    status->set_robot_id(robot);
    status->set_component(name(component));
    const int64_t in_graph = SubmapsInGraph(snapshot, robot);
    status->set_submaps_in_graph(in_graph);
    status->set_submaps_acknowledged(sources_.store != nullptr ? sources_.store->NextIndex(robot)
                                                               : in_graph);
    if (const auto q = queued.find(robot); q != queued.end()) status->set_submaps_queued(q->second);
    const auto act = activity.find(robot);
    status->set_connected(act != activity.end() && act->second.open_streams > 0);
    status->set_last_ack_age_s(
        act != activity.end() && act->second.last_ack
            ? std::chrono::duration<double>(now - *act->second.last_ack).count()
            : -1.0);
    const std::vector<core::TimedPose2> tail = backend::ScanTrajectoryTail(
        snapshot, robot, size_t(std::max(1, options_.trajectory_tail)));
    if (!tail.empty()) {
      proto_convert::ToProto(tail.back().pose, status->mutable_pose());
      status->set_pose_time_s(tail.back().time_s);
    }
    for (const core::TimedPose2& pose : tail) {
      proto_convert::ToProto(pose, status->add_trajectory_tail());
    }
  }
  // Loop closures of the component (both ends in it).
  for (const backend::Constraint& c : snapshot.constraints) {
    if (c.type != backend::ConstraintType::kLoopClosure &&
        c.type != backend::ConstraintType::kInterRobot) {
      continue;
    }
    if (snapshot.ComponentOf(c.from.robot) != component ||
        snapshot.ComponentOf(c.to.robot) != component) {
      continue;
    }
    const auto from = snapshot.submap_poses.find(c.from);
    const auto to = snapshot.submap_poses.find(c.to);
    if (from == snapshot.submap_poses.end() || to == snapshot.submap_poses.end()) continue;
    adit::v1::LoopClosure* out = update.add_loop_closures();
    out->set_id(c.id.value);
    out->set_from_robot(name(c.from.robot));
    out->set_from_index(c.from.index);
    out->set_to_robot(name(c.to.robot));
    out->set_to_index(c.to.index);
    out->set_type(proto_convert::ToProto(c.type));
    out->set_status(proto_convert::ToProto(c.status));
    proto_convert::ToProto(from->second, out->mutable_from_pose());
    proto_convert::ToProto(to->second, out->mutable_to_pose());
  }
  std::set<int32_t> components;
  for (const auto& [robot, root] : snapshot.robot_component) components.insert(root);
  for (int32_t root : components) update.add_components(name(root));
  int64_t backlog = 0;
  for (const auto& [robot, n] : queued) backlog += n;
  update.set_submaps_queued(backlog);
  update.set_seconds_since_optimized(
      std::chrono::duration<double>(now - snapshot.published_at).count());
  version_ = view.version();
  component_ = component;
  return update;
}

}  // namespace adit::server
