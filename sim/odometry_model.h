// Simulated wheel odometry: true robot motion in, the odometry a robot would report out.
//
// OdometryModel: the odometry motion model of Thrun, Burgard & Fox, Probabilistic Robotics
// (2005) §5.4, Table 5.6 (sample_motion_model_odometry). Each true increment between two odometry
// readings is split into rot1 (turn towards the direction of travel), trans, rot2; each part gets
// zero-mean Gaussian noise with variance
//   rot1, rot2: alpha1 · rot² + alpha2 · trans²      trans: alpha3 · trans² + alpha4 · (rot1² + rot2²)
// plus a systematic bias, as real odometry has (wheel radius and wheel-base errors):
//   trans · trans_scale, and heading_drift_rad_per_m · trans added to rot2.
// Backward motion (the increment's x < 0) is decomposed with a negative trans. The reported pose
// starts at `start` and integrates the noisy increments.
//
// AxisDriftOdometry: the simpler per-axis model the front-end and loop-closure tests use:
//   x' = x · scale_x + (sigma_x_m + sigma_x_per_m · d) · n1,  y' = y + sigma_y_per_m · d · n2,
//   θ' = θ · scale_theta + sigma_theta_rad · n3 + bias_theta_rad        (d = |translation|).
// Thread-safety: each model holds its random engine: one thread at a time.
#pragma once

#include <cstdint>
#include <numbers>
#include <random>

#include "absl/status/status.h"
#include "core/pose2.h"

namespace adit::sim {

struct OdometryModelOptions {
  // Variances per squared unit (rad²/rad², rad²/m², m²/m², m²/rad²), per odometry reading: the
  // noise of a distance D driven in steps of d has variance ∝ D · d, so it depends on the
  // reading rate (the defaults are for 20 Hz at 0.5 m/s, d = 2.5 cm: about 1.6 cm and 0.4° of
  // random error per √m, 3.6° per 90° turn).
  double alpha1 = 0.02;
  double alpha2 = 0.002;
  double alpha3 = 0.01;
  double alpha4 = 0.0001;
  // Systematic errors of a slightly miscalibrated robot: 1 % long, 0.2° per metre to the left
  // (odometry alone is then metres off after a 140 m route, as on real logs).
  double trans_scale = 1.01;
  double heading_drift_rad_per_m = 0.2 * std::numbers::pi / 180;
  uint64_t seed = 1;

  // InvalidArgument naming the field.
  absl::Status Validate() const;
};

class OdometryModel {
 public:
  OdometryModel(const OdometryModelOptions& options, const core::Pose2& start);

  // Advances by the true increment (base at the previous reading -> base now, in the previous
  // base frame); returns the new odometry pose.
  const core::Pose2& Step(const core::Pose2& true_increment);
  const core::Pose2& pose() const { return pose_; }

  // The noisy increment for a true one (what Step composes), exposed for tests.
  core::Pose2 SampleIncrement(const core::Pose2& true_increment);

 private:
  double Gaussian(double variance);

  OdometryModelOptions options_;
  std::mt19937_64 rng_;
  core::Pose2 pose_;
};

struct AxisDriftOptions {
  double scale_x = 1.0;
  double sigma_x_m = 0.0;
  double sigma_x_per_m = 0.0;
  double sigma_y_per_m = 0.0;  // 0: no lateral noise (and no random number drawn for it)
  double scale_theta = 1.0;
  double sigma_theta_rad = 0.0;
  double bias_theta_rad = 0.0;
  uint64_t seed = 1;
};

class AxisDriftOdometry {
 public:
  explicit AxisDriftOdometry(const AxisDriftOptions& options) : options_(options), rng_(options.seed) {}
  core::Pose2 NoisyIncrement(const core::Pose2& true_increment);

 private:
  AxisDriftOptions options_;
  std::mt19937_64 rng_;
  std::normal_distribution<double> n01_{0.0, 1.0};
};

}  // namespace adit::sim
