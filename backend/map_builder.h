// The server-side map builder: owns the pose graph of every robot's submaps, adds each new
// submap with its sequential constraint, searches loop closures and re-optimises
// incrementally, and publishes immutable MapSnapshots.
// Thread-safety: AddSubmap / Optimize are called only by the server's single graph worker
// thread; snapshot() may be called from any thread at any time.
#pragma once

#include <atomic>
#include <memory>

#include "absl/status/status.h"
#include "backend/map_snapshot.h"

namespace adit::backend {

struct MapBuilderOptions {
  bool optimize = true;            // false: chain submaps by their relative poses only
  bool search_loop_closures = true;
};

class MapBuilder {
 public:
  explicit MapBuilder(const MapBuilderOptions& options = {});
  ~MapBuilder();
  MapBuilder(const MapBuilder&) = delete;
  MapBuilder& operator=(const MapBuilder&) = delete;

  // Adds submap (robot, index). Index 0 of a robot starts that robot's trajectory; index k>0
  // needs k-1 to be present (FailedPrecondition otherwise). Adding a submap that is already
  // present is AlreadyExists (the server deduplicates before calling).
  absl::Status AddSubmap(std::shared_ptr<const core::Submap> submap);

  // Full re-optimisation from the current estimate (on demand).
  absl::Status Optimize();

  std::shared_ptr<const MapSnapshot> snapshot() const { return std::atomic_load(&snapshot_); }

 private:
  void Publish(std::shared_ptr<MapSnapshot> next);

  MapBuilderOptions options_;
  std::shared_ptr<const MapSnapshot> snapshot_;
  struct State;
  std::unique_ptr<State> state_;
};

}  // namespace adit::backend
