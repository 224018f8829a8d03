// Backtracking of the lazy search (data_association.h): the conflicts the greedy steps found
// (hypotheses that passed the lower bound but not the exact test, with their suspects), the
// frontier nodes they make worth expanding (sets of accepted hypotheses to reject, each with an
// optimistic score over the current leaf), and the best-first expansion within the update's work
// bounds, which keeps a new leaf only when its exact score is higher and otherwise puts the
// problem back exactly.
// Thread-safety: none; owned by one DataAssociation.
#pragma once

#include <cstdint>
#include <map>
#include <set>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "backend/data_association/estimate.h"

namespace adit::backend::association {

struct Backtracking {
  Backtracking(const DataAssociationOptions& opt, Hypotheses& h, Estimate& e, AssociationStats& s)
      : options(opt), hypotheses(h), estimate(e), stats(s) {}

  // A hypothesis whose exact accept cost exceeded the reject cost although its lower bound
  // (`lower`) passed; `suspects` are the accepted hypotheses whose residual rose most.
  void AddConflict(const core::ConstraintId& id, double lower,
                   std::vector<core::ConstraintId> suspects);

  // Re-accepts rejected hypotheses that fit, then expands frontier nodes best first until none
  // beats the leaf or the budget is spent (a cut). Nothing when nothing moved.
  absl::Status Backtrack(DecideReport* report, bool anything_moved);

  // The hypotheses of the unresolved conflicts that name one of `ids` among their suspects.
  std::vector<core::ConstraintId> ConflictsNaming(const std::vector<core::ConstraintId>& ids) const;

  const DataAssociationOptions& options;
  Hypotheses& hypotheses;
  Estimate& estimate;
  AssociationStats& stats;

 private:
  struct Conflict {
    core::ConstraintId hypothesis;
    double gain = 0;  // reject cost saved if it could be accepted at its lower-bound cost
    std::vector<core::ConstraintId> suspects;
    int64_t seq = 0;
    bool resolved = false;
  };
  // Frontier node = a set of accepted suspects to reject; its optimistic score over the leaf.
  struct Candidate {
    std::vector<core::ConstraintId> reject;
    std::vector<int> conflicts;  // unresolved conflicts it would re-try
    double optimism = 0;         // optimistic score − leaf score
  };

  int Edge(const core::ConstraintId& id) const { return estimate.graph.edge_of.at(id); }
  absl::Status SetEdge(const core::ConstraintId& id, bool active);
  // The sets of accepted hypotheses worth rejecting (see Candidates).
  std::set<std::vector<core::ConstraintId>> FrontierSets(
      const std::map<core::ConstraintId, double>& gain_of) const;
  std::vector<Candidate> Candidates() const;
  // Expands one frontier node; returns true when it switched to the new leaf.
  absl::StatusOr<bool> Expand(const Candidate& cand);
  // Expand's trial: rejects cand.reject, re-tries its conflicts and the best other alignment of
  // every level the rejection empties; the re-tried hypotheses are returned.
  absl::StatusOr<std::vector<core::ConstraintId>> RejectAndRetry(const Candidate& cand);
  absl::Status ReacceptFitting(DecideReport* report);

  std::vector<Conflict> conflicts;
  int64_t conflict_seq = 0;
  std::map<std::vector<int64_t>, int64_t> expanded_up_to;  // frontier node → last conflict seen
};

}  // namespace adit::backend::association
