// Server-side loop-closure search (Hess et al. 2016 §V), the map builder's ConstraintFinder: for
// a newly added submap, proposes constraints to older submaps (kLoopClosure within a robot,
// kInterRobot across robots; status kCandidate) with information = covariance⁻¹ and the match
// score. Accepting or rejecting them is the caller's job (backend/data_association/data_association.h). Three
// searches feed it: the local search around the estimate (local_search.h), the global search by
// place descriptors (global_search.h) and the join search against other robots' maps in unrelated
// frames (join_search.h). Their matches run together on a thread pool, with the proposals, their
// order and every counter of the serial search (match_runner.h), over cached candidate grids
// (grid_cache.h). Those headers are internal to this folder: callers include this one.
// See docs/design.md, sections "Loop-closure search", "Global loop-closure search" and
// "Parallel matching".
// Thread-safety: FindConstraints, FindJoinedConstraints, MatchPair and stats() from one thread at
// a time (the graph worker thread); the pool's threads only run matches over immutable grids and
// points.
#pragma once

#include <cstdint>
#include <memory>
#include <vector>

#include "backend/constraint_finder.h"
#include "backend/loop_closure/loop_closure_options.h"
#include "backend/types/map_snapshot.h"
#include "core/ids.h"
#include "core/pose2.h"
#include "core/submap.h"

namespace adit::backend {

struct MapAgreement;  // map_agreement.h


// Counters are those of the serial search whatever matcher_threads is. `seconds` and
// `seconds_global` are wall-clock time of the calling thread; seconds_grids, seconds_search and
// seconds_refine are summed over the tasks that ran them, on whichever thread, so with
// matcher_threads > 1 they may add up to more than `seconds` (thread-seconds, the work done).
struct LoopClosureStats {
  int64_t searches = 0;      // FindConstraints calls
  int64_t candidates = 0;    // matches attempted
  int64_t proposals = 0;     // matches above the score
  int64_t rejected_overlap = 0;  // above the score but failed the overlap verification
  int64_t budget_exhausted = 0;  // searches stopped at max_search_evaluated
  // Misses of the grid cache. (A grid evicted and needed again within one step of a call is
  // still held, so it is reused rather than rebuilt, but it counts, as in the serial search.)
  int64_t grids_built = 0;
  double seconds = 0;
  double seconds_grids = 0;   // building grids and search stacks (thread-seconds)
  double seconds_search = 0;  // correlative searches (thread-seconds)
  double seconds_refine = 0;  // refinements (thread-seconds)
  // Global search (candidates and proposals above include these).
  int64_t global_searches = 0;    // runs within the new submap's component
  int64_t join_searches = 0;      // runs against other components' submaps
  int64_t global_candidates = 0;  // alignments verified (matches attempted)
  int64_t global_proposals = 0;   // of which passed
  int64_t global_ambiguous = 0;   // runs whose best alignment had a contradicting near rival
  int64_t global_unsupported = 0; // runs whose best alignment the preceding submaps did not confirm
  int64_t join_disagreed = 0;     // join alignments whose neighbourhood did not lie on the other map
  int64_t join_pending = 0;       // join matches kept pending until corroborated (join_evidence.h)
  int64_t join_corroborated = 0;  // groups of them proposed (a join's evidence)
  int64_t join_uncorroborated = 0;  // evaluations that found no group yet
  int64_t descriptors_built = 0;
  double seconds_global = 0;      // of `seconds`: descriptors, ranking and verification
};

// Whether a join alignment whose pair scored `score` and whose neighbourhood measured
// `agreement` passes (the join rule above).
bool JoinAlignmentPasses(const LoopClosureOptions& options, double score, const MapAgreement& agreement);

class LoopClosureFinder : public ConstraintFinder {
 public:
  explicit LoopClosureFinder(const LoopClosureOptions& options = {});
  ~LoopClosureFinder() override;

  std::vector<ConstraintProposal> FindConstraints(const core::SubmapId& new_submap,
                                                  const MapSnapshot& estimate) override;
  // The local search only, over other robots' submaps of the same component without a
  // hypothesis with `submap` yet (no preceding submaps, no global search).
  std::vector<ConstraintProposal> FindJoinedConstraints(const core::SubmapId& submap,
                                                        const MapSnapshot& estimate) override;

  // One candidate pair, exposed for tests: matches `to`'s points against `from`'s grid
  // around `from_to_guess` with the given window. Returns false when the score is below
  // `min_score` (or a submap is unusable).
  bool MatchPair(const core::Submap& from, const core::Submap& to, const core::Pose2& from_to_guess,
                 double linear_window_m, double angular_window_rad, double min_score,
                 ConstraintProposal* proposal);

  const LoopClosureStats& stats() const { return stats_; }
  const LoopClosureOptions& options() const { return options_; }

 private:
  struct Parts;  // the grid cache, the match runner, the descriptors, the global and join searches
  std::vector<ConstraintProposal> Find(const core::SubmapId& new_submap, const MapSnapshot& estimate,
                                       bool joined_only);

  LoopClosureOptions options_;
  LoopClosureStats stats_;
  std::unique_ptr<Parts> parts_;
};

}  // namespace adit::backend
