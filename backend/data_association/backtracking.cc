#include "backend/data_association/backtracking.h"

#include <algorithm>
#include <functional>
#include <utility>

#include "backend/data_association/components.h"

namespace adit::backend::association {

void Backtracking::AddConflict(const core::ConstraintId& id, double lower,
                               std::vector<core::ConstraintId> suspects) {
  const double c = options.reject_cost;
  const double gain = std::max(0.0, c - std::max(0.0, lower));
  conflicts.push_back(Conflict{id, gain, std::move(suspects), ++conflict_seq, false});
}

std::vector<core::ConstraintId> Backtracking::ConflictsNaming(
    const std::vector<core::ConstraintId>& ids) const {
  std::vector<core::ConstraintId> out;
  for (const Conflict& k : conflicts) {
    if (k.resolved ||
        hypotheses.records.at(k.hypothesis).constraint.status == ConstraintStatus::kActive) {
      continue;
    }
    if (std::any_of(k.suspects.begin(), k.suspects.end(), [&](const core::ConstraintId& s) {
          return std::find(ids.begin(), ids.end(), s) != ids.end();
        })) {
      out.push_back(k.hypothesis);
    }
  }
  std::sort(out.begin(), out.end());
  out.erase(std::unique(out.begin(), out.end()), out.end());
  return out;
}

absl::Status Backtracking::SetEdge(const core::ConstraintId& id, bool active) {
  if (absl::Status s = active ? estimate.Activate(Edge(id)) : estimate.Deactivate(Edge(id));
      !s.ok()) {
    return s;
  }
  hypotheses.SetActive(hypotheses.records.at(id), active, &stats);
  return absl::OkStatus();
}

// Two kinds of sets: rejecting accepted hypotheses whose residual is now large (alone when that
// alone gains; the largest together, which catches groups of mutually consistent false closures
// that share the load), and rejecting the suspects of conflicts (alone and together).
std::set<std::vector<core::ConstraintId>> Backtracking::FrontierSets(
    const std::map<core::ConstraintId, double>& gain_of) const {
  const double c = options.reject_cost;
  std::set<std::vector<core::ConstraintId>> sets;
  std::vector<std::pair<double, core::ConstraintId>> large;
  for (const auto& [id, g] : gain_of) {
    if (g > 0) sets.insert({id});
    if (g > -0.75 * c) large.push_back({g, id});
  }
  std::sort(large.begin(), large.end(), std::greater<>());
  if (large.size() > 1) {
    std::vector<core::ConstraintId> cluster;
    double sum = 0;
    for (size_t k = 0; k < large.size() && k < size_t(2 * options.suspects_per_conflict); ++k) {
      cluster.push_back(large[k].second);
      sum += large[k].first;
    }
    std::sort(cluster.begin(), cluster.end());
    if (sum > 0) sets.insert(cluster);
  }
  for (const Conflict& k : conflicts) {
    if (k.resolved) continue;
    std::vector<core::ConstraintId> active;
    for (const core::ConstraintId& s : k.suspects) {
      if (gain_of.count(s)) active.push_back(s);
    }
    for (const core::ConstraintId& s : active) sets.insert({s});
    if (active.size() > 1) {
      std::sort(active.begin(), active.end());
      sets.insert(active);
    }
  }
  return sets;
}

// Frontier nodes worth expanding, best first:
//  * rejecting accepted hypotheses whose residual is now large: χ²_opt without them is at most
//    the current χ² minus their residual, so rejecting s gains at least ½r_s − ll_s − c (a
//    guaranteed improvement when positive);
//  * rejecting the suspects of conflicts: optimistic gain = the reject cost the conflicts would
//    save (at their lower-bound cost) minus what rejecting the suspects costs now.
std::vector<Backtracking::Candidate> Backtracking::Candidates() const {
  const double c = options.reject_cost;
  std::map<core::ConstraintId, double> gain_of;  // ½r − ll − c of every active hypothesis
  for (const auto& [id, r] : estimate.ActiveResiduals(hypotheses)) {
    gain_of[id] = estimate.Half(r) - hypotheses.records.at(id).log_likelihood - c;
  }
  std::vector<Candidate> out;
  for (const auto& set : FrontierSets(gain_of)) {
    std::vector<int64_t> key;
    for (const auto& id : set) key.push_back(id.value);
    const auto memo = expanded_up_to.find(key);
    if (memo != expanded_up_to.end() && memo->second == stats.levels + conflict_seq) continue;
    Candidate cand;
    cand.reject = set;
    double gain = 0;
    for (size_t k = 0; k < conflicts.size(); ++k) {
      const Conflict& conflict = conflicts[k];
      if (conflict.resolved) continue;
      bool names = false;
      for (const auto& s : conflict.suspects) {
        names = names || std::binary_search(set.begin(), set.end(), s);
      }
      if (!names) continue;
      gain += conflict.gain;
      cand.conflicts.push_back(static_cast<int>(k));
    }
    for (const auto& s : set) gain += gain_of.at(s);
    cand.optimism = gain;
    if (cand.optimism > 0) out.push_back(std::move(cand));
  }
  std::sort(out.begin(), out.end(),
            [](const Candidate& a, const Candidate& b) { return a.optimism > b.optimism; });
  return out;
}

absl::StatusOr<std::vector<core::ConstraintId>> Backtracking::RejectAndRetry(
    const Candidate& cand) {
  auto& records = hypotheses.records;
  const std::vector<int>& level_active = hypotheses.level_active;
  for (const auto& id : cand.reject) {
    if (absl::Status s = SetEdge(id, false); !s.ok()) return s;
  }
  std::vector<core::ConstraintId> retried;
  for (int k : cand.conflicts) {
    const core::ConstraintId id = conflicts[k].hypothesis;
    HypothesisRecord& r = records.at(id);
    if (r.constraint.status == ConstraintStatus::kActive) continue;
    if (level_active[r.level] > 0) continue;  // another alignment of its pair is active
    if (absl::Status s = SetEdge(id, true); !s.ok()) return s;
    retried.push_back(id);
  }
  // A level the rejection empties re-tries its best other alignment.
  for (const auto& id : cand.reject) {
    const int64_t level = records.at(id).level;
    if (level_active[level] > 0) continue;
    const core::ConstraintId* best = nullptr;
    for (const core::ConstraintId& other : hypotheses.level_members.at(level)) {
      if (std::find(cand.reject.begin(), cand.reject.end(), other) != cand.reject.end()) continue;
      if (best == nullptr || records.at(other).log_likelihood > records.at(*best).log_likelihood) {
        best = &other;
      }
    }
    if (best == nullptr) continue;
    if (absl::Status s = SetEdge(*best, true); !s.ok()) return s;
    retried.push_back(*best);
  }
  return retried;
}

absl::StatusOr<bool> Backtracking::Expand(const Candidate& cand) {
  if (absl::Status s = estimate.Settle(options.solve_max_iterations); !s.ok()) return s;
  const double old_leaf = LeafScore(estimate, hypotheses);
  const Estimate::Saved saved = estimate.Save();
  std::vector<int64_t> key;
  for (const auto& id : cand.reject) key.push_back(id.value);
  expanded_up_to[key] = stats.levels + conflict_seq;
  ++stats.expansions;
  absl::StatusOr<std::vector<core::ConstraintId>> trial = RejectAndRetry(cand);
  if (!trial.ok()) return trial.status();
  std::vector<core::ConstraintId>& retried = *trial;
  if (absl::Status s = estimate.Solve(2 * options.solve_max_iterations); !s.ok()) return s;
  // A re-tried hypothesis that still does not fit goes back out (the estimate stays feasible,
  // so the χ² only drops by its residual).
  for (auto it = retried.begin(); it != retried.end();) {
    HypothesisRecord& r = hypotheses.records.at(*it);
    if (estimate.Half(estimate.EdgeResidual(estimate.graph.edges[Edge(*it)])) - r.log_likelihood <
        options.reject_cost) {
      ++it;
      continue;
    }
    if (absl::Status s = SetEdge(*it, false); !s.ok()) return s;
    it = retried.erase(it);
  }
  estimate.chi2_optimum = std::min(estimate.chi2_optimum, estimate.chi2);
  const double new_leaf = LeafScore(estimate, hypotheses);
  if (new_leaf > old_leaf + 1e-9) {
    ++stats.switches;
    for (int k : cand.conflicts) conflicts[k].resolved = true;
    for (const auto& id : retried) {
      HypothesisRecord& r = hypotheses.records.at(id);
      r.accept_cost = estimate.Half(estimate.EdgeResidual(estimate.graph.edges[Edge(id)])) -
                      r.log_likelihood;
      r.conflict = false;
    }
    return true;
  }
  for (const auto& id : retried) {
    if (absl::Status s = SetEdge(id, false); !s.ok()) return s;
  }
  for (const auto& id : cand.reject) {
    if (absl::Status s = SetEdge(id, true); !s.ok()) return s;
  }
  estimate.Restore(saved);
  return false;
}

// Rejected hypotheses that fit the current estimate: accepting h gains at least
// c − (½r_h − ll_h) (the estimate stays feasible with χ² + r_h), so they are accepted at once.
absl::Status Backtracking::ReacceptFitting(DecideReport* report) {
  // A join is never re-taken on one match that happens to fit (a revised join's members, once
  // their components split): joins go through the join rule (tree_search.h, joins.h).
  const std::map<int32_t, int32_t> roots = Components(estimate.graph, estimate, stats).RobotRoots();
  const auto apart = [&](const GraphEdge& e) {
    return Components::RootOf(roots, estimate.graph.node_ids[e.a].robot) !=
           Components::RootOf(roots, estimate.graph.node_ids[e.b].robot);
  };
  for (auto& [id, r] : hypotheses.records) {
    if (r.constraint.status != ConstraintStatus::kRejected) continue;
    if (hypotheses.level_active[r.level] > 0) continue;
    if (!r.verified) continue;  // the map never checked it: it needs support first
    const int edge = Edge(id);
    if (apart(estimate.graph.edges[edge])) continue;
    const double cost = estimate.Half(estimate.EdgeResidual(estimate.graph.edges[edge])) -
                        r.log_likelihood;
    if (cost >= options.reject_cost) continue;
    if (absl::Status s = estimate.Activate(edge); !s.ok()) return s;
    hypotheses.SetActive(r, true, &stats);
    r.accept_cost = cost;
    r.conflict = false;
    ++stats.reaccepted;
    ++report->accepted;
    report->changed_active_set = true;
  }
  for (Conflict& k : conflicts) {
    if (hypotheses.records.at(k.hypothesis).constraint.status == ConstraintStatus::kActive) {
      k.resolved = true;
    }
  }
  return absl::OkStatus();
}

absl::Status Backtracking::Backtrack(DecideReport* report, bool anything_moved) {
  if (!anything_moved) return absl::OkStatus();
  if (absl::Status s = ReacceptFitting(report); !s.ok()) return s;
  for (;;) {
    std::vector<Candidate> candidates = Candidates();
    if (candidates.empty()) return absl::OkStatus();
    if (report->expansions >= options.max_expansions_per_update || !estimate.BudgetLeft()) {
      report->bound_cut = true;
      ++stats.bound_cuts;
      return absl::OkStatus();
    }
    absl::StatusOr<bool> switched = Expand(candidates.front());
    if (!switched.ok()) return switched.status();
    ++report->expansions;
    if (*switched) {
      ++report->switches;
      report->changed_active_set = true;
    }
  }
}

}  // namespace adit::backend::association
