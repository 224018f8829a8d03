#include "server/map_publisher.h"

#include <pthread.h>
#include <sys/resource.h>
#include <unistd.h>

#include <set>

#include "core/steady_deadline.h"
#include "server/graph_worker.h"

namespace adit::server {

MapPublisher::MapPublisher(GraphWorker* worker, const backend::TiledMapOptions& options,
                           const MapPublisherOptions& publisher_options)
    : worker_(worker),
      options_(options),
      publisher_options_(publisher_options),
      idle_after_(std::chrono::duration_cast<std::chrono::steady_clock::duration>(
          std::chrono::duration<double>(publisher_options.idle_after_s))) {
  if (publisher_options.decoded_cache_bytes > 0) {
    cache_ = std::make_unique<backend::DecodedCellsCache>(publisher_options.decoded_cache_bytes);
  }
  auto view = std::make_shared<MapView>();
  view->snapshot = std::make_shared<backend::MapSnapshot>();
  latest_ = std::move(view);
  thread_ = std::thread([this] { Run(); });
}

MapPublisher::~MapPublisher() { Stop(); }

void MapPublisher::Stop() {
  {
    absl::MutexLock lock(&mutex_);
    stop_ = true;
  }
  published_.SignalAll();
  touched_.SignalAll();
  if (thread_.joinable()) thread_.join();
}

void MapPublisher::Touch() {
  {
    absl::MutexLock lock(&mutex_);
    last_touch_ = std::chrono::steady_clock::now();
  }
  touched_.SignalAll();
}

bool MapPublisher::following() const {
  absl::MutexLock lock(&mutex_);
  return !stop_ && last_touch_ != std::chrono::steady_clock::time_point{} &&
         std::chrono::steady_clock::now() - last_touch_ < idle_after_;
}

std::shared_ptr<const MapView> MapPublisher::latest() const {
  absl::MutexLock lock(&mutex_);
  return latest_;
}

std::shared_ptr<const MapView> MapPublisher::WaitNewer(
    uint64_t version, std::chrono::steady_clock::time_point deadline) {
  Touch();  // a waiter is a reader
  absl::MutexLock lock(&mutex_);
  const absl::Time until = core::SteadyDeadline(deadline);
  while (!(stop_ || latest_->version() > version) && !published_.WaitWithDeadline(&mutex_, until)) {
  }
  return latest_;
}

MapPublisherStats MapPublisher::stats() const {
  absl::MutexLock lock(&mutex_);
  return stats_;
}

void MapPublisher::Run() {
  pthread_setname_np(pthread_self(), "adit-publisher");  // its CPU time can be told apart
  if (publisher_options_.nice != 0) {
    // On Linux a thread is a task of its own: this lowers the publisher's priority only. A
    // failure (e.g. a negative nice without the capability) leaves the priority as it was.
    setpriority(PRIO_PROCESS, static_cast<id_t>(gettid()), publisher_options_.nice);
  }
  const auto min_interval = std::chrono::duration_cast<std::chrono::steady_clock::duration>(
      std::chrono::duration<double>(publisher_options_.min_redraw_interval_s));
  std::chrono::steady_clock::time_point last_redraw{};
  uint64_t version = 0;
  bool first = true;
  for (;;) {
    {
      // Idle until a reader wants views.
      absl::MutexLock lock(&mutex_);
      while (!(stop_ || std::chrono::steady_clock::now() - last_touch_ < idle_after_)) {
        touched_.Wait(&mutex_);
      }
      if (stop_) return;
    }
    // Short waits: Stop() is noticed within one of them.
    std::shared_ptr<const backend::MapSnapshot> snapshot = worker_->WaitForSnapshotAfter(
        version, std::chrono::steady_clock::now() + std::chrono::milliseconds(200));
    if (snapshot->version <= version && !first) continue;
    if (min_interval.count() > 0 && !first) {
      // Coalesce: wait out the interval since the last redraw, then take the newest snapshot.
      {
        absl::MutexLock lock(&mutex_);
        const absl::Time until = core::SteadyDeadline(last_redraw + min_interval);
        while (!stop_ && !published_.WaitWithDeadline(&mutex_, until)) {
        }
        if (stop_) return;
      }
      snapshot = worker_->snapshot();
    }
    first = false;
    version = snapshot->version;
    const auto start = std::chrono::steady_clock::now();
    last_redraw = start;
    std::set<int32_t> components;
    for (const auto& [robot, component] : snapshot->robot_component) components.insert(component);
    for (auto it = builders_.begin(); it != builders_.end();) {  // components gone (joined)
      it = components.count(it->first) ? std::next(it) : builders_.erase(it);
    }
    auto view = std::make_shared<MapView>();
    view->snapshot = snapshot;
    int64_t redrawn = 0;
    double decode_s = 0, draw_s = 0, encode_s = 0;
    for (int32_t component : components) {
      auto it = builders_.try_emplace(component, options_, component, cache_.get()).first;
      view->maps[component] = it->second.Update(*snapshot);
      const backend::TiledMapUpdateStats& s = it->second.last_stats();
      redrawn += s.tiles_redrawn;
      decode_s += s.decode_s;
      draw_s += s.draw_s;
      encode_s += s.encode_s;
    }
    if (cache_ != nullptr) cache_->DropExpired();  // submaps gone from the graph
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    {
      absl::MutexLock lock(&mutex_);
      latest_ = std::move(view);
      ++stats_.views;
      stats_.tiles_redrawn += redrawn;
      stats_.last_update_s = seconds;
      stats_.total_update_s += seconds;
      stats_.total_decode_s += decode_s;
      stats_.total_draw_s += draw_s;
      stats_.total_encode_s += encode_s;
      if (cache_ != nullptr) stats_.decoded_cache = cache_->stats();
      if (stats_.update_s.size() < 10000) stats_.update_s.push_back(seconds);
      stats_.version = version;
    }
    published_.SignalAll();
  }
}

}  // namespace adit::server
