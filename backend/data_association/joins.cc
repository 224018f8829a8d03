#include "backend/data_association/joins.h"

#include <algorithm>
#include <tuple>

#include "backend/data_association/clusters.h"

namespace adit::backend::association {

std::map<std::pair<int32_t, int32_t>, std::vector<core::ConstraintId>> JoinReview::AcceptedJoins()
    const {
  std::map<std::pair<int32_t, int32_t>, std::vector<core::ConstraintId>> joins;
  for (int ei : graph.cross_robot_edges) {
    const GraphEdge& e = graph.edges[ei];
    if (!e.active || !hypotheses.records.count(e.constraint.id)) continue;  // fixed: never revised
    const int32_t a = graph.node_ids[e.a].robot, b = graph.node_ids[e.b].robot;
    joins[std::minmax(a, b)].push_back(e.constraint.id);
  }
  for (auto& [robots, ids] : joins) std::sort(ids.begin(), ids.end());
  return joins;
}

double JoinReview::Cost(const core::ConstraintId& id) const {
  return estimate.Half(estimate.EdgeResidual(graph.edge(id))) -
         hypotheses.records.at(id).log_likelihood;
}

absl::Status JoinReview::Drop(const std::vector<core::ConstraintId>& ids) {
  for (const core::ConstraintId& id : ids) {
    if (absl::Status s = estimate.Deactivate(graph.edge_of.at(id)); !s.ok()) return s;
    hypotheses.SetActive(hypotheses.records.at(id), false, &stats);
  }
  return absl::OkStatus();
}

int JoinReview::Violations(const std::vector<core::ConstraintId>& members) const {
  int n = 0;
  for (const core::ConstraintId& id : members) {
    if (estimate.EdgeResidual(graph.edge(id)) / estimate.scale > options.join_gate_chi2) ++n;
  }
  return n;
}

std::optional<JoinReview::Alternative> JoinReview::BestAlternative(
    int32_t robot_a, int32_t robot_b, const std::vector<core::ConstraintId>& members) const {
  const std::map<int32_t, int32_t> roots = components.RobotRoots(&members);
  const int32_t side_a = Components::RootOf(roots, robot_a);
  const int32_t side_b = Components::RootOf(roots, robot_b);
  if (side_a == side_b) return std::nullopt;
  const auto side = [&](int node) { return Components::RootOf(roots, graph.node_ids[node].robot); };
  std::vector<std::pair<double, int>> seeds;  // (−ll, edge): likeliest first
  for (int ei : graph.cross_robot_edges) {
    const GraphEdge& e = graph.edges[ei];
    const auto r = hypotheses.records.find(e.constraint.id);
    if (e.active || r == hypotheses.records.end() ||
        r->second.constraint.status != ConstraintStatus::kRejected ||
        std::binary_search(members.begin(), members.end(), e.constraint.id) ||
        std::minmax(side(e.a), side(e.b)) != std::minmax(side_a, side_b)) {
      continue;
    }
    seeds.push_back({-r->second.log_likelihood, ei});
  }
  if (static_cast<int>(seeds.size()) < options.rejoin_min_matches) return std::nullopt;
  std::sort(seeds.begin(), seeds.end());
  constexpr size_t kMaxSeeds = 16;
  std::optional<Alternative> best;
  for (size_t k = 0; k < seeds.size() && k < kMaxSeeds; ++k) {
    const GraphEdge& s = graph.edges[seeds[k].second];
    // T moves side b so that the seed holds exactly: x_b = x_a · z.
    const bool a_first = side(s.a) == side_a;
    const core::Pose2 t = a_first ? estimate.Pose(s.a) * s.constraint.from_to * estimate.Pose(s.b).inverse()
                                  : estimate.Pose(s.b) * s.constraint.from_to.inverse() *
                                        estimate.Pose(s.a).inverse();
    const auto placed = [&](int node) {
      return side(node) == side_b ? t * estimate.Pose(node) : estimate.Pose(node);
    };
    const int64_t seed_level = hypotheses.records.at(s.constraint.id).level;
    std::map<int64_t, std::pair<double, core::ConstraintId>> fitting;  // per level, the cheapest
    for (const auto& [unused, ei] : seeds) {
      const GraphEdge& g = graph.edges[ei];
      const HypothesisRecord& r = hypotheses.records.at(g.constraint.id);
      if (r.level == seed_level) continue;
      const double cost =
          estimate.Half(Residual(placed(g.a), placed(g.b), g.constraint)) - r.log_likelihood;
      if (cost >= options.reject_cost) continue;
      auto [it, added] = fitting.try_emplace(r.level, cost, g.constraint.id);
      if (!added && cost < it->second.first) it->second = {cost, g.constraint.id};
    }
    if (static_cast<int>(fitting.size()) + 1 < options.rejoin_min_matches) continue;
    if (best && best->partners.size() >= fitting.size()) continue;
    best = Alternative{s.constraint.id, {}};
    for (const auto& [level, entry] : fitting) best->partners.push_back(entry.second);
  }
  return best;
}

absl::StatusOr<int> JoinReview::Review(DecideReport* report) {
  if (!options.revise_joins) return 0;
  int revised = 0;
  bool settled = false;
  for (const auto& join : AcceptedJoins()) {
    // Named references, not a structured binding: clang 14 cannot capture one in a lambda.
    const auto& robots = join.first;
    const auto& members = join.second;
    // An earlier revision of this review may have taken members out.
    if (std::any_of(members.begin(), members.end(), [&](const core::ConstraintId& id) {
          return hypotheses.records.at(id).constraint.status != ConstraintStatus::kActive;
        })) {
      continue;
    }
    const auto contradicted = [&](Seen* seen) {
      const std::optional<Alternative> alternative =
          BestAlternative(robots.first, robots.second, members);
      *seen = Seen{members, Violations(members),
                   static_cast<int>(backtracking.ConflictsNaming(members).size()),
                   alternative ? static_cast<int>(alternative->size()) : 0};
      return std::max(seen->violations, seen->conflicts) >= options.join_min_violations ||
             seen->alternative > 0;
    };
    Seen seen;
    if (!contradicted(&seen)) continue;
    if (!settled) {  // judged at the optimum of the active set, not at a bound's estimate
      if (absl::Status s = estimate.Settle(options.solve_max_iterations); !s.ok()) return s;
      settled = true;
      if (!contradicted(&seen)) continue;
    }
    if (const auto last = reviewed_.find(robots); last != reviewed_.end() && last->second == seen) {
      continue;  // nothing new since it was upheld
    }
    if (!estimate.BudgetLeft()) {
      report->bound_cut = true;
      ++stats.bound_cuts;
      break;
    }
    reviewed_[robots] = seen;
    ++stats.join_reviews;
    absl::StatusOr<bool> out = Revise(robots, members, report);
    if (!out.ok()) return out.status();
    if (!*out) continue;
    ++revised;
    ++stats.joins_revised;
  }
  return revised;
}

absl::StatusOr<std::vector<core::ConstraintId>> JoinReview::AcceptFitting(
    const std::vector<core::ConstraintId>& members) {
  const std::map<int32_t, int32_t> roots = components.RobotRoots();
  const std::vector<core::ConstraintId> conflicts = backtracking.ConflictsNaming(members);
  std::vector<core::ConstraintId> accepted;
  for (auto& [id, r] : hypotheses.records) {
    if (r.constraint.status != ConstraintStatus::kRejected || !r.verified ||
        hypotheses.level_active[r.level] > 0 ||
        std::binary_search(members.begin(), members.end(), id)) {
      continue;
    }
    const GraphEdge& e = graph.edge(id);
    // The join's conflicts are tried whatever their residual now (the solve may bend the map
    // to them); the others when they already fit.
    if (Components::RootOf(roots, graph.node_ids[e.a].robot) !=
            Components::RootOf(roots, graph.node_ids[e.b].robot) ||
        (!std::binary_search(conflicts.begin(), conflicts.end(), id) &&
         Cost(id) >= options.reject_cost)) {
      continue;
    }
    if (absl::Status s = estimate.Activate(graph.edge_of.at(id)); !s.ok()) return s;
    hypotheses.SetActive(r, true, &stats);
    accepted.push_back(id);
  }
  if (accepted.empty()) return accepted;
  if (absl::Status s = estimate.Solve(2 * options.solve_max_iterations); !s.ok()) return s;
  std::vector<core::ConstraintId> kept, gone;
  for (const core::ConstraintId& id : accepted) {
    (Cost(id) < options.reject_cost ? kept : gone).push_back(id);
  }
  if (absl::Status s = Drop(gone); !s.ok()) return s;
  return kept;
}

absl::StatusOr<std::vector<core::ConstraintId>> JoinReview::Rejoin(
    const std::pair<int32_t, int32_t>& robots, const std::vector<core::ConstraintId>& members) {
  const std::optional<Alternative> alternative = BestAlternative(robots.first, robots.second, members);
  if (!alternative) return std::vector<core::ConstraintId>{};
  const Estimate::Saved saved = estimate.Save();
  const int64_t joins_before = stats.joins;
  std::vector<core::ConstraintId> ids = {alternative->seed};
  if (absl::Status s = components.ActivateJoining(graph.edge_of.at(alternative->seed)); !s.ok()) {
    return s;
  }
  hypotheses.SetActive(hypotheses.records.at(alternative->seed), true, &stats);
  for (const core::ConstraintId& id : alternative->partners) {
    if (absl::Status s = estimate.Activate(graph.edge_of.at(id)); !s.ok()) return s;
    hypotheses.SetActive(hypotheses.records.at(id), true, &stats);
    ids.push_back(id);
  }
  if (absl::Status s = estimate.Solve(options.solve_max_iterations); !s.ok()) return s;
  std::vector<core::ConstraintId> kept, gone;
  for (const core::ConstraintId& id : ids) (Cost(id) < options.reject_cost ? kept : gone).push_back(id);
  if (static_cast<int>(kept.size()) >= options.rejoin_min_matches &&
      std::find(kept.begin(), kept.end(), alternative->seed) != kept.end()) {
    if (absl::Status s = Drop(gone); !s.ok()) return s;
    return kept;
  }
  if (absl::Status s = Drop(ids); !s.ok()) return s;
  estimate.Restore(saved);
  stats.joins = joins_before;
  return std::vector<core::ConstraintId>{};
}

absl::StatusOr<bool> JoinReview::Revise(const std::pair<int32_t, int32_t>& robots,
                                        const std::vector<core::ConstraintId>& members,
                                        DecideReport* report) {
  const Estimate::Saved saved = estimate.Save();
  const int64_t joins_before = stats.joins;
  const double old_leaf = LeafScore(estimate, hypotheses);
  const int64_t rejected_before = hypotheses.rejected_levels;
  if (absl::Status s = Drop(members); !s.ok()) return s;
  // The levels the join's members leave empty count as one piece of evidence (the header).
  const int64_t emptied = hypotheses.rejected_levels - rejected_before;
  if (absl::Status s = estimate.Solve(2 * options.solve_max_iterations); !s.ok()) return s;
  absl::StatusOr<std::vector<core::ConstraintId>> rejoined = Rejoin(robots, members);
  if (!rejoined.ok()) return rejoined.status();
  absl::StatusOr<std::vector<core::ConstraintId>> accepted = AcceptFitting(members);
  if (!accepted.ok()) return accepted.status();
  accepted->insert(accepted->end(), rejoined->begin(), rejoined->end());
  // A bounded solve ends at or above the optimum: the gain from below.
  // The re-join's matches are one piece of evidence too: they save one group gate, not the
  // reject cost of each (an alternative as large as the join does not displace it).
  const auto as_group = [&](size_t n) {
    return n == 0 ? 0.0 : options.reject_cost * static_cast<double>(n) - GroupGate(options, n);
  };
  const double gain = LeafScore(estimate, hypotheses) - old_leaf +
                      as_group(static_cast<size_t>(emptied)) - as_group(rejoined->size());
  if (emptied > 0 && gain > 0) {
    for (const core::ConstraintId& id : members) {
      HypothesisRecord& r = hypotheses.records.at(id);
      r.accept_cost = Cost(id);
      r.cost_exact = true;
      ++report->rejected;
    }
    for (const core::ConstraintId& id : *accepted) {
      HypothesisRecord& r = hypotheses.records.at(id);
      r.accept_cost = Cost(id);
      r.cost_exact = true;
      r.conflict = false;
      ++report->accepted;
    }
    if (!rejoined->empty()) ++stats.rejoins;
    estimate.chi2_optimum = std::min(estimate.chi2_optimum, estimate.chi2);
    report->changed_active_set = true;
    return true;
  }
  if (absl::Status s = Drop(*accepted); !s.ok()) return s;
  for (const core::ConstraintId& id : members) {
    if (absl::Status s = estimate.Activate(graph.edge_of.at(id)); !s.ok()) return s;
    hypotheses.SetActive(hypotheses.records.at(id), true, &stats);
  }
  estimate.Restore(saved);
  stats.joins = joins_before;
  return false;
}

}  // namespace adit::backend::association
