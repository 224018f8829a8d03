#include "frontend/rbpf/rbpf_options.h"

#include "core/options_table.h"

namespace adit::frontend {

const char* MotionSourceName(MotionSource source) {
  switch (source) {
    case MotionSource::kOdometry:
      return "odometry";
    case MotionSource::kFrontEnd:
      return "front_end";
    case MotionSource::kChecked:
      return "checked";
  }
  return "checked";
}

using core::Above, core::AtLeast, core::Closed, core::Nested, core::Number, core::Open, core::Value;

namespace {

std::vector<std::pair<std::string, MotionSource>> MotionSourceNames() {
  return {{"odometry", MotionSource::kOdometry},
          {"front_end", MotionSource::kFrontEnd},
          {"checked", MotionSource::kChecked}};
}

const core::OptionTable<RbpfFilterOptions>& RbpfFilterOptionsTable() {
  using O = RbpfFilterOptions;
  static const core::OptionTable<O> table = {
      Number("particles", &O::particles, "", AtLeast(1), "particles of the filter"),
      Number("seed", &O::seed, "", AtLeast(0),
             "random seed: the run is a deterministic function of the log and the seed"),
      Number("threads", &O::threads, "", AtLeast(1),
             "threads of the per-particle work (results do not depend on it)"),
      Value("improved_proposal", &O::improved_proposal,
            "scan-matching proposal with K samples around the mode (false: the odometry's)"),
      Value("adaptive_resampling", &O::adaptive_resampling,
            "resample only when N_eff < resample_threshold · N (false: every step)"),
      Number("resample_threshold", &O::resample_threshold, "", Closed(0, 1),
             "share of N below which N_eff triggers resampling"),
  };
  return table;
}

const core::OptionTable<RbpfProcessingOptions>& RbpfProcessingOptionsTable() {
  using O = RbpfProcessingOptions;
  static const core::OptionTable<O> table = {
      Number("linear_update_m", &O::linear_update_m, "m", AtLeast(0),
             "a scan is processed after the robot moved this far"),
      Number("angular_update_rad", &O::angular_update_rad, "rad", AtLeast(0),
             "... or turned this much"),
      Value("interpolate_between_processed", &O::interpolate_between_processed,
            "scans between processed ones blend the odometry forward and back"),
      Value("interpolate_with_front_end", &O::interpolate_with_front_end,
            "that path follows the front-end's local trajectory when one ran"),
  };
  return table;
}

const core::OptionTable<RbpfMotionModelOptions>& RbpfMotionModelOptionsTable() {
  using O = RbpfMotionModelOptions;
  static const core::OptionTable<O> table = {
      Number("srr", &O::srr, "m/m", AtLeast(0), "motion noise: translation per translation"),
      Number("srt", &O::srt, "m/rad", AtLeast(0), "motion noise: translation per rotation"),
      Number("str", &O::str, "rad/m", AtLeast(0), "motion noise: rotation per translation"),
      Number("stt", &O::stt, "rad/rad", AtLeast(0), "motion noise: rotation per rotation"),
      Number("sxy", &O::sxy, "m/m", AtLeast(0), "motion noise: sideways per translation"),
      Number("min_sigma_m", &O::min_sigma_m, "m", Above(0),
             "least translation σ of the motion model"),
      Number("min_sigma_rad", &O::min_sigma_rad, "rad", Above(0),
             "least rotation σ of the motion model"),
  };
  return table;
}

const core::OptionTable<RbpfMapOptions>& RbpfMapOptionsTable() {
  using O = RbpfMapOptions;
  static const core::OptionTable<O> table = {
      Number("resolution_m", &O::resolution_m, "m", Above(0), "cell size of the particles' maps"),
      Number("hit_probability", &O::hit_probability, "", core::Open(0.5, 1),
             "p(occupied | end point in cell)"),
      Number("miss_probability", &O::miss_probability, "", core::Open(0, 0.5),
             "p(occupied | ray crosses cell)"),
      Number("min_range_m", &O::min_range_m, "m", AtLeast(0),
             "returns nearer than this are dropped"),
      Number(
          "usable_range_m", &O::usable_range_m, "m", AtLeast(0),
          "returns beyond it are cut there and insert free space only (must exceed min_range_m)"),
  };
  return table;
}

const core::OptionTable<RbpfLikelihoodOptions>& RbpfLikelihoodOptionsTable() {
  using O = RbpfLikelihoodOptions;
  static const core::OptionTable<O> table = {
      Number("sigma_m", &O::sigma_m, "m", Above(0),
             "σ of a beam end point's distance to the nearest occupied cell"),
      Number("no_hit_penalty", &O::no_hit_penalty, "", AtLeast(0),
             "-log p of a beam with no occupied cell in its kernel"),
      Number("kernel_cells", &O::kernel_cells, "cells", Closed(0, 5),
             "half width of the likelihood's search for an occupied cell"),
      Number("beam_step", &O::beam_step, "", AtLeast(1),
             "every n-th return is used by the likelihood"),
      Number("temperature", &O::temperature, "", Above(0),
             "the scan log-likelihood is divided by this for the weights"),
      Number("proposal_temperature", &O::proposal_temperature, "", Above(0),
             "the same inside the proposal's Gaussian"),
  };
  return table;
}

const core::OptionTable<RbpfMatcherOptions>& RbpfMatcherOptionsTable() {
  using O = RbpfMatcherOptions;
  static const core::OptionTable<O> table = {
      Number("linear_step_m", &O::linear_step_m, "m", Above(0),
             "first linear step of the hill-climbing matcher"),
      Number("angular_step_rad", &O::angular_step_rad, "rad", Above(0),
             "first angular step of the matcher"),
      Number("refinements", &O::refinements, "", Closed(0, 20),
             "times the matcher's steps are halved"),
      Value("from_previous_pose", &O::from_previous_pose,
            "also climb from the particle's previous pose and keep the likelier mode"),
      Number("min_match_fraction", &O::min_match_fraction, "", Closed(0, 1),
             "share of beams with an occupied cell below which matching failed"),
  };
  return table;
}

const core::OptionTable<RbpfOdometryCheckOptions>& RbpfOdometryCheckOptionsTable() {
  using O = RbpfOdometryCheckOptions;
  static const core::OptionTable<O> table = {
      Value("enabled", &O::enabled, "per-particle check of the odometry against the scan"),
      Number("gate_chi2", &O::gate_chi2, "", AtLeast(0),
             "squared Mahalanobis distance beyond which a match doubts the odometry"),
      Number("rotation_window_rad", &O::rotation_window_rad, "rad", Closed(0, 1.5),
             "rotation sweep of the odometry's alternatives"),
      Number("rotation_step_rad", &O::rotation_step_rad, "rad", Above(0), "step of that sweep"),
      Number("override_margin", &O::override_margin, "nats/beam", AtLeast(0),
             "log-likelihood margin by which an alternative must beat the odometry's match"),
      Value("override_needs_weight", &O::override_needs_weight,
            "an alternative must also win on the weight"),
  };
  return table;
}

const core::OptionTable<RbpfProposalOptions>& RbpfProposalOptionsTable() {
  using O = RbpfProposalOptions;
  static const core::OptionTable<O> table = {
      Number("samples", &O::samples, "", AtLeast(1), "K samples around the mode"),
      Number("window_m", &O::window_m, "m", Above(0), "linear half window of the samples"),
      Number("window_rad", &O::window_rad, "rad", Above(0), "angular half window of the samples"),
  };
  return table;
}

const core::OptionTable<RbpfMotionInputOptions>& RbpfMotionInputOptionsTable() {
  using O = RbpfMotionInputOptions;
  static const core::OptionTable<O> table = {
      core::Enum("source", &O::source, MotionSourceNames(),
                 "motion input: the log's odometry, the front-end's trajectory, or the odometry "
                 "checked by it"),
      Number("front_end_gate_chi2", &O::front_end_gate_chi2, "", AtLeast(0),
             "\"checked\": the front-end's motion replaces a step beyond this of the odometry's"),
  };
  return table;
}

const core::OptionTable<RbpfStreamingOptions>& RbpfStreamingOptionsTable() {
  using O = RbpfStreamingOptions;
  static const core::OptionTable<O> table = {
      Number("submap_lag_steps", &O::submap_lag_steps, "", AtLeast(0),
             "a streamed scan is sent once this many processed scans followed it"),
  };
  return table;
}

}  // namespace

absl::Status RbpfFilterOptions::Validate() const {
  return core::ValidateOptions(*this, RbpfFilterOptionsTable());
}
absl::Status RbpfProcessingOptions::Validate() const {
  return core::ValidateOptions(*this, RbpfProcessingOptionsTable());
}
absl::Status RbpfMotionModelOptions::Validate() const {
  return core::ValidateOptions(*this, RbpfMotionModelOptionsTable());
}
absl::Status RbpfMapOptions::Validate() const {
  if (absl::Status s = core::ValidateOptions(*this, RbpfMapOptionsTable()); !s.ok()) return s;
  if (!(usable_range_m > min_range_m))
    return absl::InvalidArgumentError("usable_range_m: must exceed min_range_m");
  return absl::OkStatus();
}
absl::Status RbpfLikelihoodOptions::Validate() const {
  return core::ValidateOptions(*this, RbpfLikelihoodOptionsTable());
}
absl::Status RbpfMatcherOptions::Validate() const {
  return core::ValidateOptions(*this, RbpfMatcherOptionsTable());
}
absl::Status RbpfOdometryCheckOptions::Validate() const {
  return core::ValidateOptions(*this, RbpfOdometryCheckOptionsTable());
}
absl::Status RbpfProposalOptions::Validate() const {
  return core::ValidateOptions(*this, RbpfProposalOptionsTable());
}
absl::Status RbpfMotionInputOptions::Validate() const {
  return core::ValidateOptions(*this, RbpfMotionInputOptionsTable());
}
absl::Status RbpfStreamingOptions::Validate() const {
  return core::ValidateOptions(*this, RbpfStreamingOptionsTable());
}

const core::OptionTable<RbpfOptions>& RbpfOptionsTable() {
  using O = RbpfOptions;
  static const core::OptionTable<O> table = {
      Nested("filter", &O::filter, &RbpfFilterOptionsTable),
      Nested("processing", &O::processing, &RbpfProcessingOptionsTable),
      Nested("motion_model", &O::motion_model, &RbpfMotionModelOptionsTable),
      Nested("map", &O::map, &RbpfMapOptionsTable),
      Nested("likelihood", &O::likelihood, &RbpfLikelihoodOptionsTable),
      Nested("matcher", &O::matcher, &RbpfMatcherOptionsTable),
      Nested("odometry_check", &O::odometry_check, &RbpfOdometryCheckOptionsTable),
      Nested("proposal", &O::proposal, &RbpfProposalOptionsTable),
      Nested("motion_input", &O::motion_input, &RbpfMotionInputOptionsTable),
      Nested("streaming", &O::streaming, &RbpfStreamingOptionsTable),
  };
  return table;
}

absl::Status RbpfOptions::Validate() const {
  return core::ValidateOptions(*this, RbpfOptionsTable());
}

absl::StatusOr<RbpfOptions> RbpfOptionsFromJson(const std::string& json_text,
                                                const std::string& source) {
  return core::OptionsFromJson(json_text, source, RbpfOptionsTable());
}

absl::StatusOr<RbpfOptions> LoadRbpfOptions(const std::string& path) {
  return core::LoadOptions(path, RbpfOptionsTable());
}

std::string RbpfOptionsToJson(const RbpfOptions& options) {
  return core::OptionsToJson(options, RbpfOptionsTable());
}

}  // namespace adit::frontend
