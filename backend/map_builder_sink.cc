#include "backend/map_builder_sink.h"

#include <chrono>
#include <utility>

#include "backend/map_builder.h"
#include "backend/types/map_snapshot.h"

namespace adit::backend {

MapBuilderSink::MapBuilderSink(MapBuilder* builder, std::string robot)
    : builder_(builder), robot_(std::move(robot)) {}

absl::Status MapBuilderSink::Add(std::shared_ptr<const core::Submap> submap) {
  const auto t0 = std::chrono::steady_clock::now();
  absl::Status status = builder_->AddSubmap(std::move(submap));
  const double update_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  stats_.seconds += update_s;
  if (!status.ok()) {
    if (first_error_.ok()) first_error_ = status;
    return status;
  }
  const UpdateStats& update = builder_->snapshot()->stats;
  stats_.seconds_optimize += update.last_optimize_s;
  stats_.update_seconds.push_back(update_s);
  stats_.update_optimize_seconds.push_back(update.last_optimize_s);
  stats_.update_iterations.push_back(update.last_iterations);
  return absl::OkStatus();
}

}  // namespace adit::backend
