// Every parameter of the robot-side front-end (LocalSlam) in one documented struct, with
// defaults that serve every CARMEN log of the Freiburg family (intel, aces, 180/360-beam
// lasers, mount offsets, ROBOTLASER1): per-log facts (beam count, field of view, max range,
// laser offset) come from each core::LaserScan, never from here. Loadable from a JSON file
// (config/frontend.json holds the defaults) that nests like the structs below ("submaps":
// {"resolution_m": ...}); unknown keys, wrong types and invalid values are errors naming the key.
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

// Range filter (laser frame). Readings at or above the scan's own max range (the sensor's
// "no return" value) are never obstacles.
struct FrontendRangeFilterOptions {
  double min_range_m = 0.05;
  double max_range_m = 40.0;            // returns farther than this are dropped
  double missing_data_ray_length_m = 0;  // > 0: no-return beams cleared as free space this far
  // A lone return (neither adjacent beam has a return) farther than the 99.9th percentile of
  // the log's ranges so far is dropped: a spurious long reading among no-returns. Decided from
  // the data of each log, not by a range limit.
  bool drop_lone_far_returns = true;

  absl::Status Validate() const;
};

// Point filters. Insertion uses the voxel filter, matching the adaptive one.
struct FrontendPointFilterOptions {
  double voxel_filter_size_m = 0.025;
  double adaptive_max_length_m = 0.5;
  int adaptive_min_num_points = 200;
  double adaptive_max_range_m = 40.0;

  absl::Status Validate() const;
};

// Motion filter: a scan is inserted into the submaps when it moved at least this much since the
// last inserted scan (every scan still gets a pose).
struct FrontendMotionFilterOptions {
  double distance_m = 0.05;
  double angle_rad = 0.0087;  // 0.5°
  double time_s = 5.0;

  absl::Status Validate() const;
};

// Submaps (two overlapping active submaps, Hess et al. 2016): a submap is finished after
// `insertions` inserted scans or `travel_m` of travel; a new one starts when the newest has half
// of either.
struct FrontendSubmapOptions {
  double resolution_m = 0.05;
  int insertions = 90;
  double travel_m = 5.0;
  double hit_probability = 0.55;
  double miss_probability = 0.49;
  double points_voxel_m = 0.05;  // the finished submap's points are thinned to this

  absl::Status Validate() const;
};

// Real-time correlative search around the odometry prediction (branch and bound).
struct FrontendCorrelativeSearchOptions {
  bool enabled = true;
  double linear_window_m = 0.3;
  double angular_window_rad = 0.35;  // 20°
  double angular_step_rad = 0.006;   // 0.34°; the refinement resolves finer
  int depth = 4;
  // Score penalty (probability units per m² / rad²) for offsets from the prediction.
  double translation_penalty = 0.2;
  double rotation_penalty = 0.2;
  double min_score = 0.15;
  int rebuild_insertions = 8;  // refresh the search grids every n insertions
  // ... and before matching a scan that moved at least this far (or turned this much) from the
  // previous one, when the grids lack insertions: on key-frame logs (~1 m between scans) 8
  // insertions are 8 m, and a grid without the latest scans pulled matches by up to 20° toward
  // the parts it still had (aces-corrected: front-end ATE 8.2 m with perfect odometry). Raw logs
  // never step 0.5 m (intel, aces, fr079: at most 0.38 m), so their results are unchanged. The
  // turn rule is off: aces's odometry turns 0.36-1.06 rad in one scan 4 times, and refreshing
  // there moved its error by 1.5 % (docs/results.md).
  double rebuild_step_m = 0.5;
  double rebuild_step_rad = 0;

  absl::Status Validate() const;
};

// Ceres refinement against the bicubic-interpolated submap, with weak priors toward the
// correlative result (the prediction when the search is off or found nothing).
struct FrontendCeresOptions {
  bool prior_to_prediction = true;  // translation prior toward the odometry prediction
  double occupied_space_weight = 1.0;
  double translation_weight = 3.0;
  double rotation_weight = 5.0;
  // While the matched submap has fewer than `startup_insertions` scans (the very start of a
  // run: a one-scan grid is too sparse to tell a 10 cm move from none), the translation prior
  // weight is multiplied by `startup_translation_weight_factor`.
  int startup_insertions = 5;
  double startup_translation_weight_factor = 10.0;
  int max_iterations = 20;
  // Match covariance model (see core/matching/ceres_scan_matcher.h).
  double covariance_inflation = 10.0;

  absl::Status Validate() const;
};

// Sequential constraint between consecutive submaps: σ = base + per_m · travel between their
// origins (added to the covariance of the match that placed the new origin).
struct FrontendSequentialOptions {
  double sigma_translation_m = 0.02;
  double sigma_translation_per_m = 0.01;
  double sigma_rotation_rad = 0.005;
  double sigma_rotation_per_m = 0.002;

  absl::Status Validate() const;
};

// Every match checked against the odometry increment (the laser pose delta since the previous
// scan). Odometry uncertainty of an increment of d metres and a radians:
//   σ_t = sigma_translation_m + _per_m · d + _per_rad · |a|
//   σ_θ = sigma_rotation_rad + _per_rad · |a| + _per_m · d
// A match whose offset from the prediction has a squared Mahalanobis distance (under the sum of
// both covariances) above gate_chi2 disagrees with the odometry. Then two more searches run:
// one from the constant-velocity prediction of the matched poses (the odometry can be the one
// that is wrong), one confined to the odometry's 3σ window. The better unconstrained match is
// kept only when its score beats the odometry-consistent one by override_margin (mean
// probability); otherwise the consistent match is kept, or the odometry pose with the odometry
// covariance when no match in that window agrees. gate_chi2 = 0 turns the check off.
struct FrontendOdometryCheckOptions {
  double sigma_translation_m = 0.02;
  double sigma_translation_per_m = 0.1;
  double sigma_translation_per_rad = 0.05;
  double sigma_rotation_rad = 0.0175;  // 1°
  double sigma_rotation_per_rad = 0.1;
  double sigma_rotation_per_m = 0.05;
  double gate_chi2 = 16.27;  // 3 degrees of freedom, 99.9 %
  double override_margin = 0.02;

  absl::Status Validate() const;
};

struct FrontendOptions {
  FrontendRangeFilterOptions range_filter;
  FrontendPointFilterOptions point_filters;
  FrontendMotionFilterOptions motion_filter;
  FrontendSubmapOptions submaps;
  FrontendCorrelativeSearchOptions correlative;
  FrontendCeresOptions ceres;
  FrontendSequentialOptions sequential;
  FrontendOdometryCheckOptions odometry_check;

  // InvalidArgument naming the first bad field by its path ("submaps.resolution_m: ...").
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
