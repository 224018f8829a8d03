// Server-side loop-closure search (DESIGN.md "Constraint graph"; Hess et al. 2016 §V): for a
// newly added submap, candidates are older submaps (of any robot) whose estimated pose is near
// enough given the accumulated uncertainty: always the immediately preceding submaps of the same
// robot (they overlap), otherwise those within a distance bound that grows with the path length
// along the chain since the candidate (a different robot's submaps within a fixed bound).
// Matching a candidate = the new submap's points against the candidate's grid with the
// branch-and-bound correlative search over a window that also grows with the uncertain path
// length: the shortest path to the candidate over the constraints accepted so far (a closed loop
// is a shortcut), then
// Ceres refinement; a match at or above the minimum score becomes a ConstraintProposal
// (kLoopClosure within a robot, kInterRobot across robots; status kCandidate) with
// information = covariance⁻¹ and the score. Accepting or rejecting proposals is the caller's job
// (robust loss in MapBuilder, later the lazy data-association search).
// Candidate grids and their branch-and-bound stacks are cached (LRU).
// Global search (issue "Loop closure under large drift"): the windows above cover a bounded
// drift only; when the estimate is off by more (heading errors of tens of degrees, metres of
// position) or two robots' frames are unrelated, a revisit lies outside every window. So for
// every global.every-th new submap of a robot, every older submap of the same robot
// (but the candidates.always_match_previous preceding ones) and every submap of other robots is ranked by
// a rotation-invariant place descriptor (submap_descriptor.h: ring-key pre-selection, then the
// full comparison over circular shifts, which also yields the relative rotation; the
// translation aligns the descriptors' centres), independently of the estimate. The best few
// alignments are verified like any candidate (MatchPair: branch-and-bound in a window around
// the descriptor's guess, refinement, overlap verification, the same work bound). An alignment
// the local search of the same call already covered (a proposal for that pair, or a guess
// inside the window it searched for the pair) keeps its rank but is not verified again; one
// that verifies within the window the local search would search for its candidate (around the
// estimate) is not proposed either: that is the local search's business (its candidate
// selection passed the candidate over), so the global search only adds what lies beyond the
// local search's reach, and leaves the result unchanged where the estimate is good.
// Nothing but the match supports a global alignment, and buildings alias: on aces, long
// corridors and their 180° turns give sharp, well-scoring matches to the wrong place (score
// 0.57, 90 % of the points on known cells), as do the symmetric corridors of the simulator's
// loop world. So the verified alignments are hypotheses of where the new submap is (the
// candidate's estimated pose times the match), decided together, in the spirit of a ratio
// test and of geometric verification over a sequence:
//   * one that contradicts a loop closure the local search just found, or a verified one
//     within its reach, is dropped (those have the estimate's support);
//   * the best-scoring one must pass stricter thresholds (global.min_score,
//     global.min_overlap_mean);
//   * no contradicting one may score within global.ambiguity_margin of it (an ambiguous place);
//   * the new submap's global.support preceding submaps, placed by it and the chain (accurate
//     over a few submaps however drifted the whole is), must match the old submaps around the
//     candidate in the small windows of the preceding-submap matches.
// Then it passes, with the verified ones consistent with it that pass the thresholds too, as
// proposals like the local ones (kLoopClosure; kInterRobot across robots: the seed of merging
// robots' maps). Measured on intel, aces and fr079 with the older submaps displaced by a rigid
// motion (47 m, 74°) so that only the global search reaches them, and every submap searched
// (five times the default rate; truth = the final estimate of a normal run): 48, 0 and 8
// correct proposals (for 36 of 266, 0 of 133 and 7 of 153 submaps), no wrong one; 26, 21 and
// 39 ms per search. Replaying the verified alignments offline, the rule without the support
// check let one wrong one through on aces, and thresholds of (0.45, 0.55) without it eight.
// Descriptors are computed once per submap and kept (~1 KB each).
// Parallel matching (Cartographer's constraint builder runs its matchers on a thread pool and
// feeds the single writer): the matches of one step of a call (the local candidates; the
// verification of the global or join search's alignments; the support matches) run together on
// a pool of matcher_threads threads, the calling thread included. Their grids are fetched first,
// on the calling thread (the missing ones built on the pool), and held (shared_ptr) until the
// step ends, so the cache's eviction cannot free a grid in use; the new submap's thinned points
// are computed once per call; each match writes its own slot (result and counters), and the
// slots are merged in candidate order, with the cache's lookups and insertions replayed in that
// order too. So proposals, their order and every counter are exactly those of the serial search
// (matcher_threads = 1), whatever the thread count. The support matches of one global search are
// run together although the serial search stops at the first that fails: those after it are
// discarded unaccounted (counters, cache, descriptors), as if never run.
// Thread-safety: FindConstraints, FindJoinedConstraints, MatchPair and stats() from one thread at
// a time (the graph worker thread); the pool's threads only run matches over immutable grids and
// points.
#pragma once

#include <cstdint>
#include <list>
#include <memory>
#include <unordered_map>
#include <vector>

#include "backend/constraint_finder.h"
#include "backend/loop_closure/loop_closure_options.h"
#include "backend/loop_closure/map_agreement.h"
#include "backend/loop_closure/submap_descriptor.h"
#include "core/ids.h"
#include "core/laser_scan.h"

