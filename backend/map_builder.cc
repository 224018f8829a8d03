#include "backend/map_builder.h"

#include <algorithm>
#include <chrono>
#include <deque>
#include <map>
#include <set>

#include "absl/strings/str_cat.h"
#include "backend/ceres_optimizer.h"
#include "core/covariance.h"

namespace adit::backend {
namespace {

using Clock = std::chrono::steady_clock;
double SecondsSince(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

// Proposals of one pair of submaps are alternatives of one decision; their log-likelihoods are
// made relative to the best of the pair.
std::vector<std::vector<Hypothesis>> GroupByPair(std::vector<ConstraintProposal> proposals) {
  std::map<std::pair<core::SubmapId, core::SubmapId>, std::vector<Hypothesis>> by_pair;
  std::vector<std::pair<core::SubmapId, core::SubmapId>> order;
  for (ConstraintProposal& p : proposals) {
    const auto key = std::minmax(p.constraint.from, p.constraint.to);
    auto [it, inserted] = by_pair.try_emplace(key);
    if (inserted) order.push_back(key);
    it->second.push_back(Hypothesis{std::move(p.constraint), p.match_log_likelihood});
  }
  std::vector<std::vector<Hypothesis>> groups;
  for (const auto& key : order) {
    std::vector<Hypothesis>& group = by_pair[key];
    double best = -std::numeric_limits<double>::infinity();
    for (const Hypothesis& h : group) best = std::max(best, h.log_likelihood);
    for (Hypothesis& h : group) h.log_likelihood -= best;
    groups.push_back(std::move(group));
  }
  return groups;
}

// The sequential constraint of submap `id` (index > 0) from its relative pose and covariance.
Constraint SequentialConstraint(const core::Submap& submap, const core::ConstraintId& cid) {
  Constraint c;
  c.id = cid;
  c.from = core::SubmapId{submap.id.robot, submap.id.index - 1};
  c.to = submap.id;
  c.from_to = submap.previous_from_this;
  c.information = core::InverseSpd(submap.covariance);
  c.type = ConstraintType::kSequential;
  c.status = ConstraintStatus::kActive;
  return c;
}

// Restore's checks, before anything is applied: submaps in order and well-formed, constraints
// between stored submaps with a finite measurement and an SPD information.
absl::Status CheckRestore(const std::vector<std::shared_ptr<const core::Submap>>& submaps,
                          const std::vector<Constraint>& constraints) {
  std::set<core::SubmapId> ids;
  for (const std::shared_ptr<const core::Submap>& submap : submaps) {
    if (submap == nullptr) return absl::InvalidArgumentError("restore: null submap");
    const core::SubmapId id = submap->id;
    if (ids.count(id)) {
      return absl::InvalidArgumentError(absl::StrCat("restore: submap ", id.ToString(), " twice"));
    }
    if (id.index > 0 && !ids.count(core::SubmapId{id.robot, id.index - 1})) {
      return absl::InvalidArgumentError(absl::StrCat("restore: submap ", id.ToString(),
                                                     " before submap ", id.robot, "/", id.index - 1));
    }
    if (!submap->previous_from_this.IsFinite() ||
        (id.index > 0 && !core::IsSymmetricPositiveDefinite(submap->covariance))) {
      return absl::InvalidArgumentError(absl::StrCat(
          "restore: submap ", id.ToString(), ": relative pose not finite or covariance not SPD"));
    }
    ids.insert(id);
  }
  for (const Constraint& c : constraints) {
    if (!ids.count(c.from) || !ids.count(c.to) || c.from == c.to) {
      return absl::InvalidArgumentError(absl::StrCat(
          "restore: constraint ", c.id.value, " names a submap that is not stored"));
    }
    if (!c.from_to.IsFinite() || !core::IsSymmetricPositiveDefinite(c.information)) {
      return absl::InvalidArgumentError(absl::StrCat(
          "restore: constraint ", c.id.value, ": measurement not finite or information not SPD"));
    }
  }
  return absl::OkStatus();
}

}  // namespace

struct MapBuilder::State {
  explicit State(const DataAssociationOptions& options) : search(&optimizer, options) {}
  CeresOptimizer optimizer;
  DataAssociation search;
  std::unique_ptr<ConstraintFinder> finder;
  int64_t next_constraint_id = 0;
  bool converged = true;  // the last solve reached its tolerance (no pending work)
  // Robots' components as last published; submaps of robots that joined others since, to be
  // searched again against them.
  std::map<int32_t, int32_t> components;
  std::deque<core::SubmapId> rematch;
  bool restoring = false;

