// Joins as revisable hypotheses of the lazy search (data_association.h; issue 28 item 2). A join
// is the group of accepted inter-robot hypotheses between two robots (the corroborated matches
// the join search proposed together, and those accepted in the joined map since). After the
// greedy steps of an update it is reviewed like a cluster (clusters.h):
//   * contradicted: at least `join_min_violations` of its members have a whitened residual
//     eᵀΩe/σ̂² past `join_gate_chi2` (later evidence, intra- or inter-robot, was accepted and
//     bent the map away from it), or at least that many unresolved conflicts (hypotheses the
//     exact test rejected, backtracking.h) name its members among their suspects (the later
//     evidence was rejected because of it), or the rejected inter-robot hypotheses between the
//     two sides it joins hold an alternative join: at least `rejoin_min_matches` of them that
//     fit together once one of them places the sides (a rigid move, evaluated without a solve);
//   * then judged as a whole: its members leave the problem (a warm solve), the best alternative
//     join is taken when the sides split (below: re-join), the join's conflicts and the rejected
//     hypotheses of the graph that now fit (½r/σ̂² − ll < reject_cost; their pair's level empty,
//     not between two components) are accepted, a solve, and those that do not fit leave again.
//     The join is revised when that leaf beats the current one with the join's members counted
//     as one piece of evidence: the gain ½Δχ²/σ̂² − Σll_join + Σll_accepted + reject_cost ×
//     #accepted must exceed the group gate reject_cost + ½χ²_{3(n−1)}(cluster_p) instead of the
//     tree's n × reject_cost (and a re-join's k matches likewise save one gate of k, so an
//     alternative no better than the join does not displace it). Otherwise the problem is put
//     back exactly. A join is reviewed again
//     only when its members, violations or conflicts changed.
//   * a revised join's members become kRejected; when no other active edge ties the two robots,
//     their components split (each keeps its gauge: the optimiser holds each component's
//     smallest node) and the robots' frames are independent again;
//   * re-join: the alternative's seed moves one component rigidly onto the other
//     (Components::ActivateJoining), its fitting partners are activated, and after a solve the
//     re-join is kept when at least `rejoin_min_matches` of them (one per pair of submaps) still
//     fit (½r/σ̂² − ll < reject_cost); the revision's gain then includes their saved reject costs.
// The decisions are constraint statuses, so a restore reproduces them (no state of its own
// beyond the review's memo).
// Thread-safety: none; owned by one DataAssociation.
#pragma once

#include <cstdint>
#include <map>
#include <optional>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"
#include "backend/data_association/backtracking.h"
#include "backend/data_association/components.h"

namespace adit::backend::association {

struct JoinReview {
  JoinReview(const DataAssociationOptions& opt, HypothesisGraph& g, Hypotheses& h, Estimate& e,
             Components& c, const Backtracking& b, AssociationStats& s)
      : options(opt), graph(g), hypotheses(h), estimate(e), components(c), backtracking(b),
        stats(s) {}

  // The accepted joins: (smaller robot, larger robot) → the active hypotheses between them.
  std::map<std::pair<int32_t, int32_t>, std::vector<core::ConstraintId>> AcceptedJoins() const;

  // Reviews every contradicted join (see the header) within the update's budget; returns how
  // many were revised. The estimate is settled first.
  absl::StatusOr<int> Review(DecideReport* report);

  const DataAssociationOptions& options;
  HypothesisGraph& graph;
  Hypotheses& hypotheses;
  Estimate& estimate;
  Components& components;
  const Backtracking& backtracking;
  AssociationStats& stats;

 private:
  struct Seen {
    std::vector<core::ConstraintId> members;
    int violations = 0, conflicts = 0, alternative = 0;
    bool operator==(const Seen&) const = default;
  };
  // An alternative join between the sides `members` tie: its seed and the partners that fit
  // once the seed places the sides (one per level).
  struct Alternative {
    core::ConstraintId seed;
    std::vector<core::ConstraintId> partners;
    size_t size() const { return partners.size() + 1; }
  };
  // How many members are past the gate.
  int Violations(const std::vector<core::ConstraintId>& members) const;
  // The best alternative (most partners; the likeliest seed on ties) among the rejected
  // inter-robot hypotheses between the two sides of robot_a and robot_b once `members` are
  // out; none when the sides do not split or no seed gathers rejoin_min_matches.
  std::optional<Alternative> BestAlternative(int32_t robot_a, int32_t robot_b,
                                             const std::vector<core::ConstraintId>& members) const;
  // The trial: the members out, the alternative in when the sides split, the fitting rejected
  // hypotheses in; kept when it gains (the header), else the problem is put back exactly.
  absl::StatusOr<bool> Revise(const std::pair<int32_t, int32_t>& robots,
                              const std::vector<core::ConstraintId>& members,
                              DecideReport* report);
  // The alternative, taken after the members left: the ids activated and kept (empty when it
  // does not hold after a solve; then the problem is put back).
  absl::StatusOr<std::vector<core::ConstraintId>> Rejoin(
      const std::pair<int32_t, int32_t>& robots, const std::vector<core::ConstraintId>& members);
  // The rejected hypotheses that fit once the join is out, accepted (the estimate solved).
  absl::StatusOr<std::vector<core::ConstraintId>> AcceptFitting(
      const std::vector<core::ConstraintId>& members);
  // ½r/σ̂² − ll of a hypothesis at the current estimate.
  double Cost(const core::ConstraintId& id) const;
  // Takes `ids` out of the problem and marks them rejected.
  absl::Status Drop(const std::vector<core::ConstraintId>& ids);

  std::map<std::pair<int32_t, int32_t>, Seen> reviewed_;  // the last review of each join
};

}  // namespace adit::backend::association
