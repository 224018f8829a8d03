// Options of the Rao-Blackwellized particle-filter mapper (frontend/rbpf/rbpf_mapper.h), with
// defaults, validation and JSON loading in the format of the front-end's configuration
// (config/rbpf.json; unknown keys are rejected, absent keys keep their defaults). Per-log facts
// (beam count, field of view, no-return value, laser mount offset) come from each scan.
// Sources: seed 000 (Grisetti, Stachniss, Burgard, "Improved Techniques for Grid Mapping with
// Rao-Blackwellized Particle Filters", T-RO 2007) and the defaults of its implementation,
// GMapping (srr/srt/str/stt, linearUpdate/angularUpdate, the tempered likelihood "ogain").
// Thread-safety: plain value type.
#pragma once

#include <cstdint>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace adit::core {
template <typename T>
class OptionTable;
}  // namespace adit::core

namespace adit::frontend {

// Where a processed scan's motion input comes from (RbpfOptions::motion_input.source; in JSON
// "odometry", "front_end", "checked").
enum class MotionSource { kOdometry, kFrontEnd, kChecked };
const char* MotionSourceName(MotionSource source);

struct RbpfFilterOptions {
  // Filter.
  int particles = 30;
  int64_t seed = 1;        // the whole run is a deterministic function of the log and the seed
  int threads = 2;         // per-particle work on a pool (results do not depend on it)

  // Improved proposal (seed 000 eq. 7-8, scan matching + K samples around the mode); false =
  // the plain odometry proposal (sample the motion model, weight by the scan likelihood).
  bool improved_proposal = true;

  // Resample only when N_eff < resample_threshold · N (seed 000 §4: N/2); false = every step.
  bool adaptive_resampling = true;
  double resample_threshold = 0.5;

  absl::Status Validate() const;
};

struct RbpfProcessingOptions {
  // A scan is processed only after the robot moved >= linear_update_m or turned
  // >= angular_update_rad since the last processed one (GMapping's linearUpdate/angularUpdate);
  // the poses of the other scans follow from the odometry. The first scan is always processed.
  double linear_update_m = 0.5;
  double angular_update_rad = 0.25;

  // A scan between two processed ones gets the blend of the odometry forward from the one before
  // and back from the one after (weighted by the odometry path); false = forward only.
  bool interpolate_between_processed = true;

  // The shape of the path between two processed scans (the increments the blend composes):
  // the front-end's local trajectory when one ran (motion_input.source "checked" or "front_end"), else
  // the motion input. It moves no particle, only the poses of the scans in between. Measured
  // (seed 1): intel 0.0260 -> 0.0238 m, aces 0.0548 -> 0.0486 m, fr079 0.0407 -> 0.0341 m;
  // rotation 0.69-1.05° -> 0.31-0.45° (docs/results.md "Particle-filter mapping").
  bool interpolate_with_front_end = true;

  absl::Status Validate() const;
};

struct RbpfMotionModelOptions {
  // Odometry motion model (GMapping's MotionModel): standard deviations of the relative motion
  // (dx, dy, dθ) in the robot frame, linear in the commanded motion:
  //   σ_x = srr |dx| + srt |dθ| + sxy |dy|,  σ_y = srr |dy| + srt |dθ| + sxy |dx|,
  //   σ_θ = str ‖(dx, dy)‖ + stt |dθ|, each at least min_sigma_*.
  double srr = 0.1;   // m per m
  double srt = 0.2;   // m per rad
  double str = 0.1;   // rad per m
  double stt = 0.2;   // rad per rad
  double sxy = 0.03;  // m per m (sideways)
  double min_sigma_m = 0.005;
  double min_sigma_rad = 0.002;

  absl::Status Validate() const;
};

struct RbpfMapOptions {
  // Map (log-odds occupancy, copy-on-write tiles).
  double resolution_m = 0.05;
  double hit_probability = 0.7;   // p(occ | end point in cell)
  double miss_probability = 0.4;  // p(occ | ray crosses cell)
  double min_range_m = 0.1;

  // Returns beyond it are cut there and insert free space only (GMapping's maxUrange).
  double usable_range_m = 30;

  absl::Status Validate() const;
};

struct RbpfLikelihoodOptions {
  // Scan likelihood (GMapping's likelihoodAndScore): per beam end point, the nearest occupied
  // cell centre within ±likelihood.kernel_cells cells at distance d gives log p = -d² / (2 σ²); no
  // occupied cell gives -likelihood.no_hit_penalty. Every likelihood.beam_step-th return is used.
  double sigma_m = 0.05;
  double no_hit_penalty = 1.5;
  int kernel_cells = 1;
  int beam_step = 1;

  // The scan's log-likelihood is divided by this before it enters the proposal and the weights
  // (GMapping divides by ogain = 3 times N): beams are not independent, and an untempered
  // product of 180 beams makes one particle take all the weight in a few steps.
  double temperature = 20;

  // The same for the likelihood inside the proposal's Gaussian (eq. 7-8); 1 = the scan's own
  // likelihood (GMapping tempers the weights only).
  double proposal_temperature = 1;

  absl::Status Validate() const;
};

struct RbpfMatcherOptions {
  // Scan matcher (hill climbing on the likelihood, GMapping's ScanMatcher::optimize): moves of
  // ±linear/±angular step, halved `match_refinements` times.
  double linear_step_m = 0.05;
  double angular_step_rad = 0.05;
  int refinements = 5;

