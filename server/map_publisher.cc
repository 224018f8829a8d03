#include "server/map_publisher.h"

#include <set>

#include "server/graph_worker.h"

namespace adit::server {

MapPublisher::MapPublisher(GraphWorker* worker, const backend::TiledMapOptions& options,
                           double idle_after_s)
    : worker_(worker),
      options_(options),
      idle_after_(std::chrono::duration_cast<std::chrono::steady_clock::duration>(
          std::chrono::duration<double>(idle_after_s))) {
  auto view = std::make_shared<MapView>();
  view->snapshot = std::make_shared<backend::MapSnapshot>();
  latest_ = std::move(view);
  thread_ = std::thread([this] { Run(); });
}

MapPublisher::~MapPublisher() { Stop(); }

void MapPublisher::Stop() {
  {
    std::lock_guard lock(mutex_);
    stop_ = true;
  }
  published_.notify_all();
  touched_.notify_all();
  if (thread_.joinable()) thread_.join();
}

void MapPublisher::Touch() {
  {
    std::lock_guard lock(mutex_);
    last_touch_ = std::chrono::steady_clock::now();
  }
  touched_.notify_all();
}

std::shared_ptr<const MapView> MapPublisher::latest() const {
  std::lock_guard lock(mutex_);
  return latest_;
}

std::shared_ptr<const MapView> MapPublisher::WaitNewer(
    uint64_t version, std::chrono::steady_clock::time_point deadline) {
  Touch();  // a waiter is a reader
  std::unique_lock lock(mutex_);
  published_.wait_until(lock, deadline, [&] { return stop_ || latest_->version() > version; });
  return latest_;
}

MapPublisherStats MapPublisher::stats() const {
  std::lock_guard lock(mutex_);
  return stats_;
}

void MapPublisher::Run() {
  uint64_t version = 0;
  bool first = true;
  for (;;) {
    {
      // Idle until a reader wants views.
      std::unique_lock lock(mutex_);
      touched_.wait(lock, [&] {
        return stop_ || std::chrono::steady_clock::now() - last_touch_ < idle_after_;
      });
      if (stop_) return;
    }
    // Short waits: Stop() is noticed within one of them.
    std::shared_ptr<const backend::MapSnapshot> snapshot = worker_->WaitForSnapshotAfter(
        version, std::chrono::steady_clock::now() + std::chrono::milliseconds(200));
    if (snapshot->version <= version && !first) continue;
    first = false;
    version = snapshot->version;
    const auto start = std::chrono::steady_clock::now();
    std::set<int32_t> components;
    for (const auto& [robot, component] : snapshot->robot_component) components.insert(component);
    for (auto it = builders_.begin(); it != builders_.end();) {  // components gone (joined)
      it = components.count(it->first) ? std::next(it) : builders_.erase(it);
    }
    auto view = std::make_shared<MapView>();
    view->snapshot = snapshot;
    int64_t redrawn = 0;
    for (int32_t component : components) {
      auto it = builders_.try_emplace(component, options_, component).first;
      view->maps[component] = it->second.Update(*snapshot);
      redrawn += it->second.last_stats().tiles_redrawn;
    }
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    {
      std::lock_guard lock(mutex_);
      latest_ = std::move(view);
      ++stats_.views;
      stats_.tiles_redrawn += redrawn;
      stats_.last_update_s = seconds;
      stats_.total_update_s += seconds;
      stats_.version = version;
    }
    published_.notify_all();
  }
}

}  // namespace adit::server
