#include "frontend/rbpf/rbpf_options.h"

#include <vector>

#include "absl/strings/str_cat.h"
#include "core/options_json.h"

namespace adit::frontend {

namespace {

using Field = core::OptionField<RbpfOptions>;

const std::vector<Field>& Fields() {
  using O = RbpfOptions;
  static const std::vector<Field> fields = {
      {"particles", &O::particles},
      {"seed", &O::seed},
      {"threads", &O::threads},
      {"improved_proposal", &O::improved_proposal},
      {"adaptive_resampling", &O::adaptive_resampling},
      {"resample_threshold", &O::resample_threshold},
      {"linear_update_m", &O::linear_update_m},
      {"angular_update_rad", &O::angular_update_rad},
      {"interpolate_between_processed", &O::interpolate_between_processed},
      {"interpolate_with_front_end", &O::interpolate_with_front_end},
      {"srr", &O::srr},
      {"srt", &O::srt},
      {"str", &O::str},
      {"stt", &O::stt},
      {"sxy", &O::sxy},
      {"min_sigma_m", &O::min_sigma_m},
      {"min_sigma_rad", &O::min_sigma_rad},
      {"odometry_outlier_probability", &O::odometry_outlier_probability},
      {"odometry_outlier_sigma_scale", &O::odometry_outlier_sigma_scale},
      {"resolution_m", &O::resolution_m},
      {"hit_probability", &O::hit_probability},
      {"miss_probability", &O::miss_probability},
      {"min_range_m", &O::min_range_m},
      {"usable_range_m", &O::usable_range_m},
      {"likelihood_sigma_m", &O::likelihood_sigma_m},
      {"no_hit_penalty", &O::no_hit_penalty},
      {"kernel_cells", &O::kernel_cells},
      {"beam_step", &O::beam_step},
      {"likelihood_temperature", &O::likelihood_temperature},
      {"proposal_temperature", &O::proposal_temperature},
      {"match_linear_step_m", &O::match_linear_step_m},
      {"match_angular_step_rad", &O::match_angular_step_rad},
      {"match_refinements", &O::match_refinements},
      {"match_from_previous_pose", &O::match_from_previous_pose},
      {"doubt_odometry", &O::doubt_odometry},
      {"odometry_gate_chi2", &O::odometry_gate_chi2},
      {"doubt_rotation_window_rad", &O::doubt_rotation_window_rad},
      {"doubt_rotation_step_rad", &O::doubt_rotation_step_rad},
      {"odometry_override_margin", &O::odometry_override_margin},
      {"override_needs_weight", &O::override_needs_weight},
      {"min_match_fraction", &O::min_match_fraction},
      {"proposal_samples", &O::proposal_samples},
      {"proposal_window_m", &O::proposal_window_m},
      {"proposal_window_rad", &O::proposal_window_rad},
      {"motion_source", &O::motion_source},
      {"front_end_gate_chi2", &O::front_end_gate_chi2},
      {"match_odometry", &O::match_odometry},
      {"odometry_match_scans", &O::odometry_match_scans},
      {"odometry_match_resolution_m", &O::odometry_match_resolution_m},
      {"odometry_match_window_m", &O::odometry_match_window_m},
      {"odometry_match_window_rad", &O::odometry_match_window_rad},
      {"odometry_match_angular_step_rad", &O::odometry_match_angular_step_rad},
      {"odometry_match_margin", &O::odometry_match_margin},
      {"submap_lag_steps", &O::submap_lag_steps},
  };
  return fields;
}

absl::Status Bad(const char* field, const std::string& why) {
  return absl::InvalidArgumentError(absl::StrCat("rbpf option ", field, ": ", why));
}

}  // namespace

absl::Status RbpfOptions::Validate() const {
  if (absl::Status s = core::CheckNonNegative(*this, Fields(), "rbpf option "); !s.ok()) return s;
  if (particles < 1) return Bad("particles", "must be >= 1");
  if (threads < 1) return Bad("threads", "must be >= 1");
  if (resample_threshold > 1) return Bad("resample_threshold", "must be in [0, 1]");
  if (!(min_sigma_m > 0)) return Bad("min_sigma_m", "must be > 0");
  if (!(min_sigma_rad > 0)) return Bad("min_sigma_rad", "must be > 0");
  if (odometry_outlier_probability >= 1) return Bad("odometry_outlier_probability", "must be in [0, 1)");
  if (!(odometry_outlier_sigma_scale >= 1)) return Bad("odometry_outlier_sigma_scale", "must be >= 1");
  if (!(doubt_rotation_step_rad > 0)) return Bad("doubt_rotation_step_rad", "must be > 0");
  if (doubt_rotation_window_rad > 1.5) return Bad("doubt_rotation_window_rad", "must be in [0, 1.5]");
  if (!(resolution_m > 0)) return Bad("resolution_m", "must be > 0");
  if (!(hit_probability > 0.5 && hit_probability < 1)) return Bad("hit_probability", "must be in (0.5, 1)");
  if (!(miss_probability > 0 && miss_probability < 0.5)) return Bad("miss_probability", "must be in (0, 0.5)");
  if (!(usable_range_m > min_range_m)) return Bad("usable_range_m", "must exceed min_range_m");
  if (!(likelihood_sigma_m > 0)) return Bad("likelihood_sigma_m", "must be > 0");
  if (kernel_cells > 5) return Bad("kernel_cells", "must be in [0, 5]");
  if (beam_step < 1) return Bad("beam_step", "must be >= 1");
  if (!(likelihood_temperature > 0)) return Bad("likelihood_temperature", "must be > 0");
  if (!(proposal_temperature > 0)) return Bad("proposal_temperature", "must be > 0");
  if (!(match_linear_step_m > 0)) return Bad("match_linear_step_m", "must be > 0");
  if (!(match_angular_step_rad > 0)) return Bad("match_angular_step_rad", "must be > 0");
  if (match_refinements > 20) return Bad("match_refinements", "must be in [0, 20]");
  if (min_match_fraction > 1) return Bad("min_match_fraction", "must be in [0, 1]");
  if (proposal_samples < 1) return Bad("proposal_samples", "must be >= 1");
  if (!(proposal_window_m > 0)) return Bad("proposal_window_m", "must be > 0");
  if (!(proposal_window_rad > 0)) return Bad("proposal_window_rad", "must be > 0");
  if (motion_source != "odometry" && motion_source != "front_end" && motion_source != "checked") {
    return Bad("motion_source", "must be \"odometry\", \"front_end\" or \"checked\" (got \"" + motion_source + "\")");
  }
  if (odometry_match_scans < 1) return Bad("odometry_match_scans", "must be >= 1");
  if (!(odometry_match_resolution_m > 0)) return Bad("odometry_match_resolution_m", "must be > 0");
  if (!(odometry_match_angular_step_rad > 0)) return Bad("odometry_match_angular_step_rad", "must be > 0");
  return absl::OkStatus();
}

absl::StatusOr<RbpfOptions> RbpfOptionsFromJson(const std::string& json_text, const std::string& source) {
  return core::FlatOptionsFromJson(json_text, source, Fields());
}

absl::StatusOr<RbpfOptions> LoadRbpfOptions(const std::string& path) {
  absl::StatusOr<std::string> text = core::ReadConfigFile(path);
  if (!text.ok()) return text.status();
  return RbpfOptionsFromJson(*text, path);
}

std::string RbpfOptionsToJson(const RbpfOptions& options) {
  return core::OptionsToJson(options, Fields()).dump(2) + "\n";
}

}  // namespace adit::frontend
