#include "backend/map_builder.h"

#include <chrono>
#include <map>

#include "absl/strings/str_cat.h"
#include "backend/ceres_optimizer.h"
#include "core/covariance.h"

namespace adit::backend {
namespace {

using Clock = std::chrono::steady_clock;
double SecondsSince(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

}  // namespace

struct MapBuilder::State {
  CeresOptimizer optimizer;
  std::unique_ptr<ConstraintFinder> finder;
  std::map<core::ConstraintId, Constraint> constraints;  // every constraint, any status
  int64_t next_constraint_id = 0;
  bool converged = true;  // the last solve reached its tolerance (no pending work)

  core::ConstraintId NextId() { return core::ConstraintId{next_constraint_id++}; }

  // Accept/reject step for proposals of the ConstraintFinder. Today: every well-formed proposal
  // is accepted (status kActive) under the robust loss; malformed ones are recorded as kRejected.
  // The lazy data-association search (Groundhog §4) replaces this function. Returns the number
  // accepted.
  int AcceptProposals(std::vector<ConstraintProposal> proposals, const RobustLoss& loss) {
    int accepted = 0;
    for (ConstraintProposal& proposal : proposals) {
      Constraint c = std::move(proposal.constraint);
      c.id = NextId();
      c.status = ConstraintStatus::kRejected;
      if (c.from != c.to && optimizer.Pose(c.from).ok() && optimizer.Pose(c.to).ok() &&
          optimizer.AddConstraint(Constraint{c.id, c.from, c.to, c.from_to, c.information, c.type,
                                             ConstraintStatus::kActive},
                                  loss)
              .ok()) {
        c.status = ConstraintStatus::kActive;
        ++accepted;
      }
      constraints.emplace(c.id, std::move(c));
    }
    return accepted;
  }

  // Runs the optimiser (when `enabled`) and records its figures in `stats`.
  absl::Status Solve(bool enabled, int max_iterations, UpdateStats* stats) {
    stats->last_optimize_s = 0;
    stats->last_iterations = 0;
    if (enabled) {
      SolveOptions options;
      options.max_iterations = max_iterations;
      options.function_tolerance = 1e-7;
      absl::StatusOr<SolveSummary> summary = optimizer.Solve(options);
      if (!summary.ok()) return summary.status();
      converged = summary->converged;
      stats->last_optimize_s = summary->seconds;
      stats->last_iterations = summary->iterations;
    }
    stats->final_chi2 = optimizer.Chi2();
    return absl::OkStatus();
  }

