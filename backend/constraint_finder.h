// Interface between the map builder and loop-closure search: given a newly added submap and
// the current estimate of the map, propose consistency constraints (loop closures within a
// robot, inter-robot constraints between robots) with their information matrices.
// Which proposals are accepted (robust loss now, the lazy data-association search later,
// Groundhog §4) is the map builder's decision, not the finder's.
// Thread-safety: called only from the graph worker thread.
#pragma once

#include <vector>

#include "backend/types/map_snapshot.h"

namespace adit::backend {

// One proposed alignment: `constraint` (type kLoopClosure or kInterRobot, status kCandidate)
// plus the matcher's score, so a data-association search can rank alternatives; several
// proposals for the same pair of submaps are distinct hypotheses (alignment a, b, ...).
struct ConstraintProposal {
  Constraint constraint;
  double match_score = 0;        // matcher's score in [0, 1] (fraction of points explained)
  double match_log_likelihood = 0;
  // The verification on the overlap: the share of the new submap's (refinement) points that fall
  // on known cells of the candidate's grid, and their mean probability there.
  double overlap_fraction = 0;
  double overlap_mean = 0;
};

class ConstraintFinder {
 public:
  virtual ~ConstraintFinder() = default;
  // `estimate` already contains `new_submap` with its predicted pose.
  virtual std::vector<ConstraintProposal> FindConstraints(const core::SubmapId& new_submap,
                                                          const MapSnapshot& estimate) = 0;
  // After robots joined: an older submap against the other robots' submaps of its component
  // that it has no hypothesis with yet (their frames were unrelated when it arrived). Default:
  // nothing.
  virtual std::vector<ConstraintProposal> FindJoinedConstraints(const core::SubmapId& submap,
                                                                const MapSnapshot& estimate) {
    (void)submap;
    (void)estimate;
    return {};
  }
};

}  // namespace adit::backend
