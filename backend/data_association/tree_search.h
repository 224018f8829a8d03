// The greedy step of the lazy search (data_association.h): one level (a group of alternative
// alignments of one pair) decided by its bounds where they decide it, by a local solve behind a
// backlog, and otherwise by exact re-optimisation; a level that would join two components, or
// that the map cannot check, waits for support (support.h). A hypothesis that passes the lower
// bound but fails the exact test becomes a conflict for backtracking (backtracking.h).
// Thread-safety: none; owned by one DataAssociation.
#pragma once

#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "backend/data_association/backtracking.h"
#include "backend/data_association/support.h"

namespace adit::backend::association {

struct TreeSearch {
  TreeSearch(const DataAssociationOptions& opt, HypothesisGraph& g, Hypotheses& h, Estimate& e,
             Components& c, const BoundEvaluator& b, Support& su, Backtracking& bt,
             AssociationStats& s)
      : options(opt), graph(g), hypotheses(h), estimate(e), components(c), bounds(b), support(su),
        backtracking(bt), stats(s) {}

  // One greedy level. `force_verified`: its support has arrived (it does not wait again).
  absl::Status DecideLevel(std::vector<core::ConstraintId> group, DecideReport* report,
                           bool force_verified = false);

  // Waiting levels that have found a consistent partner are decided now (in level order).
  // With `recheck_map`, also those the map can now check (it tightened: a solve happened); with
  // `all`, every waiting level (the end of a batch: the map is as tight as it gets).
  absl::Status DecideSupported(DecideReport* report, bool recheck_map = false, bool all = false);

  const DataAssociationOptions& options;
  HypothesisGraph& graph;
  Hypotheses& hypotheses;
  Estimate& estimate;
  Components& components;
  const BoundEvaluator& bounds;
  Support& support;
  Backtracking& backtracking;
  AssociationStats& stats;
  int local_solve_nodes = 0;  // set_local_solve_nodes: 0 = no local solves

 private:
  struct Option {
    core::ConstraintId id;
    Bounds bounds;
  };
  absl::Status DecideJoin(const std::vector<core::ConstraintId>& group, DecideReport* report);
  // Records the alternatives' lower bounds and whether the map (or a partner) checks them; true
  // when the level has to wait for support instead (it is then a candidate, not acting).
  bool WaitsForSupport(const std::vector<Option>& alternatives, bool force_verified);
  // 1. Accept by the upper bound when it also beats every alternative's lower bound.
  absl::StatusOr<bool> AcceptByUpperBound(std::vector<Option>& alternatives, DecideReport* report);
  // 2. Exact evaluation of every alternative the lower bound does not rule out.
  absl::Status DecideExactly(std::vector<Option>& alternatives, DecideReport* report);
  absl::StatusOr<double> ExactCost(const core::ConstraintId& id, bool keep_if_cheaper,
                                   std::vector<core::ConstraintId>* suspects);
  absl::StatusOr<bool> AcceptByLocalSolve(const core::ConstraintId& id, double lower,
                                          double rival_lower, DecideReport* report);
};

}  // namespace adit::backend::association