  void Fill(MapSnapshot* next) const {
    next->submap_poses = optimizer.Poses();
    next->constraints.clear();
    next->constraints.reserve(constraints.size());
    for (const auto& [id, c] : constraints) next->constraints.push_back(c);
  }
};

MapBuilder::MapBuilder(const MapBuilderOptions& options)
    : options_(options), snapshot_(std::make_shared<MapSnapshot>()), state_(std::make_unique<State>()) {}

MapBuilder::~MapBuilder() = default;

void MapBuilder::SetConstraintFinder(std::unique_ptr<ConstraintFinder> finder) {
  state_->finder = std::move(finder);
}

void MapBuilder::Publish(std::shared_ptr<MapSnapshot> next) {
  std::shared_ptr<const MapSnapshot> frozen = std::move(next);
  std::atomic_store(&snapshot_, frozen);
}

absl::Status MapBuilder::AddSubmap(std::shared_ptr<const core::Submap> submap) {
  const auto start = Clock::now();
  if (submap == nullptr) return absl::InvalidArgumentError("null submap");
  const core::SubmapId id = submap->id;
  std::shared_ptr<const MapSnapshot> current = snapshot();
  if (current->submaps.count(id)) {
    return absl::AlreadyExistsError(absl::StrCat("submap ", id.ToString(), " already added"));
  }
  if (!submap->previous_from_this.IsFinite()) {
    return absl::InvalidArgumentError(absl::StrCat("submap ", id.ToString(), ": relative pose is not finite"));
  }
  core::Pose2 map_from_submap = submap->previous_from_this;
  const core::SubmapId prev{id.robot, id.index - 1};
  if (id.index > 0) {
    const auto it = current->submap_poses.find(prev);
    if (it == current->submap_poses.end()) {
      return absl::FailedPreconditionError(
          absl::StrCat("submap ", id.ToString(), " arrived before submap ", prev.ToString()));
    }
    if (!core::IsSymmetricPositiveDefinite(submap->covariance)) {
      return absl::InvalidArgumentError(
          absl::StrCat("submap ", id.ToString(), ": covariance is not symmetric positive definite"));
    }
    map_from_submap = it->second * submap->previous_from_this;
  }

  State& s = *state_;
  s.optimizer.SetPose(id, map_from_submap);
  if (id.index > 0) {
    Constraint c;
    c.id = s.NextId();
    c.from = prev;
    c.to = id;
    c.from_to = submap->previous_from_this;
    c.information = core::InverseSpd(submap->covariance);
    c.type = ConstraintType::kSequential;
    c.status = ConstraintStatus::kActive;
    if (absl::Status st = s.optimizer.AddConstraint(c); !st.ok()) return st;
    s.constraints.emplace(c.id, c);
  }

  auto next = std::make_shared<MapSnapshot>(*current);
  next->version = current->version + 1;
  next->submaps[id] = std::move(submap);
  next->submap_poses[id] = map_from_submap;
  int accepted = 0;
  if (s.finder != nullptr && options_.search_loop_closures) {
    s.Fill(next.get());  // the estimate with the new submap at its predicted pose
    accepted = s.AcceptProposals(s.finder->FindConstraints(id, *next), options_.proposal_loss);
  }
  const bool need_solve = options_.optimize && (accepted > 0 || !s.converged);
  if (absl::Status st = s.Solve(need_solve, options_.update_max_iterations, &next->stats); !st.ok()) {
    return st;
  }
  s.Fill(next.get());
  next->stats.last_update_s = SecondsSince(start);
  Publish(std::move(next));
  return absl::OkStatus();
}

absl::StatusOr<core::ConstraintId> MapBuilder::AddConstraint(Constraint c, const RobustLoss& loss) {
  const auto start = Clock::now();
  State& s = *state_;
  if (c.id.value < 0) {
    c.id = s.NextId();
  } else if (s.constraints.count(c.id)) {
    return absl::AlreadyExistsError(absl::StrCat("constraint ", c.id.value, " already present"));
  }
  std::shared_ptr<const MapSnapshot> current = snapshot();
  if (!current->submaps.count(c.from) || !current->submaps.count(c.to)) {
    return absl::FailedPreconditionError(absl::StrCat(
        "constraint ", c.id.value, ": submap ", (current->submaps.count(c.from) ? c.to : c.from).ToString(),
        " not present"));
  }
  if (c.status == ConstraintStatus::kActive) {
    if (absl::Status st = s.optimizer.AddConstraint(c, loss); !st.ok()) return st;
  }
  s.next_constraint_id = std::max(s.next_constraint_id, c.id.value + 1);
  s.constraints.emplace(c.id, c);
  auto next = std::make_shared<MapSnapshot>(*current);
  next->version = current->version + 1;
  const bool need_solve = options_.optimize && (c.status == ConstraintStatus::kActive || !s.converged);
  if (absl::Status st = s.Solve(need_solve, options_.update_max_iterations, &next->stats); !st.ok()) {
    return st;
  }
  s.Fill(next.get());
  next->stats.last_update_s = SecondsSince(start);
  Publish(std::move(next));
  return c.id;
}

absl::Status MapBuilder::RemoveConstraint(const core::ConstraintId& id) {
  const auto start = Clock::now();
  State& s = *state_;
  const auto it = s.constraints.find(id);
  if (it == s.constraints.end()) return absl::NotFoundError(absl::StrCat("no constraint ", id.value));
  const bool was_active = it->second.status == ConstraintStatus::kActive;
  if (was_active) {
    if (absl::Status st = s.optimizer.RemoveConstraint(id); !st.ok()) return st;
  }
  it->second.status = ConstraintStatus::kRejected;
  std::shared_ptr<const MapSnapshot> current = snapshot();
  auto next = std::make_shared<MapSnapshot>(*current);
  next->version = current->version + 1;
  const bool need_solve = options_.optimize && (was_active || !s.converged);
  if (absl::Status st = s.Solve(need_solve, options_.update_max_iterations, &next->stats); !st.ok()) {
    return st;
  }
  s.Fill(next.get());
  next->stats.last_update_s = SecondsSince(start);
  Publish(std::move(next));
  return absl::OkStatus();
}

absl::Status MapBuilder::Optimize() {
  const auto start = Clock::now();
  State& s = *state_;
  std::shared_ptr<const MapSnapshot> current = snapshot();
  auto next = std::make_shared<MapSnapshot>(*current);
  next->version = current->version + 1;
  if (absl::Status st = s.Solve(options_.optimize, options_.full_max_iterations, &next->stats); !st.ok()) {
    return st;
  }
  s.Fill(next.get());
  next->stats.last_update_s = SecondsSince(start);
  Publish(std::move(next));
  return absl::OkStatus();
}

}  // namespace adit::backend
