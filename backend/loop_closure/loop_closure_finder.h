// Server-side loop-closure search (Hess et al. 2016 §V), the map builder's ConstraintFinder: for
// a newly added submap, proposes constraints to older submaps (kLoopClosure within a robot,
// kInterRobot across robots; status kCandidate) with information = covariance⁻¹ and the match
// score. Accepting or rejecting them is the caller's job (backend/data_association.h). Three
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
#include "backend/map_snapshot.h"
#include "core/ids.h"
#include "core/pose2.h"
#include "core/submap.h"

namespace adit::backend {

struct MapAgreement;  // map_agreement.h

struct LoopClosureOptions {
  // --- Threads that run the matches of a call, the calling thread included (1 = serial, no
  // thread started). Proposals and counters do not depend on it. Default 2 rather than the
  // machine's core count: the server's target machine has two cores, on which the graph thread
  // is the one that falls behind; a fixed value keeps config/server.json equal to the built-in
  // defaults and the timings comparable across machines. A local search has at most
  // always_match_previous + max_candidates (13) matches and a global one global_max_candidates
  // (3), so more than a few threads gain little. On intel with both cores idle, 2 threads cut
  // the search from 11 s to 7 s and the per-update p50 / p95 from 44 / 95 to 30 / 64 ms (README).
  int matcher_threads = 2;
  // --- Candidate selection.
  int always_match_previous = 3;           // the n preceding submaps of the same robot
  double search_radius_base_m = 4.0;       // distance bound = base + per_m · path length
  double search_radius_per_m = 0.1;
  double max_search_radius_m = 15.0;
  double inter_robot_search_radius_m = 15.0;
  int max_candidates = 10;                 // besides the previous ones, nearest first
  // --- Matching.
  // The new submap's points: adaptively thinned for the correlative search, voxel-filtered for
  // the refinement.
  double search_points_max_length_m = 0.5;
  int search_points_min_num = 600;
  double refine_points_voxel_m = 0.1;
  double angular_step_rad = 0.004;         // of the correlative search (the refinement is finer)
  // Mild preference for the estimate's guess inside the window (against aliasing along
  // corridors): score penalty = factor · (offset / window)², in probability units.
  double guess_penalty = 0.05;
  int branch_and_bound_depth = 7;
  // Work bound of one match (candidates scored at all levels; ~1 µs each): on sparse or weakly
  // structured submaps the bounds prune little and a wide window would take seconds. A search
  // that reaches it proposes nothing. Intel needs at most 37 000; on aces 10 searches reach it
  // and none of them would have become an accepted closure (same result down to 50 000).
  int64_t max_search_evaluated = 100000;
  double linear_window_base_m = 1.0;       // window = base + per_m · path length, capped
  double linear_window_per_m = 0.03;
  double max_linear_window_m = 8.0;
  double graph_edge_cost_m = 0.5;          // per constraint hop, on top of its length
  double previous_linear_window_m = 0.5;   // for the preceding submaps
  double angular_window_base_rad = 0.1;
  double angular_window_per_m = 0.003;
  double max_angular_window_rad = 0.4;
  double previous_angular_window_rad = 0.1;
  // Scores are mean probabilities over all points, so submaps that only partly overlap score
  // low even when aligned: the search keeps poses above min_score, then a verification on the
  // points that fall on known cells of the candidate (the overlap) requires them to be on
  // obstacles (mean probability) and to be a large enough share of the points.
  double min_score = 0.3;                  // loop closures
  double min_score_previous = 0.3;         // preceding submaps
  double min_overlap_mean = 0.55;          // mean probability of the points on known cells
  double min_overlap_fraction = 0.3;       // share of the points on known cells
  int max_near_candidates = 4;             // candidates already close over the graph
  double near_graph_path_m = 15.0;         // "close": shortest constraint path below this
  // --- Covariance of a match (Σ = inflation · σ² H⁻¹, clamped).
  double covariance_inflation = 50.0;
  double min_sigma_translation_m = 0.01;
  double min_sigma_rotation_rad = 0.002;
  double ceres_translation_weight = 10.0;
  double ceres_rotation_weight = 40.0;
  // --- Cache of candidate grids with their search stacks.
  int cache_capacity = 32;
  // ... and at most this much memory (grids + search stacks; an outdoor submap with 40 m beams
  // takes ~20 MB), so many robots or large submaps cannot exhaust the server.
  double cache_max_mb = 512;
  // --- Global search (see above).
  // Runs for new submaps whose index is a multiple of this (0 = off) and at least
  // global_support. Its cost is at most global_max_candidates bounded matches per run (and the
  // small support matches of the best one).
  int global_search_every = 5;
  int global_preselect = 50;          // candidates by ring-key distance, compared in full
  int global_alignments_per_candidate = 2;  // rotation peaks kept per candidate (≥ 60° apart)
  int global_max_candidates = 3;      // best alignments (by similarity) verified per run
  double global_min_similarity = 0.5; // descriptor similarity in [0, 1]
  double global_linear_window_m = 3.0;      // branch-and-bound window around the guess
  double global_angular_window_rad = 0.35;
  // Stricter than min_score / min_overlap_mean for the best alignment: a global match has no
  // support from the estimate.
  double global_min_score = 0.5;
  double global_min_overlap_mean = 0.6;
  // Two hypotheses agree when the poses of the new submap they imply (candidate's estimate ×
  // match) are this close.
  double global_consistency_m = 1.0;
  double global_consistency_rad = 0.1;
  double global_ambiguity_margin = 0.05;    // in score
  int global_support = 2;             // preceding submaps that must confirm the best alignment
  // Joining robots: while other robots' submaps are in other components (unrelated frames), the
  // global search runs against them for every join_search_every-th new submap (0 = never: robots
  // stay apart), with the same verification; a join needs a consistent pair of such matches.
  int join_search_every = 1;
  // A join search verifies its alignments with the ordinary min_score and no overlap thresholds,
  // and then decides on the neighbourhood, not the pair (map_agreement.h; measured by
  // bench/place_recognition_bench on intel, aces and fr079 cut in halves, README): the new
  // submap and its join_neighbourhood_preceding preceding submaps (as many as there are: the
  // search runs from index global_support on; placed by the chain) against
  // the other component's submaps whose centre lies within join_neighbourhood_radius_m of where
  // the alignment puts the new submap (at most join_neighbourhood_max_submaps, nearest first).
  // An alignment passes (JoinAlignmentPasses) when its pair scores at least join_min_score and
  // its neighbourhood either lies on the other map almost without contradiction (at least
  // join_min_known_fraction of the points on cells the other map knows, at most
  // join_max_contradicted of those on cells it saw free, p < join_free_probability), or lies on
  // its walls sharply (known points' mean probability at least join_sharp_min_mean, at most
  // join_sharp_max_contradicted contradicted, at least join_sharp_min_known_fraction known): the
  // first catches true alignments in blurred maps (aces: mean 0.58 right or wrong, contradicted
  // 0.04 against 0.07 p50), the second true ones between visits that changed (people, doors:
  // 5-10 % contradicted on intel's first 2 000 scans) in sharp maps, where no wrong alignment
  // measured reached a mean of 0.68 (p90 0.56-0.64). The best passing one
  // (by score) is proposed, with the passing ones consistent with it, unless a passing one
  // contradicts it (ambiguous). (The pair thresholds global_min_score / global_min_overlap_mean
  // and the support check stay for the global search within a component.) The join itself still
  // needs a consistent partner (backend/data_association.h).
  int join_neighbourhood_preceding = 8;
  double join_neighbourhood_radius_m = 15.0;
  int join_neighbourhood_max_submaps = 10;
  double join_min_score = 0.35;
  double join_min_known_fraction = 0.5;
  double join_max_contradicted = 0.03;
  double join_sharp_min_mean = 0.7;
  double join_sharp_max_contradicted = 0.1;
  double join_sharp_min_known_fraction = 0.3;
  // The other map's cells are dilated by this many cells for that check (DilateCells).
  int join_tolerance_cells = 0;
  // A known cell below this probability is free (a point on it contradicts the alignment).
  double join_free_probability = 0.35;
  // Decoded cells of the other components' submaps for that check (bounded).
  double join_cells_cache_mb = 64;
  // Descriptor shape (submap_descriptor.h).
  int descriptor_num_rings = 10;
  int descriptor_num_sectors = 60;
  double descriptor_max_radius_m = 12.0;
};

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
