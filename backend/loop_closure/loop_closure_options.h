// The options of the server's loop-closure search (loop_closure_finder.h), one struct per concern
// as they nest in config/server.json's "loop_closure" object (Cartographer-style:
// loop_closure.global.min_score). Each struct has Validate() (its table's ranges and its
// cross-field checks, loop_closure_options.cc) and a table that drives loading, saving and
// docs/configuration.md.
// Thread-safety: plain value types.
#pragma once

#include <cstdint>

#include "absl/status/status.h"
#include "backend/loop_closure/submap_descriptor.h"

namespace adit::core {
template <typename T>
class OptionTable;
}  // namespace adit::core

namespace adit::backend {

// Which older submaps a new one is matched against.
struct LoopClosureCandidateOptions {
  int always_match_previous = 3;           // the n preceding submaps of the same robot
  double search_radius_base_m = 4.0;       // distance bound = base + per_m · path length
  double search_radius_per_m = 0.1;
  double max_search_radius_m = 15.0;
  double inter_robot_search_radius_m = 15.0;
  int max_candidates = 10;                 // besides the previous ones, nearest first
  int max_near_candidates = 4;             // candidates already close over the graph
  double near_graph_path_m = 15.0;         // "close": shortest constraint path below this

  absl::Status Validate() const;
};

// One match: the new submap's points (adaptively thinned for the correlative search,
// voxel-filtered for the refinement), the branch-and-bound search and the Ceres refinement.
struct LoopClosureMatchOptions {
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
  double ceres_translation_weight = 10.0;
  double ceres_rotation_weight = 40.0;

  absl::Status Validate() const;
};

// The local search's windows: base + per_m · uncertain path length, capped.
struct LoopClosureWindowOptions {
  double linear_base_m = 1.0;
  double linear_per_m = 0.03;
  double max_linear_m = 8.0;
  double graph_edge_cost_m = 0.5;          // per constraint hop, on top of its length
  double previous_linear_m = 0.5;          // for the preceding submaps
  double angular_base_rad = 0.1;
  double angular_per_m = 0.003;
  double max_angular_rad = 0.4;
  double previous_angular_rad = 0.1;

  absl::Status Validate() const;
};

// Scores are mean probabilities over all points, so submaps that only partly overlap score
// low even when aligned: the search keeps poses above min_score, then a verification on the
// points that fall on known cells of the candidate (the overlap) requires them to be on
// obstacles (mean probability) and to be a large enough share of the points.
struct LoopClosureVerificationOptions {
  double min_score = 0.3;                  // loop closures
  double min_score_previous = 0.3;         // preceding submaps
  double min_overlap_mean = 0.55;          // mean probability of the points on known cells
  double min_overlap_fraction = 0.3;       // share of the points on known cells

  absl::Status Validate() const;
};

// Covariance of a match (Σ = inflation · σ² H⁻¹, clamped).
struct LoopClosureCovarianceOptions {
  double inflation = 50.0;
  double min_sigma_translation_m = 0.01;
  double min_sigma_rotation_rad = 0.002;

  absl::Status Validate() const;
};

// Cache of candidate grids with their search stacks.
struct LoopClosureCacheOptions {
  int capacity = 32;
  // ... and at most this much memory (grids + search stacks; an outdoor submap with 40 m beams
  // takes ~20 MB), so many robots or large submaps cannot exhaust the server.
  double max_mb = 512;

  absl::Status Validate() const;
};

// The global search (loop_closure_finder.h). Runs for new submaps whose index is a multiple of
// `every` (0 = off) and at least `support`. Its cost is at most max_candidates bounded matches
// per run (and the small support matches of the best one). preselect, alignments_per_candidate
// and max_candidates must be >= 1 when the global or the join search runs (checked by
// LoopClosureOptions::Validate).
struct GlobalSearchOptions {
  int every = 5;
  int preselect = 50;                  // candidates by ring-key distance, compared in full
  int alignments_per_candidate = 2;    // rotation peaks kept per candidate (≥ 60° apart)
  int max_candidates = 3;              // best alignments (by similarity) verified per run
  double min_similarity = 0.5;         // descriptor similarity in [0, 1]
  double linear_window_m = 3.0;        // branch-and-bound window around the guess
  double angular_window_rad = 0.35;
  // Stricter than verification.min_score / min_overlap_mean for the best alignment: a global
  // match has no support from the estimate.
  double min_score = 0.5;
  double min_overlap_mean = 0.6;
  // Two hypotheses agree when the poses of the new submap they imply (candidate's estimate ×
  // match) are this close.
  double consistency_m = 1.0;
  double consistency_rad = 0.1;
  double ambiguity_margin = 0.05;      // in score
  int support = 2;                     // preceding submaps that must confirm the best alignment