  // Robots whose component changed to one shared with other robots: their submaps go to the
  // re-search queue (a restore's decisions are already complete: nothing queued).
  void NoteJoins(const MapSnapshot& next) {
    std::map<int32_t, int> size;
    for (const auto& [robot, root] : next.robot_component) ++size[root];
    for (const auto& [robot, root] : next.robot_component) {
      const auto before = components.find(robot);
      const bool changed = before == components.end() ? root != robot : before->second != root;
      if (!changed || size[root] < 2 || restoring) continue;
      for (auto it = next.submaps.lower_bound(core::SubmapId{robot, 0});
           it != next.submaps.end() && it->first.robot == robot; ++it) {
        rematch.push_back(it->first);
      }
    }
    components = next.robot_component;
  }

  // A stored constraint other than a sequential one: a hypothesis with its decision, or an
  // operator's constraint.
  absl::Status RestoreConstraint(Constraint c, const MapSnapshot& next) {
    if (!next.submaps.count(c.from) || !next.submaps.count(c.to)) {
      return absl::InvalidArgumentError(absl::StrCat(
          "restore: constraint ", c.id.value, " names a submap that is not stored"));
    }
    if (c.level >= 0) {  // a hypothesis with its decision
      HypothesisRecord r;
      r.constraint = c;
      r.level = c.level;
      r.log_likelihood = c.log_likelihood;
      r.accept_cost = c.accept_cost;
      if (absl::Status st = search.Restore(r); !st.ok()) {
        return absl::InvalidArgumentError(absl::StrCat("restore: ", st.message()));
      }
    } else {  // an operator's constraint, or one stored before decisions were recorded
      if (c.status != ConstraintStatus::kActive) {
        search.KeepConstraint(c);
      } else if (absl::Status st = search.AddFixedConstraint(c); !st.ok()) {
        return absl::InvalidArgumentError(absl::StrCat("restore: ", st.message()));
      }
    }
    return absl::OkStatus();
  }

  core::ConstraintId NextId() { return core::ConstraintId{next_constraint_id++}; }

