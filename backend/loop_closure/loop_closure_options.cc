// The loop-closure options' tables (keys, units, ranges, explanations) and Validate().
// Thread-safety: the tables are function-local statics, immutable once built.
#include "backend/loop_closure/loop_closure_options.h"

#include "core/options_table.h"

namespace adit::backend {

using core::Above, core::AtLeast, core::Closed, core::Nested, core::Number, core::OpenClosed;

namespace {

const core::OptionTable<LoopClosureCandidateOptions>& LoopClosureCandidateOptionsTable() {
  using O = LoopClosureCandidateOptions;
  static const core::OptionTable<O> table = {
      Number("always_match_previous", &O::always_match_previous, "", AtLeast(0),
             "the n preceding submaps of the same robot are always matched"),
      Number("search_radius_base_m", &O::search_radius_base_m, "m", AtLeast(0),
             "candidate distance bound: base"),
      Number("search_radius_per_m", &O::search_radius_per_m, "m/m", AtLeast(0),
             "... plus this per metre of path since the candidate"),
      Number("max_search_radius_m", &O::max_search_radius_m, "m", AtLeast(0), "... capped at this"),
      Number("inter_robot_search_radius_m", &O::inter_robot_search_radius_m, "m", AtLeast(0),
             "distance bound of other robots' submaps"),
      Number("max_candidates", &O::max_candidates, "", AtLeast(0),
             "candidates besides the preceding ones, nearest first"),
      Number("max_near_candidates", &O::max_near_candidates, "", AtLeast(0),
             "candidates already close over the graph"),
      Number("near_graph_path_m", &O::near_graph_path_m, "m", AtLeast(0),
             "close: shortest constraint path below this"),
  };
  return table;
}

const core::OptionTable<LoopClosureMatchOptions>& LoopClosureMatchOptionsTable() {
  using O = LoopClosureMatchOptions;
  static const core::OptionTable<O> table = {
      Number("search_points_max_length_m", &O::search_points_max_length_m, "m", Above(0),
             "largest voxel of the adaptive filter of the searched points"),
      Number("search_points_min_num", &O::search_points_min_num, "", AtLeast(0),
             "points that filter keeps at least"),
      Number("refine_points_voxel_m", &O::refine_points_voxel_m, "m", Above(0),
             "voxel filter of the refined points"),
      Number("angular_step_rad", &O::angular_step_rad, "rad", Above(0),
             "angular step of the correlative search"),
      Number("guess_penalty", &O::guess_penalty, "", AtLeast(0),
             "score penalty factor · (offset / window)² toward the estimate's guess"),
      Number("branch_and_bound_depth", &O::branch_and_bound_depth, "", Closed(1, 12),
             "levels of the branch-and-bound search"),
      Number("max_search_evaluated", &O::max_search_evaluated, "", AtLeast(0),
             "work bound of one match (scored candidates); a search reaching it proposes nothing"),
      Number("ceres_translation_weight", &O::ceres_translation_weight, "", AtLeast(0),
             "translation prior weight of the refinement"),
      Number("ceres_rotation_weight", &O::ceres_rotation_weight, "", AtLeast(0),
             "rotation prior weight of the refinement"),
  };
  return table;
}

const core::OptionTable<LoopClosureWindowOptions>& LoopClosureWindowOptionsTable() {
  using O = LoopClosureWindowOptions;
  static const core::OptionTable<O> table = {
      Number("linear_base_m", &O::linear_base_m, "m", AtLeast(0), "linear window: base"),
      Number("linear_per_m", &O::linear_per_m, "m/m", AtLeast(0),
             "... plus this per metre of uncertain path"),
      Number("max_linear_m", &O::max_linear_m, "m", AtLeast(0), "... capped at this"),
      Number("graph_edge_cost_m", &O::graph_edge_cost_m, "m", AtLeast(0),
             "path length added per constraint hop"),
      Number("previous_linear_m", &O::previous_linear_m, "m", AtLeast(0),
             "linear window of the preceding submaps"),
      Number("angular_base_rad", &O::angular_base_rad, "rad", AtLeast(0), "angular window: base"),
      Number("angular_per_m", &O::angular_per_m, "rad/m", AtLeast(0),
             "... plus this per metre of uncertain path"),
      Number("max_angular_rad", &O::max_angular_rad, "rad", AtLeast(0), "... capped at this"),
      Number("previous_angular_rad", &O::previous_angular_rad, "rad", AtLeast(0),
             "angular window of the preceding submaps"),
  };
  return table;
}

const core::OptionTable<LoopClosureVerificationOptions>& LoopClosureVerificationOptionsTable() {
  using O = LoopClosureVerificationOptions;
  static const core::OptionTable<O> table = {
      Number("min_score", &O::min_score, "", Closed(0, 1),
             "least score of a loop closure (mean probability)"),
      Number("min_score_previous", &O::min_score_previous, "", Closed(0, 1),
             "least score of a preceding submap's match"),
      Number("min_overlap_mean", &O::min_overlap_mean, "", Closed(0, 1),
             "least mean probability of the points on known cells"),
      Number("min_overlap_fraction", &O::min_overlap_fraction, "", Closed(0, 1),
             "least share of the points on known cells"),
  };
  return table;
}

const core::OptionTable<LoopClosureCovarianceOptions>& LoopClosureCovarianceOptionsTable() {
  using O = LoopClosureCovarianceOptions;
  static const core::OptionTable<O> table = {
      Number("inflation", &O::inflation, "", Above(0), "a match's Σ = inflation · σ² H⁻¹"),
      Number("min_sigma_translation_m", &O::min_sigma_translation_m, "m", Above(0),
             "Σ clamped to at least this translation σ"),
      Number("min_sigma_rotation_rad", &O::min_sigma_rotation_rad, "rad", Above(0),
             "... and this rotation σ"),
  };
  return table;
}

const core::OptionTable<LoopClosureCacheOptions>& LoopClosureCacheOptionsTable() {
  using O = LoopClosureCacheOptions;
  static const core::OptionTable<O> table = {
      Number("capacity", &O::capacity, "", AtLeast(1),
             "candidate grids (with their search stacks) kept"),
      Number("max_mb", &O::max_mb, "MB", Above(0), "... and at most this much memory"),
  };
  return table;
}

const core::OptionTable<GlobalSearchOptions>& GlobalSearchOptionsTable() {
  using O = GlobalSearchOptions;
  static const core::OptionTable<O> table = {
      Number("every", &O::every, "", AtLeast(0),
             "the global search runs for every n-th new submap (0 = off)"),
      Number("preselect", &O::preselect, "", AtLeast(0),
             "candidates by ring-key distance compared in full (>= 1 when a global or join search "
             "runs)"),
      Number("alignments_per_candidate", &O::alignments_per_candidate, "", AtLeast(0),
             "rotation peaks kept per candidate (>= 1 when a search runs)"),
      Number("max_candidates", &O::max_candidates, "", AtLeast(0),
             "best alignments verified per run (>= 1 when a search runs)"),
      Number("min_similarity", &O::min_similarity, "", Closed(0, 1), "least descriptor similarity"),
      Number("linear_window_m", &O::linear_window_m, "m", Above(0),
             "branch-and-bound linear window around the descriptor's guess"),
      Number("angular_window_rad", &O::angular_window_rad, "rad", OpenClosed(0, 3.15),
             "... and angular window"),
      Number("min_score", &O::min_score, "", Closed(0, 1), "least score of the best alignment"),
      Number("min_overlap_mean", &O::min_overlap_mean, "", Closed(0, 1),
             "least overlap mean of the best alignment"),
      Number("consistency_m", &O::consistency_m, "m", AtLeast(0),
             "two hypotheses agree when the new submap's poses are this close"),
      Number("consistency_rad", &O::consistency_rad, "rad", AtLeast(0), "... in rotation"),
      Number("ambiguity_margin", &O::ambiguity_margin, "", AtLeast(0),
             "no contradicting alignment may score within this of the best"),
      Number("support", &O::support, "", AtLeast(0),
             "preceding submaps that must confirm the best alignment"),
  };
  return table;
}

const core::OptionTable<JoinSearchOptions>& JoinSearchOptionsTable() {
  using O = JoinSearchOptions;
  static const core::OptionTable<O> table = {
      Number("every", &O::every, "", AtLeast(0),
             "the join search runs for every n-th new submap (0 = robots stay apart)"),
      Number("neighbourhood_preceding", &O::neighbourhood_preceding, "", AtLeast(0),
             "preceding submaps of the new one in the neighbourhood check"),
      Number("neighbourhood_radius_m", &O::neighbourhood_radius_m, "m", Above(0),
             "the other component's submaps within this of the aligned new submap"),
      Number("neighbourhood_max_submaps", &O::neighbourhood_max_submaps, "", AtLeast(1),
             "... at most this many, nearest first"),
      Number("min_score", &O::min_score, "", Closed(0, 1),
             "least score of a join alignment's pair"),
      Number("min_known_fraction", &O::min_known_fraction, "", Closed(0, 1),
             "clean: least share of the points on cells the other map knows"),
      Number("max_contradicted", &O::max_contradicted, "", Closed(0, 1),
             "clean: largest share of those on cells it saw free"),
      Number("sharp_min_mean", &O::sharp_min_mean, "", Closed(0, 1),
             "sharp: least mean probability of the known points"),
      Number("sharp_max_contradicted", &O::sharp_max_contradicted, "", Closed(0, 1),
             "sharp: largest contradicted share"),
      Number("sharp_min_known_fraction", &O::sharp_min_known_fraction, "", Closed(0, 1),
             "sharp: least known share"),
      Number("free_probability", &O::free_probability, "", OpenClosed(0, 1),
             "a known cell below this probability is free"),
      Number("cells_cache_mb", &O::cells_cache_mb, "MB", AtLeast(0),
             "decoded cells of other components' submaps kept for that check"),
      Number("min_matches", &O::min_matches, "", AtLeast(0),
             "pairwise-consistent matches at distinct places a join needs (<= 1: one)"),
      Number("distinct_m", &O::distinct_m, "m", AtLeast(0),
             "distinct places: this far apart on both sides (along a robot's path)"),
      Number("consistency_chi2", &O::consistency_chi2, "", Above(0),
             "gate of two matches' cycle through both chains (3 dof)"),
      Number("chain_trans_var_m2_per_m", &O::chain_trans_var_m2_per_m, "m^2/m", AtLeast(0),
             "chain covariance: translation variance per metre of path"),
      Number("chain_rot_var_deg2_per_m", &O::chain_rot_var_deg2_per_m, "deg^2/m", AtLeast(0),
             "chain covariance: heading variance per metre of path"),
      Number("chain_min_sigma_m", &O::chain_min_sigma_m, "m", Above(0),
             "chain covariance: least translation sigma"),
      Number("chain_min_sigma_deg", &O::chain_min_sigma_deg, "deg", Above(0),
             "chain covariance: least heading sigma"),
      Number("min_structure_ratio", &O::min_structure_ratio, "", Closed(0, 1),
             "least lambda_min/lambda_max of a match's (or the group's) translation information"),
      Number("max_pending", &O::max_pending, "", AtLeast(1),
             "pending matches kept per pair of components (oldest dropped)"),
  };
  return table;
}

}  // namespace

absl::Status LoopClosureCandidateOptions::Validate() const {
  return core::ValidateOptions(*this, LoopClosureCandidateOptionsTable());
}
absl::Status LoopClosureMatchOptions::Validate() const {
  return core::ValidateOptions(*this, LoopClosureMatchOptionsTable());
}
absl::Status LoopClosureWindowOptions::Validate() const {
  return core::ValidateOptions(*this, LoopClosureWindowOptionsTable());
}
absl::Status LoopClosureVerificationOptions::Validate() const {
  return core::ValidateOptions(*this, LoopClosureVerificationOptionsTable());
}
absl::Status LoopClosureCovarianceOptions::Validate() const {
  return core::ValidateOptions(*this, LoopClosureCovarianceOptionsTable());
}
absl::Status LoopClosureCacheOptions::Validate() const {
  return core::ValidateOptions(*this, LoopClosureCacheOptionsTable());
}
absl::Status GlobalSearchOptions::Validate() const {
  return core::ValidateOptions(*this, GlobalSearchOptionsTable());
}
absl::Status JoinSearchOptions::Validate() const {
  return core::ValidateOptions(*this, JoinSearchOptionsTable());
}

const core::OptionTable<LoopClosureOptions>& LoopClosureOptionsTable() {
  using O = LoopClosureOptions;
  static const core::OptionTable<O> table = {
      Number("matcher_threads", &O::matcher_threads, "", Closed(1, 64),
             "threads that run the matches of a call, the caller included (results do not depend "
             "on it)"),
      Nested("candidates", &O::candidates, &LoopClosureCandidateOptionsTable),
      Nested("matching", &O::matching, &LoopClosureMatchOptionsTable),
      Nested("windows", &O::windows, &LoopClosureWindowOptionsTable),
      Nested("verification", &O::verification, &LoopClosureVerificationOptionsTable),
      Nested("covariance", &O::covariance, &LoopClosureCovarianceOptionsTable),
      Nested("cache", &O::cache, &LoopClosureCacheOptionsTable),
      Nested("global", &O::global, &GlobalSearchOptionsTable),
      Nested("join", &O::join, &JoinSearchOptionsTable),
      Nested("descriptor", &O::descriptor, &SubmapDescriptorOptionsTable),
  };
  return table;
}

absl::Status LoopClosureOptions::Validate() const {
  if (absl::Status s = core::ValidateOptions(*this, LoopClosureOptionsTable()); !s.ok()) return s;
  if (global.every > 0 || join.every > 0) {
    if (global.preselect < 1) return absl::InvalidArgumentError("global.preselect: must be >= 1");
    if (global.alignments_per_candidate < 1) {
      return absl::InvalidArgumentError("global.alignments_per_candidate: must be >= 1");
    }
    if (global.max_candidates < 1)
      return absl::InvalidArgumentError("global.max_candidates: must be >= 1");
  }
  return absl::OkStatus();
}

}  // namespace adit::backend
