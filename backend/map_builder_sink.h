// MapBuilderSink: the in-process core::SubmapSink. Add() puts the submap into a
// backend::MapBuilder at once (MapBuilder::AddSubmap: the loop-closure search and the bounded
// optimisation run in the caller's thread) and returns the builder's status (e.g.
// FailedPrecondition for a submap out of order); Flush() has nothing to wait for and returns
// the first error of an Add, if any. Records the wall time, optimiser time and iterations of
// every update (the per-update latency of bench/slam_bench). The submap's id.robot is the
// builder's robot id (LocalSlam sets it from its `robot`); `robot` only names it.
// Thread-safety: as core::SubmapSink (one thread calls Add / Flush / stats). The builder is not
// owned and must outlive the sink; while the sink is used nothing else may write to it (the
// MapBuilder has a single writer), so several robots into one builder go one after another,
// or through the server (client::UploaderSink).
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "core/submap_sink.h"

namespace adit::backend {

class MapBuilder;

struct MapBuilderSinkStats {
  double seconds = 0;           // wall time in MapBuilder::AddSubmap (search + optimisation)
  double seconds_optimize = 0;  // of which in the optimiser
  // One entry per submap added: wall time, optimiser time, optimiser iterations.
  std::vector<double> update_seconds, update_optimize_seconds;
  std::vector<int> update_iterations;
};

class MapBuilderSink final : public core::SubmapSink {
 public:
  MapBuilderSink(MapBuilder* builder, std::string robot);

  absl::Status Add(std::shared_ptr<const core::Submap> submap) override;
  absl::Status Flush() override { return first_error_; }
  const std::string& robot() const override { return robot_; }

  const MapBuilderSinkStats& stats() const { return stats_; }

 private:
  MapBuilder* builder_;
  std::string robot_;
  absl::Status first_error_;
  MapBuilderSinkStats stats_;
};

}  // namespace adit::backend