  void Fill(MapSnapshot* next) const {
    next->submap_poses = optimizer.Poses();
    next->constraints.clear();
    const auto& fixed = search.fixed_constraints();  // sequential and operator constraints
    const auto& hypotheses = search.hypotheses();
    next->constraints.reserve(fixed.size() + hypotheses.size());
    auto f = fixed.begin();
    auto h = hypotheses.begin();
    while (f != fixed.end() || h != hypotheses.end()) {  // merged in id order
      if (h == hypotheses.end() || (f != fixed.end() && f->first < h->first)) {
        next->constraints.push_back((f++)->second);
      } else {
        Constraint c = h->second.constraint;
        c.level = h->second.level;
        c.log_likelihood = h->second.log_likelihood;
        c.accept_cost = h->second.accept_cost;
        next->constraints.push_back(std::move(c));
        ++h;
      }
    }
    next->stats.association = search.stats();
    next->robot_component = RobotComponents(*next);
  }
};

MapBuilder::MapBuilder(const MapBuilderOptions& options)
    : options_(options),
      snapshot_(std::make_shared<MapSnapshot>()),
      state_(std::make_unique<State>(options.association)) {}

MapBuilder::~MapBuilder() = default;

void MapBuilder::SetConstraintFinder(std::unique_ptr<ConstraintFinder> finder) {
  state_->finder = std::move(finder);
}

void MapBuilder::Publish(std::shared_ptr<MapSnapshot> next) {
  next->published_at = std::chrono::steady_clock::now();
  std::shared_ptr<const MapSnapshot> frozen = std::move(next);
  snapshot_.store(frozen);
}

absl::Status MapBuilder::Commit(std::shared_ptr<MapSnapshot> next, bool solve, int max_iterations,
                                Clock::time_point start) {
  State& s = *state_;
  UpdateStats& stats = next->stats;
  stats.last_optimize_s = 0;
  stats.last_iterations = 0;
  stats.last_solve_failed = false;
  absl::Status status;
  if (solve && options_.optimize) {
    const std::map<core::SubmapId, core::Pose2> before = s.optimizer.Poses();
    SolveOptions o;
    o.max_iterations = max_iterations;
    o.function_tolerance = 1e-7;
    absl::StatusOr<SolveSummary> summary = s.optimizer.Solve(o);
    if (summary.ok()) {
      s.converged = summary->converged;
      stats.last_optimize_s = summary->seconds;
      stats.last_iterations = summary->iterations;
      // The search's own account of the estimate follows: without it the search took the
      // estimate as unsettled until its own next solve, so every later update solved again
      // (nothing changed) and every exact evaluation paid a second solve.
      s.search.NoteSolved(summary->final_chi2, summary->converged);
    } else {  // roll the estimate back: the snapshot shows the problem as it is
      for (const auto& [id, pose] : before) s.optimizer.SetPose(id, pose);
      s.converged = false;
      stats.last_solve_failed = true;
      status = summary.status();
    }
  }
  stats.final_chi2 = s.optimizer.Chi2();
  s.Fill(next.get());
  s.NoteJoins(*next);
  stats.last_update_s = SecondsSince(start);
  Publish(std::move(next));
  return status;
}

absl::Status MapBuilder::AddSubmap(std::shared_ptr<const core::Submap> submap, bool defer_solve) {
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
  s.search.set_local_solve_nodes(defer_solve ? options_.backlog_local_solve_nodes : 0);
  if (id.index > 0) {
    const Constraint c = SequentialConstraint(*submap, s.NextId());
    if (absl::Status st = s.search.AddNode(id, map_from_submap, c); !st.ok()) return st;
  } else {
    s.search.AddNode(id, map_from_submap);
  }

  auto next = std::make_shared<MapSnapshot>(*current);
  next->version = current->version + 1;
  next->submaps[id] = std::move(submap);
  next->submap_poses[id] = map_from_submap;
  if (s.finder != nullptr && options_.search_loop_closures) {
    s.Fill(next.get());  // the estimate with the new submap at its predicted pose
    std::vector<ConstraintProposal> proposals = s.finder->FindConstraints(id, *next);
    for (ConstraintProposal& p : proposals) p.constraint.id = s.NextId();
    absl::StatusOr<DecideReport> report = s.search.Decide(GroupByPair(std::move(proposals)));
    if (!report.ok()) return report.status();
    if (absl::Status st = Rematch(next.get(), options_.rematch_per_update); !st.ok()) return st;
  }
  // The search leaves decisions taken by bounds unsettled; settle them within the update's bound.
  const bool need_solve = !s.search.settled() || !s.converged;
  if (defer_solve && need_solve) {
    s.converged = false;  // owed: the next update that does not defer solves
    return Commit(std::move(next), false, 0, start);
  }
  return Commit(std::move(next), need_solve, options_.update_max_iterations, start);
}

absl::StatusOr<core::ConstraintId> MapBuilder::AddConstraint(Constraint c, const RobustLoss& loss) {
  const auto start = Clock::now();
  State& s = *state_;
  if (c.id.value < 0) {
    c.id = s.NextId();
  } else if (s.search.fixed_constraints().count(c.id) || s.search.hypotheses().count(c.id)) {
    return absl::AlreadyExistsError(absl::StrCat("constraint ", c.id.value, " already present"));
  }
  std::shared_ptr<const MapSnapshot> current = snapshot();
  if (!current->submaps.count(c.from) || !current->submaps.count(c.to)) {
    return absl::FailedPreconditionError(absl::StrCat(
        "constraint ", c.id.value, ": submap ", (current->submaps.count(c.from) ? c.to : c.from).ToString(),
        " not present"));
  }
  if (loss.kind != RobustLoss::Kind::kNone) {
    return absl::InvalidArgumentError("constraints act with their plain χ² (no robust loss)");
  }
  if (c.status == ConstraintStatus::kActive) {
    if (absl::Status st = s.search.AddFixedConstraint(c); !st.ok()) return st;
  } else {
    s.search.KeepConstraint(c);  // kept in the snapshot without acting
  }
  s.next_constraint_id = std::max(s.next_constraint_id, c.id.value + 1);
  auto next = std::make_shared<MapSnapshot>(*current);
  next->version = current->version + 1;
  const bool need_solve = c.status == ConstraintStatus::kActive || !s.converged;
  if (absl::Status st = Commit(std::move(next), need_solve, options_.update_max_iterations, start);
      !st.ok()) {
    return st;
  }
  return c.id;
}

absl::Status MapBuilder::RemoveConstraint(const core::ConstraintId& id) {
  const auto start = Clock::now();
  State& s = *state_;
  if (s.search.hypotheses().count(id)) {
    if (absl::Status st = s.search.Override(id, false); !st.ok()) return st;
  } else {
    if (!s.search.fixed_constraints().count(id)) {
      return absl::NotFoundError(absl::StrCat("no constraint ", id.value));
    }
    if (absl::Status st = s.search.RemoveFixedConstraint(id); !st.ok()) return st;
  }
  std::shared_ptr<const MapSnapshot> current = snapshot();
  auto next = std::make_shared<MapSnapshot>(*current);
  next->version = current->version + 1;
  return Commit(std::move(next), true, options_.update_max_iterations, start);
}

absl::Status MapBuilder::Rematch(MapSnapshot* next, size_t max_submaps) {
  State& s = *state_;
  for (size_t k = 0; k < max_submaps && !s.rematch.empty(); ++k) {
    const core::SubmapId id = s.rematch.front();
    s.rematch.pop_front();
    s.Fill(next);
    std::vector<ConstraintProposal> proposals = s.finder->FindJoinedConstraints(id, *next);
    if (proposals.empty()) continue;
    for (ConstraintProposal& p : proposals) p.constraint.id = s.NextId();
    absl::StatusOr<DecideReport> report = s.search.Decide(GroupByPair(std::move(proposals)));
    if (!report.ok()) return report.status();
  }
  return absl::OkStatus();
}

size_t MapBuilder::pending_rematches() const { return state_->rematch.size(); }

absl::Status MapBuilder::Optimize() {
  const auto start = Clock::now();
  if (state_->finder != nullptr && options_.search_loop_closures && !state_->rematch.empty()) {
    std::shared_ptr<const MapSnapshot> current = snapshot();
    auto next = std::make_shared<MapSnapshot>(*current);
    // Joins found by the re-search queue more: until none remain.
    while (!state_->rematch.empty()) {
      if (absl::Status st = Rematch(next.get(), state_->rematch.size()); !st.ok()) return st;
      state_->Fill(next.get());
      state_->NoteJoins(*next);
    }
  }
  // The map is as tight as it will get: what still waits for support is decided now.
  if (absl::StatusOr<DecideReport> r = state_->search.DecideWaiting(); !r.ok()) return r.status();
  std::shared_ptr<const MapSnapshot> current = snapshot();
  auto next = std::make_shared<MapSnapshot>(*current);
  next->version = current->version + 1;
  return Commit(std::move(next), true, options_.full_max_iterations, start);
}

absl::Status MapBuilder::Restore(std::vector<std::shared_ptr<const core::Submap>> submaps,
                                 std::vector<Constraint> constraints) {
  const auto start = Clock::now();
  State& s = *state_;
  std::shared_ptr<const MapSnapshot> current = snapshot();
  if (!current->submaps.empty() || !s.search.fixed_constraints().empty()) {
    return absl::FailedPreconditionError("Restore needs an empty map builder");
  }
  // Everything is checked before anything is applied: a refused restore leaves the builder empty
  // (the caller can then add the submaps one by one, searching).
  if (absl::Status st = CheckRestore(submaps, constraints); !st.ok()) return st;
  // Stored sequential constraints by their submap; hypotheses in id order.
  std::map<core::SubmapId, Constraint> sequential;
  std::vector<Constraint> others;
  for (Constraint& c : constraints) {
    s.next_constraint_id = std::max(s.next_constraint_id, c.id.value + 1);
    if (c.type == ConstraintType::kSequential && c.to.robot == c.from.robot &&
        c.to.index == c.from.index + 1) {
      sequential[c.to] = std::move(c);
    } else {
      others.push_back(std::move(c));
    }
  }
  auto next = std::make_shared<MapSnapshot>(*current);
  next->version = current->version + 1;
  for (std::shared_ptr<const core::Submap>& submap : submaps) {
    if (submap == nullptr) return absl::InvalidArgumentError("null submap");
    const core::SubmapId id = submap->id;
    const core::SubmapId prev{id.robot, id.index - 1};
    if (next->submaps.count(id)) {
      return absl::InvalidArgumentError(absl::StrCat("restore: submap ", id.ToString(), " twice"));
    }
    core::Pose2 pose = submap->previous_from_this;
    if (id.index > 0) {
      const auto it = next->submap_poses.find(prev);
      if (it == next->submap_poses.end()) {
        return absl::InvalidArgumentError(
            absl::StrCat("restore: submap ", id.ToString(), " before submap ", prev.ToString()));
      }
      pose = it->second * submap->previous_from_this;
    }
    if (id.index == 0) {
      s.search.AddNode(id, pose);
    } else {
      Constraint c;
      const auto stored = sequential.find(id);
      if (stored != sequential.end()) {
        c = stored->second;
      } else {  // acknowledged but its constraint not yet stored: rebuilt as AddSubmap would
        if (!core::IsSymmetricPositiveDefinite(submap->covariance)) {
          return absl::InvalidArgumentError(absl::StrCat(
              "restore: submap ", id.ToString(), ": covariance is not symmetric positive definite"));
        }
        c = SequentialConstraint(*submap, s.NextId());
      }
      c.status = ConstraintStatus::kActive;
      if (absl::Status st = s.search.AddNode(id, pose, c); !st.ok()) {
        return absl::InvalidArgumentError(absl::StrCat("restore: ", st.message()));
      }
    }
    next->submap_poses[id] = pose;
    next->submaps[id] = std::move(submap);
  }
  for (Constraint& c : others) {
    if (absl::Status st = s.RestoreConstraint(std::move(c), *next); !st.ok()) return st;
  }
  s.restoring = true;
  const absl::Status committed = Commit(std::move(next), true, options_.full_max_iterations, start);
  s.restoring = false;
  return committed;
}

}  // namespace adit::backend