  // Also climb from the particle's previous pose (no motion) and keep the likelier mode:
  // robust to odometry that is wrong, at twice the matching cost.
  bool from_previous_pose = false;

  // Below this fraction of beams with an occupied cell in their kernel at the mode, matching
  // failed and the particle falls back to the motion model.
  double min_match_fraction = 0.3;

  absl::Status Validate() const;
};

struct RbpfOdometryCheckOptions {
  // The odometry check (as the front-end's, docs/design.md "Every match checked against the odometry";
  // fr079's odometry reports forward motion while the robot reverses and loses up to half of
  // some turns). Per particle and processed scan, three alternatives to the odometry's motion:
  // its translation, none (slip) and reversed (a lost sign), each with the rotation that
  // explains the scan best within ±odometry_check.rotation_window_rad of the odometry's (a sweep in
  // odometry_check.rotation_step_rad steps on every 4th beam). The odometry is doubted when the match
  // from its prediction failed (matcher.min_match_fraction), lies beyond odometry_check.gate_chi2 of it
  // (squared Mahalanobis distance under the motion model's Gaussian; 16.27 = 99.9 % for 3 DoF),
  // the particle's previous mode overrode the odometry, or an alternative's start already
  // explains the scan better than that match by the margin. Then the matcher also climbs from
  // the alternatives, and one replaces the odometry's match only when its log-likelihood beats
  // it by odometry_check.override_margin per beam and the weight would prefer it (the likelihood
  // tempered as in the weights × the motion density); among those,
  // the largest such weight wins. Every log gets the same check: nothing in it depends on the
  // laser, its beam count or the robot.
  bool enabled = true;
  double gate_chi2 = 16.27;
  double rotation_window_rad = 0.35;
  double rotation_step_rad = 0.025;
  double override_margin = 0.2;  // nats per beam

  // false: an alternative needs only the margin (and, when the odometry's match failed, only to
  // pass matcher.min_match_fraction); with the motion model's outlier mixture (a rejected variant) this
  // mapped fr079 seed 1 to 0.048 m but folded aces seed 1 (0.50 m).
  bool override_needs_weight = true;

  absl::Status Validate() const;
};

struct RbpfProposalOptions {
  // K samples uniformly in ±(window) around the mode (seed 000 §4: K = 10).
  int samples = 10;
  double window_m = 0.05;
  double window_rad = 0.02;

  absl::Status Validate() const;
};

struct RbpfMotionInputOptions {
  // Where a processed scan's motion input comes from (ComputeMotionInput,
  // frontend/rbpf/motion_input.h). "odometry": the log's odometry (GMapping's input).
  // "front_end": the front-end's local trajectory (LocalSlam, the scan-to-submap matching of
  // `adit run`, run over every scan before the filter; processed scans are then chosen by its
  // motion, so a log without odometry works too). "checked" (the default): the odometry, except
  // for a step between two processed scans whose front-end motion lies beyond
  // motion_input.front_end_gate_chi2 of the odometry's (squared Mahalanobis distance under the motion
  // model's Gaussian; 4.0 ≈ 2 σ in 3 DoF): that step's motion, and the poses of the scans
  // within it, are the front-end's. Measured (docs/results.md "Particle-filter mapping", 6-seed means,
  // odometry with the once-per-scan check, a rejected variant, -> checked): fr079 0.209 ->
  // 0.040 m, intel 0.031 -> 0.025 m,
  // aces 0.068 -> 0.058 m. "front_end" (seeds 1-3): fr079 0.034 m, aces 0.041 m, but intel
  // 0.049 m (the front-end's slow rotation drift, which the filter then follows).
  MotionSource source = MotionSource::kChecked;
  double front_end_gate_chi2 = 4.0;

  absl::Status Validate() const;
};

struct RbpfStreamingOptions {
  // Submaps streamed to a map server (`adit rbpf --server`, RbpfSubmapStreamer): a scan is sent
  // once this many processed scans followed it, with its pose on the best particle's path at
  // that time (resampling may still revise younger poses; a sent submap is never revised).
  int submap_lag_steps = 30;

  absl::Status Validate() const;
};

struct RbpfOptions {
  RbpfFilterOptions filter;
  RbpfProcessingOptions processing;
  RbpfMotionModelOptions motion_model;
  RbpfMapOptions map;
  RbpfLikelihoodOptions likelihood;
  RbpfMatcherOptions matcher;
  RbpfOdometryCheckOptions odometry_check;
  RbpfProposalOptions proposal;
  RbpfMotionInputOptions motion_input;
  RbpfStreamingOptions streaming;

  // InvalidArgument naming the first bad field by its path ("map.resolution_m: ...").
  absl::Status Validate() const;
};

// The table of the keys, units, ranges and explanations (core/options_table.h).
const core::OptionTable<RbpfOptions>& RbpfOptionsTable();

// Reads a JSON object of RbpfOptions fields; errors name `source` and the key.
absl::StatusOr<RbpfOptions> RbpfOptionsFromJson(const std::string& json_text, const std::string& source);
absl::StatusOr<RbpfOptions> LoadRbpfOptions(const std::string& path);
// All fields as a JSON object (2-space indented); RbpfOptionsFromJson reads it back.
std::string RbpfOptionsToJson(const RbpfOptions& options);

}  // namespace adit::frontend
