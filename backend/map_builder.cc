#include "backend/map_builder.h"

#include "absl/strings/str_cat.h"

namespace adit::backend {

// Until the optimiser is wired in, the builder chains each robot's submaps by their relative
// poses (previous_from_this), starting each robot at its first submap's local pose.
struct MapBuilder::State {
  int64_t next_constraint_id = 0;
};

MapBuilder::MapBuilder(const MapBuilderOptions& options)
    : options_(options), snapshot_(std::make_shared<MapSnapshot>()), state_(std::make_unique<State>()) {}

MapBuilder::~MapBuilder() = default;

void MapBuilder::Publish(std::shared_ptr<MapSnapshot> next) {
  std::shared_ptr<const MapSnapshot> frozen = std::move(next);
  std::atomic_store(&snapshot_, frozen);
}

absl::Status MapBuilder::AddSubmap(std::shared_ptr<const core::Submap> submap) {
  const core::SubmapId id = submap->id;
  std::shared_ptr<const MapSnapshot> current = snapshot();
  if (current->submaps.count(id)) {
    return absl::AlreadyExistsError(absl::StrCat("submap ", id.ToString(), " already added"));
  }
  auto next = std::make_shared<MapSnapshot>(*current);
  next->version = current->version + 1;
  if (id.index == 0) {
    next->submap_poses[id] = submap->previous_from_this;
  } else {
    const core::SubmapId prev{id.robot, id.index - 1};
    const auto it = current->submap_poses.find(prev);
    if (it == current->submap_poses.end()) {
      return absl::FailedPreconditionError(
          absl::StrCat("submap ", id.ToString(), " arrived before submap ", prev.ToString()));
    }
    next->submap_poses[id] = it->second * submap->previous_from_this;
    Constraint c;
    c.id = core::ConstraintId{state_->next_constraint_id++};
    c.from = prev;
    c.to = id;
    c.from_to = submap->previous_from_this;
    c.information = submap->covariance.inverse();
    c.type = ConstraintType::kSequential;
    next->constraints.push_back(c);
  }
  next->submaps[id] = std::move(submap);
  Publish(std::move(next));
  return absl::OkStatus();
}

absl::Status MapBuilder::Optimize() { return absl::OkStatus(); }

}  // namespace adit::backend
