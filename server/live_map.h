// The live view's updates (WatchMap and the web page): what one watcher holds, and the update
// that brings it to the latest MapView. A watcher is sent, per update, the tiles redrawn since
// the last version it was sent (all of them the first time, or when the component it follows
// changes), and in full every robot's status and trajectory tail and every loop closure of the
// component; versions it never saw are skipped (coalesced), never queued.
// Thread-safety: a WatchSession belongs to one watcher (one thread); LiveMapSources' members
// are thread-safe.
#pragma once

#include <chrono>
#include <cstdint>
#include <functional>
#include <map>
#include <optional>
#include <string>

#include "adit/v1/map_service.pb.h"
#include "server/map_publisher.h"
#include "server/robot_service.h"

namespace adit::server {

class SubmapStore;

// Where the robots' names and activity come from (the server's store and robot service).
struct LiveMapSources {
  const SubmapStore* store = nullptr;
  // Per robot id; may be empty (no robot service: nobody connected).
  std::function<std::map<int32_t, RobotActivity>()> activity;
  // Per robot id, its submaps waiting for the graph (GraphWorker::QueuedByRobot); may be empty.
  std::function<std::map<int32_t, int64_t>()> queued;
};

// How many submaps of `robot` the snapshot's graph holds.
int64_t SubmapsInGraph(const backend::MapSnapshot& snapshot, int32_t robot);

struct WatchOptions {
  std::optional<int32_t> robot;  // follow this robot's component; nullopt: the largest
  uint64_t since_version = 0;    // what the watcher holds already (0: nothing)
  int trajectory_tail = 200;
};

class WatchSession {
 public:
  WatchSession(const WatchOptions& options, LiveMapSources sources);

  // The update from what the watcher holds to `view`; nullopt when it holds that version already
  // (the first call always answers, possibly with an empty map).
  std::optional<adit::v1::WatchMapUpdate> Next(const MapView& view);
  uint64_t version() const { return version_; }  // of the last update made
  // An upper bound of the serialised size (bytes) of the update Next(view) would make, from the
  // tiles' compressed sizes, the trajectory tails' and the loop closures' counts; cheap (no
  // update is built), so a caller can charge a memory budget before building it.
  int64_t EstimateUpdateBytes(const MapView& view) const;

 private:
  WatchOptions options_;
  LiveMapSources sources_;
  uint64_t version_ = 0;
  int32_t component_ = -2;  // the component of the last update (-2: none yet)
  bool first_ = true;
};

}  // namespace adit::server
