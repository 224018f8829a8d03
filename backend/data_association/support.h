// Support before commitment (data_association.h, DataAssociationOptions::require_support): a
// level the map cannot check, and every level that would join two components, waits as a
// candidate until a consistent partner arrives (another hypothesis between the same two stretches
// of trajectory whose cycle with it closes) or, for ordinary levels, until the map tightened
// enough to check it. This file keeps the waiting levels and answers which of them are ready;
// the tree search (tree_search.h) decides them.
// Thread-safety: none; owned by one DataAssociation.
#pragma once

#include <cstdint>
#include <map>
#include <optional>
#include <set>
#include <vector>

#include "backend/data_association/bounds.h"
#include "backend/data_association/components.h"

namespace adit::backend::association {

struct Support {
  Support(const DataAssociationOptions& opt, const HypothesisGraph& g, Hypotheses& h,
          const Estimate& e, const Components& c, const BoundEvaluator& b, AssociationStats& s)
      : options(opt), graph(g), hypotheses(h), estimate(e), components(c), bounds(b), stats(s) {}

  // A consistent partner of hypothesis `id` among the active and waiting ones: both ends within
  // the window on the same robots, in either orientation (robot a's submap seeing robot b's, or
  // b's seeing a's: the join searches of both robots' new submaps propose both), and the cycle
  // z⁻¹ · (x_i⁻¹x_i') · z' · (x_j'⁻¹x_j) closes under the two hypotheses' covariances (the short
  // stretches of trajectory between their ends are taken from the estimate, whose local drift
  // is small).
  bool HasPartner(const core::ConstraintId& id) const;

  // The hypotheses added by the current update (a new partner can only be one of them).
  void BeginUpdate() { touched.clear(); }
  void Touch(const std::vector<core::ConstraintId>& ids) {
    touched.insert(touched.end(), ids.begin(), ids.end());
  }
  // `level` waits (`join`: it would join two components).
  void Wait(int64_t level, bool join) {
    waiting.insert(level);
    if (join) join_levels.insert(level);
  }
  void StopWaiting(int64_t level) { waiting.erase(level); }

  // The first waiting level (in level order) that is ready: it found a consistent partner; with
  // `recheck_map`, also one the map can now check (at most kMaxRechecks path searches per update,
  // counted in `rechecks`); with `all`, any but a join without a partner. It stops waiting and
  // its hypotheses are rejected again, ready to be decided. nullopt when none is ready.
  std::optional<std::vector<core::ConstraintId>> NextSupported(bool recheck_map, bool all,
                                                              int* rechecks);

  const DataAssociationOptions& options;
  const HypothesisGraph& graph;
  Hypotheses& hypotheses;
  const Estimate& estimate;
  const Components& components;
  const BoundEvaluator& bounds;
  AssociationStats& stats;
  std::set<int64_t> waiting;                // levels waiting for support
  std::set<int64_t> join_levels;            // of which levels that would join components
  std::map<int64_t, int64_t> last_checked;  // waiting level → active edges at its last check
  std::vector<core::ConstraintId> touched;  // hypotheses added by the current update

 private:
  // Whether g, taken from `from` to `to` with `covariance`, closes the cycle with h (whose
  // covariance is `h_cov`).
  bool Closes(const Constraint& h, const Eigen::Matrix3d& h_cov, const core::SubmapId& from,
              const core::SubmapId& to, const core::Pose2& from_to,
              const Eigen::Matrix3d& covariance) const;
  bool Ready(int64_t level, bool recheck_map, bool all, int* rechecks);
};

}  // namespace adit::backend::association