namespace adit::core {
class ThreadPool;
}  // namespace adit::core

namespace adit::backend {

// Counters are those of the serial search whatever matcher_threads is. `seconds` and
// `seconds_global` are wall-clock time of the calling thread; seconds_grids, seconds_search and
// seconds_refine are summed over the tasks that ran them, on whichever thread, so with
// matcher_threads > 1 they may add up to more than `seconds` (thread-seconds, the work done).
struct LoopClosureStats {
  int64_t searches = 0;      // FindConstraints calls
  int64_t candidates = 0;    // matches attempted
  int64_t proposals = 0;     // matches above the score
  int64_t rejected_overlap = 0;  // above the score but failed the overlap verification
  int64_t budget_exhausted = 0;  // searches stopped at matching.max_search_evaluated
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
  struct CachedGrid;   // a grid and its search stack: immutable, shared by concurrent matches
  std::vector<ConstraintProposal> Find(const core::SubmapId& new_submap, const MapSnapshot& estimate,
                                       bool joined_only);
  struct CacheEntry;
  struct MatchPoints;  // a submap's points thinned for the search and for the refinement
  struct MatchTask;    // one match: its inputs, its grid and its result slot
  MatchPoints PointsFor(const core::Submap& submap) const;
  // Runs the tasks' matches on the pool: fetches their grids from the cache without touching it
  // (the missing ones built on the pool), then matches, each task into its own slot. Accounts
  // nothing: CommitMatches does.
  void RunMatches(std::vector<MatchTask>* tasks);
  // Accounts the first `n` tasks as the serial search would have run them, in order: the grid
  // cache's lookups and insertions (LRU, evictions), the counters.
  void CommitMatches(const std::vector<MatchTask>& tasks, size_t n);
  // The serial search's cache access for `id`: a hit moves it to the front; a miss inserts
  // `grid` (if usable) and evicts the least recently used beyond the bounds.
  void TouchCache(const core::SubmapId& id, const std::shared_ptr<const CachedGrid>& grid);
  // One match, reading only the task, its grid and the options (so tasks can run concurrently).
  void Match(MatchTask* task) const;
  // Whether the new submap's preceding submaps (global.support of them) also match the old
  // map around `hypothesis.constraint.from` where the hypothesis and the chain put them.
  // With `matched` (a join's): every step runs, without the overlap-mean threshold, and the
  // matches found are appended to it.
  bool Supported(const core::Submap& new_submap, const MapSnapshot& estimate,
                 const ConstraintProposal& hypothesis,
                 std::vector<ConstraintProposal>* matched = nullptr);
  const SubmapDescriptor& DescriptorFor(const core::Submap& submap);
  // The new side of the join's check: the new submap and its preceding ones (their voxel-filtered
  // points kept in `clouds`), in the new submap's frame; empty when the new submap has no pose.
  std::vector<PlacedPoints> NewNeighbourhood(const core::Submap& new_submap, const MatchPoints& new_points,
                                             const MapSnapshot& estimate,
                                             std::vector<core::PointCloud2>* clouds) const;
  // How the new side `news` lies on the other component's map under `alignment` (a verified
  // join alignment; map_agreement.h).
  MapAgreement NeighbourhoodAgreement(const core::Submap& new_submap, const std::vector<PlacedPoints>& news,
                                      const MapSnapshot& estimate, const ConstraintProposal& alignment);
  // The local search's reach for an older submap: the window around the estimate's guess it
  // searches (or would search, had it selected the candidate), and what it did.
  struct LocalReach {
    core::Pose2 guess;
    double linear_window_m = 0, angular_window_rad = 0;
    bool attempted = false, proposed = false;
    bool Contains(const core::Pose2& from_to) const;
  };
  // The global search for `new_submap`, given the local search's reach per older submap and
  // its proposals (`local`).
  std::vector<ConstraintProposal> GlobalSearch(
      const core::Submap& new_submap, const MatchPoints& new_points, const MapSnapshot& estimate,
      const std::unordered_map<core::SubmapId, LocalReach>& reach,
      const std::vector<ConstraintProposal>& local, bool other_frames);

  LoopClosureOptions options_;
  LoopClosureStats stats_;
  std::unique_ptr<core::ThreadPool> pool_;
  std::list<core::SubmapId> lru_;
  std::unordered_map<core::SubmapId, CacheEntry> cache_;
  size_t cache_bytes_ = 0;
  SubmapDescriptorOptions descriptor_options_;
  std::unordered_map<core::SubmapId, SubmapDescriptor> descriptors_;
  // The other components' submaps' cells for the join's neighbourhood check, least recently used
  // evicted beyond join.cells_cache_mb.
  std::shared_ptr<const std::vector<uint8_t>> JoinCellsFor(const std::shared_ptr<const core::Submap>& submap);
  struct JoinCells {
    std::weak_ptr<const core::Submap> source;  // a replaced submap is not served stale cells
    std::shared_ptr<const std::vector<uint8_t>> cells;
    uint64_t last_use = 0;
  };
  std::unordered_map<core::SubmapId, JoinCells> join_cells_;
  size_t join_cells_bytes_ = 0;
  uint64_t join_cells_tick_ = 0;
};

}  // namespace adit::backend
