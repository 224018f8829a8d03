// Follows the graph worker's snapshots and keeps every connected component's tiled global map
// current (backend::TiledMapBuilder), on its own thread: the live view's source (WatchMap, the
// web page, GetMap at the tiles' resolution). It always takes the latest snapshot, so a burst of
// graph updates costs one redraw, and the graph worker never waits for it. Readers take the
// latest immutable MapView, or wait for one newer than theirs.
// It works only while someone reads: a reader calls Touch(), and the publisher follows the
// snapshots until `idle_after_s` pass without one (a robot mapping alone pays nothing for it);
// the first view after a pause redraws only what changed meanwhile.
// Its thread runs at a lower priority (MapPublisherOptions::nice) and keeps the submaps' decoded
// cells between redraws (a bounded cache), so a loop closure's full redraw only draws.
// Thread-safety: latest, WaitNewer, following, Touch and stats are thread-safe; Stop is
// idempotent. The latest view, the stats and the demand are guarded by mutex_ (checked by
// clang's -Wthread-safety); the builders belong to the publisher thread.
#pragma once

#include <chrono>
#include <cstdint>
#include <map>
#include <memory>
#include <thread>
#include <vector>

#include "absl/synchronization/mutex.h"
#include "backend/types/map_snapshot.h"
#include "backend/tiled_map.h"

namespace adit::server {

class GraphWorker;

struct MapView {
  std::shared_ptr<const backend::MapSnapshot> snapshot;  // never null
  // Every component's tiled map, by component (its root robot id), all at snapshot->version.
  std::map<int32_t, std::shared_ptr<const backend::TiledMap>> maps;
  uint64_t version() const { return snapshot->version; }
  // The component's map (nullptr: no such component in this snapshot).
  std::shared_ptr<const backend::TiledMap> MapOf(int32_t component) const {
    const auto it = maps.find(component);
    return it == maps.end() ? nullptr : it->second;
  }
};

struct MapPublisherOptions {
  // The publisher follows the snapshots this long after a read, then idles.
  double idle_after_s = 10.0;
  // Submaps' decoded cells kept between redraws (backend::DecodedCellsCache); 0: decode anew.
  size_t decoded_cache_bytes = size_t{256} << 20;
  // The publisher thread's nice value (Linux, that thread only): on a saturated machine the
  // graph worker and the robots' streams go first. 0 leaves the process's priority.
  int nice = 10;
  // At most one redraw per interval (coalescing the snapshots meanwhile); 0: no pause.
  double min_redraw_interval_s = 0;
};

struct MapPublisherStats {
  int64_t views = 0;            // views published
  int64_t tiles_redrawn = 0;    // over all views
  double last_update_s = 0;     // time to bring the tiles to the last view
  double total_update_s = 0;
  // Of total_update_s: inflating submaps' cells, drawing them, encoding the tiles (all views).
  double total_decode_s = 0, total_draw_s = 0, total_encode_s = 0;
  backend::DecodedCellsCache::Stats decoded_cache;  // at the latest view
  std::vector<double> update_s;  // every view's update time, in order (the first 10000)
  uint64_t version = 0;         // of the latest view
};

class MapPublisher {
 public:
  MapPublisher(GraphWorker* worker, const backend::TiledMapOptions& options,
               const MapPublisherOptions& publisher_options = {});
  ~MapPublisher();  // Stop()
  MapPublisher(const MapPublisher&) = delete;
  MapPublisher& operator=(const MapPublisher&) = delete;

  const backend::TiledMapOptions& options() const { return options_; }
  // True while it follows the snapshots (a read within idle_after_s): its latest view is then at
  // most one redraw behind the graph; false when idle (the view may be old).
  bool following() const ABSL_LOCKS_EXCLUDED(mutex_);
  // Marks demand: the publisher follows the snapshots for the next idle_after_s.
  void Touch() ABSL_LOCKS_EXCLUDED(mutex_);
  std::shared_ptr<const MapView> latest() const ABSL_LOCKS_EXCLUDED(mutex_);
  // Blocks until a view newer than `version` is published, `deadline` passes or the publisher
  // stops; returns the latest view (newer or not). Touches.
  std::shared_ptr<const MapView> WaitNewer(uint64_t version,
                                           std::chrono::steady_clock::time_point deadline)
      ABSL_LOCKS_EXCLUDED(mutex_);
  MapPublisherStats stats() const ABSL_LOCKS_EXCLUDED(mutex_);
  void Stop() ABSL_LOCKS_EXCLUDED(mutex_);

 private:
  void Run() ABSL_LOCKS_EXCLUDED(mutex_);

  GraphWorker* worker_;
  backend::TiledMapOptions options_;
  MapPublisherOptions publisher_options_;
  std::chrono::steady_clock::duration idle_after_;
  std::unique_ptr<backend::DecodedCellsCache> cache_;  // nullptr: none
  std::map<int32_t, backend::TiledMapBuilder> builders_;  // publisher thread only
  mutable absl::Mutex mutex_;
  mutable absl::CondVar published_;
  std::shared_ptr<const MapView> latest_ ABSL_GUARDED_BY(mutex_);
  MapPublisherStats stats_ ABSL_GUARDED_BY(mutex_);
  absl::CondVar touched_;
  std::chrono::steady_clock::time_point last_touch_ ABSL_GUARDED_BY(mutex_){};
  bool stop_ ABSL_GUARDED_BY(mutex_) = false;
  std::thread thread_;
};

}  // namespace adit::server
