// LoopClosureOptions' table (keys, units, ranges, explanations) and Validate().
// Thread-safety: the table is a function-local static, immutable once built.
#include "backend/loop_closure/loop_closure_finder.h"
#include "core/options_table.h"

namespace adit::backend {

const core::OptionTable<LoopClosureOptions>& LoopClosureOptionsTable() {
  using O = LoopClosureOptions;
  using core::Above, core::AtLeast, core::Closed, core::Number, core::OpenClosed;
  static const core::OptionTable<O> table = {
      Number("matcher_threads", &O::matcher_threads, "", Closed(1, 64), "threads that run the matches of a call, the caller included (results do not depend on it)"),
      Number("always_match_previous", &O::always_match_previous, "", AtLeast(0), "the n preceding submaps of the same robot are always matched"),
      Number("search_radius_base_m", &O::search_radius_base_m, "m", AtLeast(0), "candidate distance bound: base"),
      Number("search_radius_per_m", &O::search_radius_per_m, "m/m", AtLeast(0), "... plus this per metre of path since the candidate"),
      Number("max_search_radius_m", &O::max_search_radius_m, "m", AtLeast(0), "... capped at this"),
      Number("inter_robot_search_radius_m", &O::inter_robot_search_radius_m, "m", AtLeast(0), "distance bound of other robots' submaps"),
      Number("max_candidates", &O::max_candidates, "", AtLeast(0), "candidates besides the preceding ones, nearest first"),
      Number("search_points_max_length_m", &O::search_points_max_length_m, "m", Above(0), "largest voxel of the adaptive filter of the searched points"),
      Number("search_points_min_num", &O::search_points_min_num, "", AtLeast(0), "points that filter keeps at least"),
      Number("refine_points_voxel_m", &O::refine_points_voxel_m, "m", Above(0), "voxel filter of the refined points"),
      Number("angular_step_rad", &O::angular_step_rad, "rad", Above(0), "angular step of the correlative search"),
      Number("guess_penalty", &O::guess_penalty, "", AtLeast(0), "score penalty factor · (offset / window)² toward the estimate's guess"),
      Number("branch_and_bound_depth", &O::branch_and_bound_depth, "", Closed(1, 12), "levels of the branch-and-bound search"),
      Number("max_search_evaluated", &O::max_search_evaluated, "", AtLeast(0), "work bound of one match (scored candidates); a search reaching it proposes nothing"),
      Number("linear_window_base_m", &O::linear_window_base_m, "m", AtLeast(0), "linear window: base"),
      Number("linear_window_per_m", &O::linear_window_per_m, "m/m", AtLeast(0), "... plus this per metre of uncertain path"),
      Number("max_linear_window_m", &O::max_linear_window_m, "m", AtLeast(0), "... capped at this"),
      Number("graph_edge_cost_m", &O::graph_edge_cost_m, "m", AtLeast(0), "path length added per constraint hop"),
      Number("previous_linear_window_m", &O::previous_linear_window_m, "m", AtLeast(0), "linear window of the preceding submaps"),
      Number("angular_window_base_rad", &O::angular_window_base_rad, "rad", AtLeast(0), "angular window: base"),
      Number("angular_window_per_m", &O::angular_window_per_m, "rad/m", AtLeast(0), "... plus this per metre of uncertain path"),
      Number("max_angular_window_rad", &O::max_angular_window_rad, "rad", AtLeast(0), "... capped at this"),
      Number("previous_angular_window_rad", &O::previous_angular_window_rad, "rad", AtLeast(0), "angular window of the preceding submaps"),
      Number("min_score", &O::min_score, "", Closed(0, 1), "least score of a loop closure (mean probability)"),
      Number("min_score_previous", &O::min_score_previous, "", Closed(0, 1), "least score of a preceding submap's match"),
      Number("min_overlap_mean", &O::min_overlap_mean, "", Closed(0, 1), "least mean probability of the points on known cells"),
      Number("min_overlap_fraction", &O::min_overlap_fraction, "", Closed(0, 1), "least share of the points on known cells"),
      Number("max_near_candidates", &O::max_near_candidates, "", AtLeast(0), "candidates already close over the graph"),
      Number("near_graph_path_m", &O::near_graph_path_m, "m", AtLeast(0), "close: shortest constraint path below this"),
      Number("covariance_inflation", &O::covariance_inflation, "", Above(0), "a match's Σ = inflation · σ² H⁻¹"),
      Number("min_sigma_translation_m", &O::min_sigma_translation_m, "m", Above(0), "Σ clamped to at least this translation σ"),
      Number("min_sigma_rotation_rad", &O::min_sigma_rotation_rad, "rad", Above(0), "... and this rotation σ"),
      Number("ceres_translation_weight", &O::ceres_translation_weight, "", AtLeast(0), "translation prior weight of the refinement"),
      Number("ceres_rotation_weight", &O::ceres_rotation_weight, "", AtLeast(0), "rotation prior weight of the refinement"),
      Number("cache_capacity", &O::cache_capacity, "", AtLeast(1), "candidate grids (with their search stacks) kept"),
      Number("cache_max_mb", &O::cache_max_mb, "MB", Above(0), "... and at most this much memory"),
      Number("global_search_every", &O::global_search_every, "", AtLeast(0), "the global search runs for every n-th new submap (0 = off)"),
      Number("join_search_every", &O::join_search_every, "", AtLeast(0), "the join search runs for every n-th new submap (0 = robots stay apart)"),
      Number("join_neighbourhood_preceding", &O::join_neighbourhood_preceding, "", AtLeast(0), "preceding submaps of the new one in the neighbourhood check"),
      Number("join_neighbourhood_radius_m", &O::join_neighbourhood_radius_m, "m", Above(0), "the other component's submaps within this of the aligned new submap"),
      Number("join_neighbourhood_max_submaps", &O::join_neighbourhood_max_submaps, "", AtLeast(1), "... at most this many, nearest first"),
      Number("join_min_score", &O::join_min_score, "", Closed(0, 1), "least score of a join alignment's pair"),
      Number("join_min_known_fraction", &O::join_min_known_fraction, "", Closed(0, 1), "clean: least share of the points on cells the other map knows"),
      Number("join_max_contradicted", &O::join_max_contradicted, "", Closed(0, 1), "clean: largest share of those on cells it saw free"),
      Number("join_sharp_min_mean", &O::join_sharp_min_mean, "", Closed(0, 1), "sharp: least mean probability of the known points"),
      Number("join_sharp_max_contradicted", &O::join_sharp_max_contradicted, "", Closed(0, 1), "sharp: largest contradicted share"),
      Number("join_sharp_min_known_fraction", &O::join_sharp_min_known_fraction, "", Closed(0, 1), "sharp: least known share"),
      Number("join_tolerance_cells", &O::join_tolerance_cells, "cells", Closed(0, 20), "the other map's cells are dilated by this for that check"),
      Number("join_free_probability", &O::join_free_probability, "", OpenClosed(0, 1), "a known cell below this probability is free"),
      Number("join_cells_cache_mb", &O::join_cells_cache_mb, "MB", AtLeast(0), "decoded cells of other components' submaps kept for that check"),
      Number("global_preselect", &O::global_preselect, "", AtLeast(0), "candidates by ring-key distance compared in full (>= 1 when a global or join search runs)"),
      Number("global_alignments_per_candidate", &O::global_alignments_per_candidate, "", AtLeast(0), "rotation peaks kept per candidate (>= 1 when a search runs)"),
      Number("global_max_candidates", &O::global_max_candidates, "", AtLeast(0), "best alignments verified per run (>= 1 when a search runs)"),
      Number("global_min_similarity", &O::global_min_similarity, "", Closed(0, 1), "least descriptor similarity"),
      Number("global_linear_window_m", &O::global_linear_window_m, "m", Above(0), "branch-and-bound linear window around the descriptor's guess"),
      Number("global_angular_window_rad", &O::global_angular_window_rad, "rad", OpenClosed(0, 3.15), "... and angular window"),
      Number("global_min_score", &O::global_min_score, "", Closed(0, 1), "least score of the best alignment"),
      Number("global_min_overlap_mean", &O::global_min_overlap_mean, "", Closed(0, 1), "least overlap mean of the best alignment"),
      Number("global_consistency_m", &O::global_consistency_m, "m", AtLeast(0), "two hypotheses agree when the new submap's poses are this close"),
      Number("global_consistency_rad", &O::global_consistency_rad, "rad", AtLeast(0), "... in rotation"),
      Number("global_ambiguity_margin", &O::global_ambiguity_margin, "", AtLeast(0), "no contradicting alignment may score within this of the best"),
      Number("global_support", &O::global_support, "", AtLeast(0), "preceding submaps that must confirm the best alignment"),
      Number("descriptor_num_rings", &O::descriptor_num_rings, "", Closed(1, 255), "rings of the place descriptor"),
      Number("descriptor_num_sectors", &O::descriptor_num_sectors, "", Closed(6, 720), "sectors of the place descriptor"),
      Number("descriptor_max_radius_m", &O::descriptor_max_radius_m, "m", Above(0), "radius of the place descriptor"),
  };
  return table;
}

absl::Status LoopClosureOptions::Validate() const {
  if (absl::Status s = core::ValidateOptions(*this, LoopClosureOptionsTable()); !s.ok()) return s;
  if (global_search_every > 0 || join_search_every > 0) {
    if (global_preselect < 1) return absl::InvalidArgumentError("global_preselect: must be >= 1");
    if (global_alignments_per_candidate < 1) {
      return absl::InvalidArgumentError("global_alignments_per_candidate: must be >= 1");
    }
    if (global_max_candidates < 1) return absl::InvalidArgumentError("global_max_candidates: must be >= 1");
  }
  return absl::OkStatus();
}

}  // namespace adit::backend
