#include "frontend/rbpf/rbpf_options.h"

#include "core/options_table.h"

namespace adit::frontend {

const core::OptionTable<RbpfOptions>& RbpfOptionsTable() {
  using O = RbpfOptions;
  using core::Above, core::AtLeast, core::Closed, core::ClosedOpen, core::Number, core::Value;
  static const core::OptionTable<O> table = {
      Number("particles", &O::particles, "", AtLeast(1), "particles of the filter"),
      Number("seed", &O::seed, "", AtLeast(0), "random seed: the run is a deterministic function of the log and the seed"),
      Number("threads", &O::threads, "", AtLeast(1), "threads of the per-particle work (results do not depend on it)"),
      Value("improved_proposal", &O::improved_proposal, "scan-matching proposal with K samples around the mode (false: the odometry's)"),
      Value("adaptive_resampling", &O::adaptive_resampling, "resample only when N_eff < resample_threshold · N (false: every step)"),
      Number("resample_threshold", &O::resample_threshold, "", Closed(0, 1), "share of N below which N_eff triggers resampling"),
      Number("linear_update_m", &O::linear_update_m, "m", AtLeast(0), "a scan is processed after the robot moved this far"),
      Number("angular_update_rad", &O::angular_update_rad, "rad", AtLeast(0), "... or turned this much"),
      Value("interpolate_between_processed", &O::interpolate_between_processed, "scans between processed ones blend the odometry forward and back"),
      Value("interpolate_with_front_end", &O::interpolate_with_front_end, "that path follows the front-end's local trajectory when one ran"),
      Number("srr", &O::srr, "m/m", AtLeast(0), "motion noise: translation per translation"),
      Number("srt", &O::srt, "m/rad", AtLeast(0), "motion noise: translation per rotation"),
      Number("str", &O::str, "rad/m", AtLeast(0), "motion noise: rotation per translation"),
      Number("stt", &O::stt, "rad/rad", AtLeast(0), "motion noise: rotation per rotation"),
      Number("sxy", &O::sxy, "m/m", AtLeast(0), "motion noise: sideways per translation"),
      Number("min_sigma_m", &O::min_sigma_m, "m", Above(0), "least translation σ of the motion model"),
      Number("min_sigma_rad", &O::min_sigma_rad, "rad", Above(0), "least rotation σ of the motion model"),
      Number("odometry_outlier_probability", &O::odometry_outlier_probability, "", ClosedOpen(0, 1), "weight of the widened Gaussian of the motion mixture (0 = the plain Gaussian)"),
      Number("odometry_outlier_sigma_scale", &O::odometry_outlier_sigma_scale, "", AtLeast(1), "σ factor of that widened Gaussian"),
      Number("resolution_m", &O::resolution_m, "m", Above(0), "cell size of the particles' maps"),
      Number("hit_probability", &O::hit_probability, "", core::Open(0.5, 1), "p(occupied | end point in cell)"),
      Number("miss_probability", &O::miss_probability, "", core::Open(0, 0.5), "p(occupied | ray crosses cell)"),
      Number("min_range_m", &O::min_range_m, "m", AtLeast(0), "returns nearer than this are dropped"),
      Number("usable_range_m", &O::usable_range_m, "m", AtLeast(0), "returns beyond it are cut there and insert free space only (must exceed min_range_m)"),
      Number("likelihood_sigma_m", &O::likelihood_sigma_m, "m", Above(0), "σ of a beam end point's distance to the nearest occupied cell"),
      Number("no_hit_penalty", &O::no_hit_penalty, "", AtLeast(0), "-log p of a beam with no occupied cell in its kernel"),
      Number("kernel_cells", &O::kernel_cells, "cells", Closed(0, 5), "half width of the likelihood's search for an occupied cell"),
      Number("beam_step", &O::beam_step, "", AtLeast(1), "every n-th return is used by the likelihood"),
      Number("likelihood_temperature", &O::likelihood_temperature, "", Above(0), "the scan log-likelihood is divided by this for the weights"),
      Number("proposal_temperature", &O::proposal_temperature, "", Above(0), "the same inside the proposal's Gaussian"),
      Number("match_linear_step_m", &O::match_linear_step_m, "m", Above(0), "first linear step of the hill-climbing matcher"),
      Number("match_angular_step_rad", &O::match_angular_step_rad, "rad", Above(0), "first angular step of the matcher"),
      Number("match_refinements", &O::match_refinements, "", Closed(0, 20), "times the matcher's steps are halved"),
      Value("match_from_previous_pose", &O::match_from_previous_pose, "also climb from the particle's previous pose and keep the likelier mode"),
      Value("doubt_odometry", &O::doubt_odometry, "per-particle check of the odometry against the scan"),
      Number("odometry_gate_chi2", &O::odometry_gate_chi2, "", AtLeast(0), "squared Mahalanobis distance beyond which a match doubts the odometry"),
      Number("doubt_rotation_window_rad", &O::doubt_rotation_window_rad, "rad", Closed(0, 1.5), "rotation sweep of the odometry's alternatives"),
      Number("doubt_rotation_step_rad", &O::doubt_rotation_step_rad, "rad", Above(0), "step of that sweep"),
      Number("odometry_override_margin", &O::odometry_override_margin, "nats/beam", AtLeast(0), "log-likelihood margin by which an alternative must beat the odometry's match"),
      Value("override_needs_weight", &O::override_needs_weight, "an alternative must also win on the weight"),
      Number("min_match_fraction", &O::min_match_fraction, "", Closed(0, 1), "share of beams with an occupied cell below which matching failed"),
      Number("proposal_samples", &O::proposal_samples, "", AtLeast(1), "K samples around the mode"),
      Number("proposal_window_m", &O::proposal_window_m, "m", Above(0), "linear half window of the samples"),
      Number("proposal_window_rad", &O::proposal_window_rad, "rad", Above(0), "angular half window of the samples"),
      Value("motion_source", &O::motion_source, "motion input: \"odometry\", \"front_end\" or \"checked\""),
      Number("front_end_gate_chi2", &O::front_end_gate_chi2, "", AtLeast(0), "\"checked\": the front-end's motion replaces a step beyond this of the odometry's"),
      Value("match_odometry", &O::match_odometry, "the once-per-scan odometry check"),
      Number("odometry_match_scans", &O::odometry_match_scans, "", AtLeast(1), "processed scans of its local map"),
      Number("odometry_match_resolution_m", &O::odometry_match_resolution_m, "m", Above(0), "cell size of its local map"),
      Number("odometry_match_window_m", &O::odometry_match_window_m, "m", AtLeast(0), "its linear window"),
      Number("odometry_match_window_rad", &O::odometry_match_window_rad, "rad", AtLeast(0), "its angular window"),
      Number("odometry_match_angular_step_rad", &O::odometry_match_angular_step_rad, "rad", Above(0), "its angular step"),
      Number("odometry_match_margin", &O::odometry_match_margin, "", AtLeast(0), "score margin of its replacement"),
      Number("submap_lag_steps", &O::submap_lag_steps, "", AtLeast(0), "a streamed scan is sent once this many processed scans followed it"),
  };
  return table;
}

absl::Status RbpfOptions::Validate() const {
  if (absl::Status s = core::ValidateOptions(*this, RbpfOptionsTable()); !s.ok()) return s;
  if (!(usable_range_m > min_range_m)) return absl::InvalidArgumentError("usable_range_m: must exceed min_range_m");
  if (motion_source != "odometry" && motion_source != "front_end" && motion_source != "checked") {
    return absl::InvalidArgumentError(
        "motion_source: must be \"odometry\", \"front_end\" or \"checked\" (got \"" + motion_source + "\")");
  }
  return absl::OkStatus();
}

absl::StatusOr<RbpfOptions> RbpfOptionsFromJson(const std::string& json_text, const std::string& source) {
  return core::OptionsFromJson(json_text, source, RbpfOptionsTable());
}

absl::StatusOr<RbpfOptions> LoadRbpfOptions(const std::string& path) {
  return core::LoadOptions(path, RbpfOptionsTable());
}

std::string RbpfOptionsToJson(const RbpfOptions& options) {
  return core::OptionsToJson(options, RbpfOptionsTable());
}

}  // namespace adit::frontend
