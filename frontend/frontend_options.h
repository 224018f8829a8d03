// Every parameter of the robot-side front-end (LocalSlam) in one documented struct, with
// defaults that serve every CARMEN log of the Freiburg family (intel, aces, 180/360-beam
// lasers, mount offsets, ROBOTLASER1): per-log facts (beam count, field of view, max range,
// laser offset) come from each core::LaserScan, never from here. Loadable from a JSON file
// (config/frontend.json holds the defaults) whose keys are the field names below; unknown keys,
// wrong types and invalid values are errors naming the key.
// Thread-safety: plain value type; the loaders are reentrant.
#pragma once

#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace adit::core {
template <typename T>
class OptionTable;
}  // namespace adit::core

namespace adit::frontend {

struct FrontendOptions {
  // --- Range filter (laser frame). Readings at or above the scan's own max range (the sensor's
  // "no return" value) are never obstacles.
  double min_range_m = 0.05;
  double max_range_m = 40.0;            // returns farther than this are dropped
  double missing_data_ray_length_m = 0;  // > 0: no-return beams cleared as free space this far
  // A lone return (neither adjacent beam has a return) farther than the 99.9th percentile of
  // the log's ranges so far is dropped: a spurious long reading among no-returns. Decided from
  // the data of each log, not by a range limit.
  bool drop_lone_far_returns = true;
  // --- Point filters. Insertion uses the voxel filter, matching the adaptive one.
  double voxel_filter_size_m = 0.025;
  double adaptive_max_length_m = 0.5;
  int adaptive_min_num_points = 200;
  double adaptive_max_range_m = 40.0;
  // --- Motion filter: a scan is inserted into the submaps when it moved at least this much
  // since the last inserted scan (every scan still gets a pose).
  double motion_filter_distance_m = 0.05;
  double motion_filter_angle_rad = 0.0087;  // 0.5°
  double motion_filter_time_s = 5.0;
  // --- Submaps (two overlapping active submaps, Hess et al. 2016): a submap is finished after
  // `submap_insertions` inserted scans or `submap_travel_m` of travel; a new one starts when the
  // newest has half of either.
  double resolution_m = 0.05;
  int submap_insertions = 90;
  double submap_travel_m = 5.0;
  double hit_probability = 0.55;
  double miss_probability = 0.49;
  double submap_points_voxel_m = 0.05;  // the finished submap's points are thinned to this
  // --- Real-time correlative search around the odometry prediction (branch and bound).
  bool use_correlative_search = true;
  double correlative_linear_window_m = 0.3;
  double correlative_angular_window_rad = 0.35;  // 20°
  double correlative_angular_step_rad = 0.006;  // 0.34°; the refinement resolves finer
  int correlative_depth = 4;
  // Score penalty (probability units per m² / rad²) for offsets from the prediction.
  double correlative_translation_penalty = 0.2;
  double correlative_rotation_penalty = 0.2;
  double correlative_min_score = 0.15;
  int correlative_rebuild_insertions = 8;  // refresh the search grids every n insertions
  // --- Ceres refinement against the bicubic-interpolated submap, with weak priors toward the
  // correlative result (the prediction when the search is off or found nothing).
  bool prior_to_prediction = true;  // translation prior toward the odometry prediction
  double ceres_occupied_space_weight = 1.0;
  double ceres_translation_weight = 3.0;
  double ceres_rotation_weight = 5.0;
  // While the matched submap has fewer than `startup_insertions` scans (the very start of a
  // run: a one-scan grid is too sparse to tell a 10 cm move from none), the translation prior
  // weight is multiplied by `startup_translation_weight_factor`.
  int startup_insertions = 5;
  double startup_translation_weight_factor = 10.0;
  int ceres_max_iterations = 20;
  // --- Sequential constraint between consecutive submaps: σ = base + per_m · travel between
  // their origins (added to the covariance of the match that placed the new origin).
  double sequential_sigma_translation_m = 0.02;
  double sequential_sigma_translation_per_m = 0.01;
  double sequential_sigma_rotation_rad = 0.005;
  double sequential_sigma_rotation_per_m = 0.002;
  // Match covariance model (see core/matching/ceres_scan_matcher.h).
  double match_covariance_inflation = 10.0;
  // --- Every match checked against the odometry increment (the laser pose delta since the
  // previous scan). Odometry uncertainty of an increment of d metres and a radians:
  //   σ_t = odometry_sigma_translation_m + _per_m · d + _per_rad · |a|
  //   σ_θ = odometry_sigma_rotation_rad + _per_rad · |a| + _per_m · d
  // A match whose offset from the prediction has a squared Mahalanobis distance (under the sum
  // of both covariances) above match_gate_chi2 disagrees with the odometry. Then two more
  // searches run: one from the constant-velocity prediction of the matched poses (the odometry
  // can be the one that is wrong), one confined to the odometry's 3σ window. The better
  // unconstrained match is kept only when its score beats the odometry-consistent one by
  // match_override_margin (mean probability); otherwise the consistent match is kept, or the
  // odometry pose with the odometry covariance when no match in that window agrees.
  // match_gate_chi2 = 0 turns the check off.
  double odometry_sigma_translation_m = 0.02;
  double odometry_sigma_translation_per_m = 0.1;
  double odometry_sigma_translation_per_rad = 0.05;
  double odometry_sigma_rotation_rad = 0.0175;  // 1°
  double odometry_sigma_rotation_per_rad = 0.1;
  double odometry_sigma_rotation_per_m = 0.05;
  double match_gate_chi2 = 16.27;  // 3 degrees of freedom, 99.9 %
  double match_override_margin = 0.02;

  // InvalidArgument naming the first bad field.
  absl::Status Validate() const;
};

// The table of the keys, units, ranges and explanations (core/options_table.h).
const core::OptionTable<FrontendOptions>& FrontendOptionsTable();

// From a JSON object (missing keys keep their defaults). `source` names the input in errors.
absl::StatusOr<FrontendOptions> FrontendOptionsFromJson(const std::string& json_text,
                                                        const std::string& source = "config");
absl::StatusOr<FrontendOptions> LoadFrontendOptions(const std::string& path);
// All fields as a JSON object (2-space indented); FrontendOptionsFromJson reads it back.
std::string FrontendOptionsToJson(const FrontendOptions& options);

}  // namespace adit::frontend
