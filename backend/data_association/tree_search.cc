#include "backend/data_association/tree_search.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>
#include <optional>
#include <utility>

namespace adit::backend::association {

// A level whose pair lies in two components (robots with unrelated frames): the riskiest
// decision (a wrong join destroys two maps) and one the map cannot check (no path: any
// alignment fits). So it is never taken on the match alone: it waits until a consistent partner
// exists (HasPartner: another alignment between the same two stretches of trajectory whose cycle
// closes), whatever require_support says. Then the best-matching alternative with a partner joins
// the components (ActivateJoining: χ²-free), and the partner, now a hypothesis within one
// component, is decided by the ordinary test. Backtracking may reject a join later: the
// components split again (their poses stay where they are).
absl::Status TreeSearch::DecideJoin(const std::vector<core::ConstraintId>& group,
                                    DecideReport* report) {
  auto& records = hypotheses.records;
  std::optional<core::ConstraintId> best;
  for (const core::ConstraintId& id : group) {
    if (!support.HasPartner(id)) continue;
    if (!best || records.at(id).log_likelihood > records.at(*best).log_likelihood) best = id;
  }
  const int64_t level = records.at(group.front()).level;
  if (!best) {
    for (const core::ConstraintId& id : group) {
      HypothesisRecord& r = records.at(id);
      r.constraint.status = ConstraintStatus::kCandidate;
      r.accept_cost = -r.log_likelihood;
      r.cost_exact = false;
    }
    support.Wait(level, /*join=*/true);
    ++report->rejected;
    return absl::OkStatus();
  }
  HypothesisRecord& r = records.at(*best);
  if (absl::Status s = components.ActivateJoining(graph.edge_of.at(*best)); !s.ok()) return s;
  hypotheses.SetActive(r, true, &stats);
  r.verified = true;
  r.accept_cost = -r.log_likelihood;
  r.cost_exact = false;
  support.StopWaiting(level);
  ++report->accepted;
  report->changed_active_set = true;
  return absl::OkStatus();
}

absl::Status TreeSearch::DecideLevel(std::vector<core::ConstraintId> group, DecideReport* report,
                                     bool force_verified) {
  {
    const GraphEdge& e = graph.edge(group.front());
    if (!components.SameComponent(e.a, e.b)) return DecideJoin(group, report);
  }
  std::vector<Option> alternatives;
  for (const core::ConstraintId& id : group) {
    const double ll = hypotheses.records.at(id).log_likelihood;
    alternatives.push_back({id, bounds.Evaluate(graph.edge(id), ll)});
  }
  if (WaitsForSupport(alternatives, force_verified)) {
    ++report->rejected;
    return absl::OkStatus();
  }
  absl::StatusOr<bool> accepted = AcceptByUpperBound(alternatives, report);
  if (!accepted.ok()) return accepted.status();
  if (*accepted) return absl::OkStatus();
  return DecideExactly(alternatives, report);
}

bool TreeSearch::WaitsForSupport(const std::vector<Option>& alternatives, bool force_verified) {
  auto& records = hypotheses.records;
  const double c = options.reject_cost;
  bool verified = force_verified || !options.require_support;
  bool plausible = false;
  for (const Option& o : alternatives) {
    HypothesisRecord& r = records.at(o.id);
    r.accept_cost = o.bounds.lower;
    r.cost_exact = false;
    verified = verified || o.bounds.inflation <= options.verified_inflation;
    plausible = plausible || o.bounds.lower <= options.prune_factor * c;
  }
  if (!verified && plausible) {
    for (const Option& o : alternatives) verified = verified || support.HasPartner(o.id);
  }
  if (!verified && plausible) {  // wait for support: a candidate, not acting
    for (const Option& o : alternatives) {
      records.at(o.id).constraint.status = ConstraintStatus::kCandidate;
    }
    support.Wait(records.at(alternatives.front().id).level, /*join=*/false);
    return true;
  }
  for (const Option& o : alternatives) records.at(o.id).verified = verified;
  return false;
}

absl::StatusOr<bool> TreeSearch::AcceptByUpperBound(std::vector<Option>& alternatives,
                                                    DecideReport* report) {
  const double c = options.reject_cost;
  std::sort(alternatives.begin(), alternatives.end(),
            [](const Option& a, const Option& b) { return a.bounds.upper < b.bounds.upper; });
  const Option& cheapest = alternatives.front();
  bool dominates = cheapest.bounds.upper < c;
  for (size_t k = 1; k < alternatives.size(); ++k) {
    dominates = dominates && cheapest.bounds.upper <= alternatives[k].bounds.lower;
  }
  if (!dominates) return false;
  HypothesisRecord& r = hypotheses.records.at(cheapest.id);
  double& chi2 = estimate.chi2;
  const double before = chi2;
  if (absl::Status s = estimate.Activate(graph.edge_of.at(cheapest.id)); !s.ok()) return s;
  hypotheses.SetActive(r, true, &stats);
  r.accept_cost = cheapest.bounds.upper;
  // The locally re-optimised poses when they beat the estimate (χ² only drops); the optimum's
  // lower bound rises by the hypothesis' linearised lower bound (information only adds).
  const LocalRefinement& local = cheapest.bounds.local;
  if (std::isfinite(local.delta_chi2) && before + local.delta_chi2 < chi2) {
    for (const auto& [node, pose] : local.poses) {
      estimate.optimizer->SetPose(graph.node_ids[node], pose);
    }
    chi2 = before + local.delta_chi2;
  }
  // Half the linearised bound: it is not a bound when the residual is far from linear.
  estimate.chi2_optimum = std::min(
      chi2, estimate.chi2_optimum + std::max(0.0, cheapest.bounds.lower + r.log_likelihood));
  estimate.dirty = true;
  ++stats.accepted_by_upper_bound;
  ++report->accepted;
  report->changed_active_set = true;
  return true;
}

absl::Status TreeSearch::DecideExactly(std::vector<Option>& alternatives, DecideReport* report) {
  const double c = options.reject_cost;
  std::sort(alternatives.begin(), alternatives.end(),
            [](const Option& a, const Option& b) { return a.bounds.lower < b.bounds.lower; });
  // 1b. Behind a backlog, first a local solve for the likeliest alternative (one per level).
  if (local_solve_nodes > 0 && alternatives.front().bounds.lower <= options.prune_factor * c) {
    double rival_lower = std::numeric_limits<double>::infinity();
    for (size_t k = 1; k < alternatives.size(); ++k) {
      rival_lower = std::min(rival_lower, alternatives[k].bounds.lower);
    }
    absl::StatusOr<bool> accepted = AcceptByLocalSolve(
        alternatives.front().id, alternatives.front().bounds.lower, rival_lower, report);
    if (!accepted.ok()) return accepted.status();
    if (*accepted) return absl::OkStatus();
  }
  std::vector<std::pair<double, core::ConstraintId>> exact;
  for (const Option& o : alternatives) {
    if (o.bounds.lower > options.prune_factor * c) {
      ++stats.rejected_by_lower_bound;
      continue;
    }
    const bool only = alternatives.size() == 1;
    std::vector<core::ConstraintId> suspects;
    absl::StatusOr<double> cost = ExactCost(o.id, only, &suspects);
    if (!cost.ok()) return cost.status();
    HypothesisRecord& r = hypotheses.records.at(o.id);
    r.accept_cost = *cost;
    r.cost_exact = true;
    if (only && *cost < c) {
      hypotheses.SetActive(r, true, &stats);
      ++report->accepted;
      report->changed_active_set = true;
      return absl::OkStatus();
    }
    if (*cost >= c) {
      r.conflict = true;
      ++stats.conflicts;
      backtracking.AddConflict(o.id, o.bounds.lower, std::move(suspects));
    }
    exact.push_back({*cost, o.id});
  }
  std::sort(exact.begin(), exact.end());
  if (!exact.empty() && exact.front().first < c) {
    const core::ConstraintId id = exact.front().second;
    if (absl::Status s = estimate.Activate(graph.edge_of.at(id)); !s.ok()) return s;
    if (absl::Status s = estimate.Solve(options.solve_max_iterations); !s.ok()) return s;
    hypotheses.SetActive(hypotheses.records.at(id), true, &stats);
    ++report->accepted;
    report->changed_active_set = true;
    return absl::OkStatus();
  }
  ++report->rejected;
  return absl::OkStatus();
}

// Accept cost of hypothesis `id` by re-optimisation. One warm solve with it active bounds the
// cost from above (the optimum without it is at least the last solve's); when that bound
// accepts and `keep_if_cheaper`, it stays active. Otherwise the cost is made exact by a second
// solve without it (needed only when the estimate had slack), which leaves the problem settled
// without it. Suspects of a failure are returned through `suspects`.
absl::StatusOr<double> TreeSearch::ExactCost(const core::ConstraintId& id, bool keep_if_cheaper,
                                             std::vector<core::ConstraintId>* suspects) {
  HypothesisRecord& r = hypotheses.records.at(id);
  const int edge = graph.edge_of.at(id);
  const Estimate::Saved saved = estimate.Save();
  const bool saved_unsettled =
      saved.dirty || estimate.slack() > 1e-9 * std::max(1.0, saved.chi2);
  std::map<core::ConstraintId, double> before;
  if (suspects != nullptr) before = estimate.ActiveResiduals(hypotheses);
  if (absl::Status s = estimate.Activate(edge); !s.ok()) return s;
  if (absl::Status s = estimate.Solve(options.solve_max_iterations); !s.ok()) return s;
  ++stats.exact_evaluations;
  const double with = estimate.chi2;
  double cost = estimate.Half(with - saved.chi2_optimum) - r.log_likelihood;
  if (keep_if_cheaper && cost < options.reject_cost) return cost;
  if (suspects != nullptr) {
    std::vector<std::pair<double, core::ConstraintId>> rises;
    for (const auto& [other, value] : before) {
      const double rise = estimate.EdgeResidual(graph.edge(other)) - value;
      if (rise >= options.suspect_min_rise) rises.push_back({rise, other});
    }
    std::sort(rises.begin(), rises.end(), std::greater<>());
    for (size_t k = 0; k < rises.size() && k < size_t(options.suspects_per_conflict); ++k) {
      suspects->push_back(rises[k].second);
    }
  }
  if (absl::Status s = estimate.Deactivate(edge); !s.ok()) return s;
  if (saved_unsettled) {
    estimate.chi2 = 0;  // re-optimise without it, warm from the trial's estimate
    if (absl::Status s = estimate.Solve(options.solve_max_iterations); !s.ok()) return s;
    cost = estimate.Half(with - estimate.chi2) - r.log_likelihood;
    if (keep_if_cheaper && cost < options.reject_cost) {
      if (absl::Status s = estimate.Activate(edge); !s.ok()) return s;
      if (absl::Status s = estimate.Solve(options.solve_max_iterations); !s.ok()) return s;
    }
  } else {
    estimate.Restore(saved);
  }
  return cost;
}

// Accepts the option `id` of a level by a local solve when that proves it: with it active, a
// solve over LocalWindow (the rest of the graph held) reaches a feasible χ², so ½(χ² −
// χ²_opt) − ll bounds its accept cost from above, as WindowRefine's does, over a window large
// enough for a loop's correction to spread. It proves the accept when that bound is below the
// reject cost and below every alternative's lower bound (`rival_lower`); then the hypothesis
// stays active at the local solve's estimate (unsettled, like an accept by the upper bound).
// Otherwise the problem is put back exactly and false is returned.
absl::StatusOr<bool> TreeSearch::AcceptByLocalSolve(const core::ConstraintId& id, double lower,
                                                    double rival_lower, DecideReport* report) {
  HypothesisRecord& r = hypotheses.records.at(id);
  const int edge = graph.edge_of.at(id);
  const Estimate::Saved saved = estimate.Save();
  if (absl::Status s = estimate.Activate(edge); !s.ok()) return s;
  SolveOptions o;
  o.max_iterations = options.solve_max_iterations;
  o.function_tolerance = options.solve_function_tolerance;
  o.sparse_library = options.sparse_library;
  o.variable_nodes = bounds.LocalWindow(graph.edges[edge], local_solve_nodes);
  absl::StatusOr<SolveSummary> summary = estimate.optimizer->Solve(o);
  if (!summary.ok()) return summary.status();
  ++stats.local_solves;
  const double with = summary->final_chi2;
  const double cost = estimate.Half(with - saved.chi2_optimum) - r.log_likelihood;
  if (cost < options.reject_cost && cost <= rival_lower) {
    hypotheses.SetActive(r, true, &stats);
    r.accept_cost = cost;
    estimate.chi2 = with;
    estimate.chi2_optimum =
        std::min(estimate.chi2, saved.chi2_optimum + std::max(0.0, lower + r.log_likelihood));
    estimate.dirty = true;
    ++stats.accepted_by_local_solve;
    ++report->accepted;
    report->changed_active_set = true;
    return true;
  }
  if (absl::Status s = estimate.Deactivate(edge); !s.ok()) return s;
  estimate.Restore(saved);
  return false;
}

absl::Status TreeSearch::DecideSupported(DecideReport* report, bool recheck_map, bool all) {
  int rechecks = 0;
  while (std::optional<std::vector<core::ConstraintId>> group =
             support.NextSupported(recheck_map, all, &rechecks)) {
    if (absl::Status s = DecideLevel(*group, report, /*force_verified=*/true); !s.ok()) return s;
  }
  stats.waiting = static_cast<int64_t>(support.waiting.size());
  return absl::OkStatus();
}

}  // namespace adit::backend::association
