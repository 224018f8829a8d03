#include "frontend/frontend_options.h"

#include <cmath>
#include <vector>

#include "absl/strings/str_cat.h"
#include "core/options_json.h"

namespace adit::frontend {

namespace {

using Field = core::OptionField<FrontendOptions>;

const std::vector<Field>& Fields() {
  using O = FrontendOptions;
  static const std::vector<Field> fields = {
      {"min_range_m", &O::min_range_m},
      {"max_range_m", &O::max_range_m},
      {"missing_data_ray_length_m", &O::missing_data_ray_length_m},
      {"drop_lone_far_returns", &O::drop_lone_far_returns},
      {"voxel_filter_size_m", &O::voxel_filter_size_m},
      {"adaptive_max_length_m", &O::adaptive_max_length_m},
      {"adaptive_min_num_points", &O::adaptive_min_num_points},
      {"adaptive_max_range_m", &O::adaptive_max_range_m},
      {"motion_filter_distance_m", &O::motion_filter_distance_m},
      {"motion_filter_angle_rad", &O::motion_filter_angle_rad},
      {"motion_filter_time_s", &O::motion_filter_time_s},
      {"resolution_m", &O::resolution_m},
      {"submap_insertions", &O::submap_insertions},
      {"submap_travel_m", &O::submap_travel_m},
      {"hit_probability", &O::hit_probability},
      {"miss_probability", &O::miss_probability},
      {"submap_points_voxel_m", &O::submap_points_voxel_m},
      {"use_correlative_search", &O::use_correlative_search},
      {"correlative_linear_window_m", &O::correlative_linear_window_m},
      {"correlative_angular_window_rad", &O::correlative_angular_window_rad},
      {"correlative_angular_step_rad", &O::correlative_angular_step_rad},
      {"correlative_depth", &O::correlative_depth},
      {"correlative_translation_penalty", &O::correlative_translation_penalty},
      {"correlative_rotation_penalty", &O::correlative_rotation_penalty},
      {"correlative_min_score", &O::correlative_min_score},
      {"correlative_rebuild_insertions", &O::correlative_rebuild_insertions},
      {"prior_to_prediction", &O::prior_to_prediction},
      {"ceres_occupied_space_weight", &O::ceres_occupied_space_weight},
      {"ceres_translation_weight", &O::ceres_translation_weight},
      {"ceres_rotation_weight", &O::ceres_rotation_weight},
      {"ceres_max_iterations", &O::ceres_max_iterations},
      {"startup_insertions", &O::startup_insertions},
      {"startup_translation_weight_factor", &O::startup_translation_weight_factor},
      {"sequential_sigma_translation_m", &O::sequential_sigma_translation_m},
      {"sequential_sigma_translation_per_m", &O::sequential_sigma_translation_per_m},
      {"sequential_sigma_rotation_rad", &O::sequential_sigma_rotation_rad},
      {"sequential_sigma_rotation_per_m", &O::sequential_sigma_rotation_per_m},
      {"match_covariance_inflation", &O::match_covariance_inflation},
      {"odometry_sigma_translation_m", &O::odometry_sigma_translation_m},
      {"odometry_sigma_translation_per_m", &O::odometry_sigma_translation_per_m},
      {"odometry_sigma_translation_per_rad", &O::odometry_sigma_translation_per_rad},
      {"odometry_sigma_rotation_rad", &O::odometry_sigma_rotation_rad},
      {"odometry_sigma_rotation_per_rad", &O::odometry_sigma_rotation_per_rad},
      {"odometry_sigma_rotation_per_m", &O::odometry_sigma_rotation_per_m},
      {"match_gate_chi2", &O::match_gate_chi2},
      {"match_override_margin", &O::match_override_margin},
  };
  return fields;
}

absl::Status Bad(const char* field, const std::string& why) {
  return absl::InvalidArgumentError(absl::StrCat("frontend option ", field, ": ", why));
}

}  // namespace

absl::Status FrontendOptions::Validate() const {
  if (absl::Status s = core::CheckNonNegative(*this, Fields(), "frontend option "); !s.ok()) return s;
  if (!(resolution_m > 0)) return Bad("resolution_m", "must be > 0");
  if (!(max_range_m > min_range_m)) return Bad("max_range_m", "must exceed min_range_m");
  if (!(hit_probability > 0.5 && hit_probability < 1)) return Bad("hit_probability", "must be in (0.5, 1)");
  if (!(miss_probability > 0 && miss_probability < 0.5)) return Bad("miss_probability", "must be in (0, 0.5)");
  if (submap_insertions < 2) return Bad("submap_insertions", "must be >= 2");
  if (!(submap_travel_m > 0)) return Bad("submap_travel_m", "must be > 0");
  if (correlative_depth < 1 || correlative_depth > 12) return Bad("correlative_depth", "must be in [1, 12]");
  if (correlative_rebuild_insertions < 1) return Bad("correlative_rebuild_insertions", "must be >= 1");
  if (correlative_min_score > 1) return Bad("correlative_min_score", "must be <= 1");
  if (ceres_max_iterations < 1) return Bad("ceres_max_iterations", "must be >= 1");
  if (!(sequential_sigma_translation_m > 0)) return Bad("sequential_sigma_translation_m", "must be > 0");
  if (!(sequential_sigma_rotation_rad > 0)) return Bad("sequential_sigma_rotation_rad", "must be > 0");
  if (!(match_covariance_inflation > 0)) return Bad("match_covariance_inflation", "must be > 0");
  if (!(odometry_sigma_translation_m > 0)) return Bad("odometry_sigma_translation_m", "must be > 0");
  if (!(odometry_sigma_rotation_rad > 0)) return Bad("odometry_sigma_rotation_rad", "must be > 0");
  return absl::OkStatus();
}

absl::StatusOr<FrontendOptions> FrontendOptionsFromJson(const std::string& json_text,
                                                        const std::string& source) {
  return core::FlatOptionsFromJson(json_text, source, Fields());
}

absl::StatusOr<FrontendOptions> LoadFrontendOptions(const std::string& path) {
  absl::StatusOr<std::string> text = core::ReadConfigFile(path);
  if (!text.ok()) return text.status();
  return FrontendOptionsFromJson(*text, path);
}

std::string FrontendOptionsToJson(const FrontendOptions& options) {
  return core::OptionsToJson(options, Fields()).dump(2) + "\n";
}

}  // namespace adit::frontend