  absl::Status Validate() const;
};

// Joining robots: while other robots' submaps are in other components (unrelated frames), the
// global search runs against them for every `every`-th new submap (0 = never: robots stay
// apart), with the same verification; a join needs a consistent pair of such matches.
// A join search verifies its alignments with the ordinary verification.min_score and no overlap
// thresholds, and then decides on the neighbourhood, not the pair (map_agreement.h; measured by
// bench/place_recognition_bench on intel, aces and fr079 cut in halves, docs/results.md): the new
// submap and its neighbourhood_preceding preceding submaps (as many as there are: the search
// runs from index global.support on; placed by the chain) against the other component's
// submaps whose centre lies within neighbourhood_radius_m of where the alignment puts the new
// submap (at most neighbourhood_max_submaps, nearest first). An alignment passes
// (JoinAlignmentPasses) when its pair scores at least min_score and its neighbourhood either
// lies on the other map almost without contradiction (at least min_known_fraction of the points
// on cells the other map knows, at most max_contradicted of those on cells it saw free,
// p < free_probability), or lies on its walls sharply (known points' mean probability at least
// sharp_min_mean, at most sharp_max_contradicted contradicted, at least sharp_min_known_fraction
// known): the first catches true alignments in blurred maps (aces: mean 0.58 right or wrong,
// contradicted 0.04 against 0.07 p50), the second true ones between visits that changed (people,
// doors: 5-10 % contradicted on intel's first 2 000 scans) in sharp maps, where no wrong
// alignment measured reached a mean of 0.68 (p90 0.56-0.64). The best passing one (by score) is
// proposed, with the passing ones consistent with it, unless a passing one contradicts it
// (ambiguous). (The pair thresholds global.min_score / global.min_overlap_mean and the support
// check stay for the global search within a component.)
// Corroboration (join_evidence.h; issue 28: one neighbourhood agreement joined robots rotated by
// 93° on a building the rule was not tuned on): such a proposal is not proposed at once but kept
// pending (at most max_pending per pair of components, the oldest dropped) until a maximum clique
// of pairwise-consistent pending matches (PCM: their cycle through both components' chains
// within consistency_chi2, a chain over d metres with the covariance of a random walk,
// chain_trans_var_m2_per_m · d and chain_rot_var_deg2_per_m · d, at least chain_min_sigma_m and
// chain_min_sigma_deg) holds min_matches matches at distinct places (distinct_m apart on both
// sides) and constrains both directions (one match, or their sum, with a translational
// information ratio λ_min/λ_max of at least min_structure_ratio); then the whole clique is
// proposed, each match with its support. min_matches <= 1: proposed at once (the rule before).
// The join itself still needs a consistent partner (backend/data_association/data_association.h).
struct JoinSearchOptions {
  int every = 1;
  int neighbourhood_preceding = 8;
  double neighbourhood_radius_m = 15.0;
  int neighbourhood_max_submaps = 10;
  double min_score = 0.35;
  double min_known_fraction = 0.5;
  double max_contradicted = 0.03;
  double sharp_min_mean = 0.7;
  double sharp_max_contradicted = 0.1;
  double sharp_min_known_fraction = 0.3;
  // A known cell below this probability is free (a point on it contradicts the alignment).
  double free_probability = 0.35;
  // Decoded cells of the other components' submaps for that check (bounded).
  double cells_cache_mb = 64;
  // Corroboration (see above).
  int min_matches = 3;
  double distinct_m = 10.0;
  double consistency_chi2 = 11.34;  // χ²(3) at 99 %
  double chain_trans_var_m2_per_m = 0.01;
  double chain_rot_var_deg2_per_m = 0.04;
  double chain_min_sigma_m = 0.1;
  double chain_min_sigma_deg = 1.0;
  double min_structure_ratio = 0.1;
  int max_pending = 48;

  absl::Status Validate() const;
};

struct LoopClosureOptions {
  // --- Threads that run the matches of a call, the calling thread included (1 = serial, no
  // thread started). Proposals and counters do not depend on it. Default 2 rather than the
  // machine's core count: the server's target machine has two cores, on which the graph thread
  // is the one that falls behind; a fixed value keeps config/server.json equal to the built-in
  // defaults and the timings comparable across machines. A local search has at most
  // candidates.always_match_previous + candidates.max_candidates (13) matches and a global one
  // global.max_candidates (3), so more than a few threads gain little. On intel with both cores
  // idle, 2 threads cut the search from 11 s to 7 s and the per-update p50 / p95 from 44 / 95
  // to 30 / 64 ms (docs/results.md).
  int matcher_threads = 2;
  LoopClosureCandidateOptions candidates;
  LoopClosureMatchOptions matching;
  LoopClosureWindowOptions windows;
  LoopClosureVerificationOptions verification;
  LoopClosureCovarianceOptions covariance;
  LoopClosureCacheOptions cache;
  GlobalSearchOptions global;
  JoinSearchOptions join;
  SubmapDescriptorOptions descriptor;  // the place descriptor of the global and join searches

  // InvalidArgument naming the first bad field by its path ("join.min_score: ...").
  absl::Status Validate() const;
};

// The tables of the keys, units, ranges and explanations (core/options_table.h).
const core::OptionTable<LoopClosureOptions>& LoopClosureOptionsTable();

}  // namespace adit::backend
