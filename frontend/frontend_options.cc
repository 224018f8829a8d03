#include "frontend/frontend_options.h"

#include "core/options_table.h"

namespace adit::frontend {

using core::Above, core::AtLeast, core::Closed, core::Nested, core::Number, core::Open, core::Value;

namespace {

const core::OptionTable<FrontendRangeFilterOptions>& FrontendRangeFilterOptionsTable() {
  using O = FrontendRangeFilterOptions;
  static const core::OptionTable<O> table = {
      Number("min_range_m", &O::min_range_m, "m", AtLeast(0),
             "returns nearer than this are dropped"),
      Number("max_range_m", &O::max_range_m, "m", AtLeast(0),
             "returns farther than this are dropped (must exceed min_range_m)"),
      Number("missing_data_ray_length_m", &O::missing_data_ray_length_m, "m", AtLeast(0),
             "> 0: no-return beams are cleared as free space this far"),
      Value("drop_lone_far_returns", &O::drop_lone_far_returns,
            "drop a lone return beyond the log's 99.9th range percentile"),
  };
  return table;
}

const core::OptionTable<FrontendPointFilterOptions>& FrontendPointFilterOptionsTable() {
  using O = FrontendPointFilterOptions;
  static const core::OptionTable<O> table = {
      Number("voxel_filter_size_m", &O::voxel_filter_size_m, "m", AtLeast(0),
             "voxel filter of the points inserted into the submaps"),
      Number("adaptive_max_length_m", &O::adaptive_max_length_m, "m", AtLeast(0),
             "largest voxel of the adaptive filter of the matched points"),
      Number("adaptive_min_num_points", &O::adaptive_min_num_points, "", AtLeast(0),
             "points the adaptive filter keeps at least"),
      Number("adaptive_max_range_m", &O::adaptive_max_range_m, "m", AtLeast(0),
             "range of the points the adaptive filter keeps"),
  };
  return table;
}

const core::OptionTable<FrontendMotionFilterOptions>& FrontendMotionFilterOptionsTable() {
  using O = FrontendMotionFilterOptions;
  static const core::OptionTable<O> table = {
      Number("distance_m", &O::distance_m, "m", AtLeast(0),
             "a scan is inserted after moving this far since the last inserted one"),
      Number("angle_rad", &O::angle_rad, "rad", AtLeast(0), "... or turning this much"),
      Number("time_s", &O::time_s, "s", AtLeast(0), "... or after this long"),
  };
  return table;
}

const core::OptionTable<FrontendSubmapOptions>& FrontendSubmapOptionsTable() {
  using O = FrontendSubmapOptions;
  static const core::OptionTable<O> table = {
      Number("resolution_m", &O::resolution_m, "m", Above(0), "cell size of the submaps"),
      Number("insertions", &O::insertions, "", AtLeast(2), "inserted scans that finish a submap"),
      Number("travel_m", &O::travel_m, "m", Above(0), "travel that finishes a submap"),
      Number("hit_probability", &O::hit_probability, "", Open(0.5, 1),
             "occupancy update of a cell with a return"),
      Number("miss_probability", &O::miss_probability, "", Open(0, 0.5),
             "occupancy update of a cell a ray crosses"),
      Number("points_voxel_m", &O::points_voxel_m, "m", AtLeast(0),
             "the finished submap's points are thinned to this"),
  };
  return table;
}

const core::OptionTable<FrontendCorrelativeSearchOptions>& FrontendCorrelativeSearchOptionsTable() {
  using O = FrontendCorrelativeSearchOptions;
  static const core::OptionTable<O> table = {
      Value("enabled", &O::enabled, "real-time correlative search around the prediction"),
      Number("linear_window_m", &O::linear_window_m, "m", AtLeast(0),
             "linear window of the search"),
      Number("angular_window_rad", &O::angular_window_rad, "rad", AtLeast(0),
             "angular window of the search"),
      Number("angular_step_rad", &O::angular_step_rad, "rad", AtLeast(0),
             "angular step of the search (the refinement resolves finer)"),
      Number("depth", &O::depth, "", Closed(1, 12), "levels of the branch-and-bound search"),
      Number("translation_penalty", &O::translation_penalty, "1/m²", AtLeast(0),
             "score penalty for translation offsets from the prediction"),
      Number("rotation_penalty", &O::rotation_penalty, "1/rad²", AtLeast(0),
             "score penalty for rotation offsets from the prediction"),
      Number("min_score", &O::min_score, "", Closed(0, 1), "least score of a search result"),
      Number("rebuild_insertions", &O::rebuild_insertions, "", AtLeast(1),
             "the search grids are refreshed every n insertions"),
      Number("rebuild_step_m", &O::rebuild_step_m, "m", AtLeast(0),
             "... and before matching a scan this far from the previous one (0 = off)"),
      Number("rebuild_step_rad", &O::rebuild_step_rad, "rad", AtLeast(0),
             "... or turned this much from it (0 = off)"),
  };
  return table;
}

const core::OptionTable<FrontendCeresOptions>& FrontendCeresOptionsTable() {
  using O = FrontendCeresOptions;
  static const core::OptionTable<O> table = {
      Value("prior_to_prediction", &O::prior_to_prediction,
            "translation prior of the refinement toward the odometry prediction"),
      Number("occupied_space_weight", &O::occupied_space_weight, "", AtLeast(0),
             "weight of the map term of the refinement"),
      Number("translation_weight", &O::translation_weight, "", AtLeast(0),
             "weight of the translation prior"),
      Number("rotation_weight", &O::rotation_weight, "", AtLeast(0),
             "weight of the rotation prior"),
      Number("max_iterations", &O::max_iterations, "", AtLeast(1), "iterations of the refinement"),
      Number("startup_insertions", &O::startup_insertions, "", AtLeast(0),
             "while the matched submap has fewer scans, the translation prior is stronger"),
      Number("startup_translation_weight_factor", &O::startup_translation_weight_factor, "",
             AtLeast(0), "factor of the translation prior weight at startup"),
      Number("covariance_inflation", &O::covariance_inflation, "", Above(0),
             "factor of the match covariance model"),
  };
  return table;
}

const core::OptionTable<FrontendSequentialOptions>& FrontendSequentialOptionsTable() {
  using O = FrontendSequentialOptions;
  static const core::OptionTable<O> table = {
      Number("sigma_translation_m", &O::sigma_translation_m, "m", Above(0),
             "σ of consecutive submaps' constraint: base"),
      Number("sigma_translation_per_m", &O::sigma_translation_per_m, "m/m", AtLeast(0),
             "... plus this per metre between their origins"),
      Number("sigma_rotation_rad", &O::sigma_rotation_rad, "rad", Above(0),
             "rotation σ of that constraint: base"),
      Number("sigma_rotation_per_m", &O::sigma_rotation_per_m, "rad/m", AtLeast(0),
             "... plus this per metre"),
  };
  return table;
}

const core::OptionTable<FrontendOdometryCheckOptions>& FrontendOdometryCheckOptionsTable() {
  using O = FrontendOdometryCheckOptions;
  static const core::OptionTable<O> table = {
      Number("sigma_translation_m", &O::sigma_translation_m, "m", Above(0),
             "odometry σ_t of an increment: base"),
      Number("sigma_translation_per_m", &O::sigma_translation_per_m, "m/m", AtLeast(0),
             "... plus this per metre"),
      Number("sigma_translation_per_rad", &O::sigma_translation_per_rad, "m/rad", AtLeast(0),
             "... plus this per radian"),
      Number("sigma_rotation_rad", &O::sigma_rotation_rad, "rad", Above(0),
             "odometry σ_θ of an increment: base"),
      Number("sigma_rotation_per_rad", &O::sigma_rotation_per_rad, "rad/rad", AtLeast(0),
             "... plus this per radian"),
      Number("sigma_rotation_per_m", &O::sigma_rotation_per_m, "rad/m", AtLeast(0),
             "... plus this per metre"),
      Number("gate_chi2", &O::gate_chi2, "", AtLeast(0),
             "squared Mahalanobis distance from the odometry beyond which a match disagrees (0 = "
             "off)"),
      Number("override_margin", &O::override_margin, "", AtLeast(0),
             "score margin by which a disagreeing match must beat the consistent one"),
  };
  return table;
}

}  // namespace

absl::Status FrontendRangeFilterOptions::Validate() const {
  if (absl::Status s = core::ValidateOptions(*this, FrontendRangeFilterOptionsTable()); !s.ok())
    return s;
  if (!(max_range_m > min_range_m))
    return absl::InvalidArgumentError("max_range_m: must exceed min_range_m");
  return absl::OkStatus();
}
absl::Status FrontendPointFilterOptions::Validate() const {
  return core::ValidateOptions(*this, FrontendPointFilterOptionsTable());
}
absl::Status FrontendMotionFilterOptions::Validate() const {
  return core::ValidateOptions(*this, FrontendMotionFilterOptionsTable());
}
absl::Status FrontendSubmapOptions::Validate() const {
  return core::ValidateOptions(*this, FrontendSubmapOptionsTable());
}
absl::Status FrontendCorrelativeSearchOptions::Validate() const {
  return core::ValidateOptions(*this, FrontendCorrelativeSearchOptionsTable());
}
absl::Status FrontendCeresOptions::Validate() const {
  return core::ValidateOptions(*this, FrontendCeresOptionsTable());
}
absl::Status FrontendSequentialOptions::Validate() const {
  return core::ValidateOptions(*this, FrontendSequentialOptionsTable());
}
absl::Status FrontendOdometryCheckOptions::Validate() const {
  return core::ValidateOptions(*this, FrontendOdometryCheckOptionsTable());
}

const core::OptionTable<FrontendOptions>& FrontendOptionsTable() {
  using O = FrontendOptions;
  static const core::OptionTable<O> table = {
      Nested("range_filter", &O::range_filter, &FrontendRangeFilterOptionsTable),
      Nested("point_filters", &O::point_filters, &FrontendPointFilterOptionsTable),
      Nested("motion_filter", &O::motion_filter, &FrontendMotionFilterOptionsTable),
      Nested("submaps", &O::submaps, &FrontendSubmapOptionsTable),
      Nested("correlative", &O::correlative, &FrontendCorrelativeSearchOptionsTable),
      Nested("ceres", &O::ceres, &FrontendCeresOptionsTable),
      Nested("sequential", &O::sequential, &FrontendSequentialOptionsTable),
      Nested("odometry_check", &O::odometry_check, &FrontendOdometryCheckOptionsTable),
  };
  return table;
}

absl::Status FrontendOptions::Validate() const {
  return core::ValidateOptions(*this, FrontendOptionsTable());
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
