#include "frontend/frontend_options.h"

#include "core/options_table.h"

namespace adit::frontend {

const core::OptionTable<FrontendOptions>& FrontendOptionsTable() {
  using O = FrontendOptions;
  using core::Above, core::AtLeast, core::Closed, core::Number, core::Open, core::Value;
  static const core::OptionTable<O> table = {
      Number("min_range_m", &O::min_range_m, "m", AtLeast(0), "returns nearer than this are dropped"),
      Number("max_range_m", &O::max_range_m, "m", AtLeast(0), "returns farther than this are dropped (must exceed min_range_m)"),
      Number("missing_data_ray_length_m", &O::missing_data_ray_length_m, "m", AtLeast(0), "> 0: no-return beams are cleared as free space this far"),
      Value("drop_lone_far_returns", &O::drop_lone_far_returns, "drop a lone return beyond the log's 99.9th range percentile"),
      Number("voxel_filter_size_m", &O::voxel_filter_size_m, "m", AtLeast(0), "voxel filter of the points inserted into the submaps"),
      Number("adaptive_max_length_m", &O::adaptive_max_length_m, "m", AtLeast(0), "largest voxel of the adaptive filter of the matched points"),
      Number("adaptive_min_num_points", &O::adaptive_min_num_points, "", AtLeast(0), "points the adaptive filter keeps at least"),
      Number("adaptive_max_range_m", &O::adaptive_max_range_m, "m", AtLeast(0), "range of the points the adaptive filter keeps"),
      Number("motion_filter_distance_m", &O::motion_filter_distance_m, "m", AtLeast(0), "a scan is inserted after moving this far since the last inserted one"),
      Number("motion_filter_angle_rad", &O::motion_filter_angle_rad, "rad", AtLeast(0), "... or turning this much"),
      Number("motion_filter_time_s", &O::motion_filter_time_s, "s", AtLeast(0), "... or after this long"),
      Number("resolution_m", &O::resolution_m, "m", Above(0), "cell size of the submaps"),
      Number("submap_insertions", &O::submap_insertions, "", AtLeast(2), "inserted scans that finish a submap"),
      Number("submap_travel_m", &O::submap_travel_m, "m", Above(0), "travel that finishes a submap"),
      Number("hit_probability", &O::hit_probability, "", Open(0.5, 1), "occupancy update of a cell with a return"),
      Number("miss_probability", &O::miss_probability, "", Open(0, 0.5), "occupancy update of a cell a ray crosses"),
      Number("submap_points_voxel_m", &O::submap_points_voxel_m, "m", AtLeast(0), "the finished submap's points are thinned to this"),
      Value("use_correlative_search", &O::use_correlative_search, "real-time correlative search around the prediction"),
      Number("correlative_linear_window_m", &O::correlative_linear_window_m, "m", AtLeast(0), "linear window of the search"),
      Number("correlative_angular_window_rad", &O::correlative_angular_window_rad, "rad", AtLeast(0), "angular window of the search"),
      Number("correlative_angular_step_rad", &O::correlative_angular_step_rad, "rad", AtLeast(0), "angular step of the search (the refinement resolves finer)"),
      Number("correlative_depth", &O::correlative_depth, "", Closed(1, 12), "levels of the branch-and-bound search"),
      Number("correlative_translation_penalty", &O::correlative_translation_penalty, "1/m²", AtLeast(0), "score penalty for translation offsets from the prediction"),
      Number("correlative_rotation_penalty", &O::correlative_rotation_penalty, "1/rad²", AtLeast(0), "score penalty for rotation offsets from the prediction"),
      Number("correlative_min_score", &O::correlative_min_score, "", Closed(0, 1), "least score of a search result"),
      Number("correlative_rebuild_insertions", &O::correlative_rebuild_insertions, "", AtLeast(1), "the search grids are refreshed every n insertions"),
      Value("prior_to_prediction", &O::prior_to_prediction, "translation prior of the refinement toward the odometry prediction"),
      Number("ceres_occupied_space_weight", &O::ceres_occupied_space_weight, "", AtLeast(0), "weight of the map term of the refinement"),
      Number("ceres_translation_weight", &O::ceres_translation_weight, "", AtLeast(0), "weight of the translation prior"),
      Number("ceres_rotation_weight", &O::ceres_rotation_weight, "", AtLeast(0), "weight of the rotation prior"),
      Number("ceres_max_iterations", &O::ceres_max_iterations, "", AtLeast(1), "iterations of the refinement"),
      Number("startup_insertions", &O::startup_insertions, "", AtLeast(0), "while the matched submap has fewer scans, the translation prior is stronger"),
      Number("startup_translation_weight_factor", &O::startup_translation_weight_factor, "", AtLeast(0), "factor of the translation prior weight at startup"),
      Number("sequential_sigma_translation_m", &O::sequential_sigma_translation_m, "m", Above(0), "σ of consecutive submaps' constraint: base"),
      Number("sequential_sigma_translation_per_m", &O::sequential_sigma_translation_per_m, "m/m", AtLeast(0), "... plus this per metre between their origins"),
      Number("sequential_sigma_rotation_rad", &O::sequential_sigma_rotation_rad, "rad", Above(0), "rotation σ of that constraint: base"),
      Number("sequential_sigma_rotation_per_m", &O::sequential_sigma_rotation_per_m, "rad/m", AtLeast(0), "... plus this per metre"),
      Number("match_covariance_inflation", &O::match_covariance_inflation, "", Above(0), "factor of the match covariance model"),
      Number("odometry_sigma_translation_m", &O::odometry_sigma_translation_m, "m", Above(0), "odometry σ_t of an increment: base"),
      Number("odometry_sigma_translation_per_m", &O::odometry_sigma_translation_per_m, "m/m", AtLeast(0), "... plus this per metre"),
      Number("odometry_sigma_translation_per_rad", &O::odometry_sigma_translation_per_rad, "m/rad", AtLeast(0), "... plus this per radian"),
      Number("odometry_sigma_rotation_rad", &O::odometry_sigma_rotation_rad, "rad", Above(0), "odometry σ_θ of an increment: base"),
      Number("odometry_sigma_rotation_per_rad", &O::odometry_sigma_rotation_per_rad, "rad/rad", AtLeast(0), "... plus this per radian"),
      Number("odometry_sigma_rotation_per_m", &O::odometry_sigma_rotation_per_m, "rad/m", AtLeast(0), "... plus this per metre"),
      Number("match_gate_chi2", &O::match_gate_chi2, "", AtLeast(0), "squared Mahalanobis distance from the odometry beyond which a match disagrees (0 = off)"),
      Number("match_override_margin", &O::match_override_margin, "", AtLeast(0), "score margin by which a disagreeing match must beat the consistent one"),
  };
  return table;
}

absl::Status FrontendOptions::Validate() const {
  if (absl::Status s = core::ValidateOptions(*this, FrontendOptionsTable()); !s.ok()) return s;
  if (!(max_range_m > min_range_m)) return absl::InvalidArgumentError("max_range_m: must exceed min_range_m");
  return absl::OkStatus();
}

absl::StatusOr<FrontendOptions> FrontendOptionsFromJson(const std::string& json_text,
                                                        const std::string& source) {
  return core::OptionsFromJson(json_text, source, FrontendOptionsTable());
}

absl::StatusOr<FrontendOptions> LoadFrontendOptions(const std::string& path) {
  return core::LoadOptions(path, FrontendOptionsTable());
}

std::string FrontendOptionsToJson(const FrontendOptions& options) {
  return core::OptionsToJson(options, FrontendOptionsTable());
}

}  // namespace adit::frontend
