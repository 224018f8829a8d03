#include "sim/odometry_model.h"

#include <cmath>
#include <numbers>

#include "absl/strings/str_cat.h"

namespace adit::sim {

absl::Status OdometryModelOptions::Validate() const {
  for (auto [field, value] : {std::pair{"alpha1", alpha1}, {"alpha2", alpha2}, {"alpha3", alpha3},
                              {"alpha4", alpha4}}) {
    if (!(value >= 0) || !std::isfinite(value)) {
      return absl::InvalidArgumentError(absl::StrCat("odometry: ", field, " must be >= 0, got ", value));
    }
  }
  if (!(trans_scale > 0) || !std::isfinite(trans_scale)) {
    return absl::InvalidArgumentError(absl::StrCat("odometry: trans_scale must be > 0, got ", trans_scale));
  }
  if (!std::isfinite(heading_drift_rad_per_m)) {
    return absl::InvalidArgumentError("odometry: heading_drift_rad_per_m must be finite");
  }
  return absl::OkStatus();
}

OdometryModel::OdometryModel(const OdometryModelOptions& options, const core::Pose2& start)
    : options_(options), rng_(options.seed), pose_(start) {}

double OdometryModel::Gaussian(double variance) {
  if (!(variance > 0)) return 0.0;
  return std::normal_distribution<double>(0.0, std::sqrt(variance))(rng_);
}

core::Pose2 OdometryModel::SampleIncrement(const core::Pose2& d) {
  double trans = d.translation().norm();
  double rot1 = 0;
  if (trans > 1e-9) {
    rot1 = std::atan2(d.y(), d.x());
    if (d.x() < 0) {  // backwards: turn towards the reverse direction, drive a negative distance
      rot1 = core::NormalizeAngle(rot1 + std::numbers::pi);
      trans = -trans;
    }
  }
  const double rot2 = core::NormalizeAngle(d.theta() - rot1);
  const OdometryModelOptions& o = options_;
  const double t2 = trans * trans;
  const double rot1_hat = rot1 + Gaussian(o.alpha1 * rot1 * rot1 + o.alpha2 * t2);
  const double trans_hat =
      trans * o.trans_scale + Gaussian(o.alpha3 * t2 + o.alpha4 * (rot1 * rot1 + rot2 * rot2));
  const double rot2_hat = rot2 + Gaussian(o.alpha1 * rot2 * rot2 + o.alpha2 * t2) +
                          o.heading_drift_rad_per_m * std::abs(trans);
  return core::Pose2(trans_hat * std::cos(rot1_hat), trans_hat * std::sin(rot1_hat),
                     rot1_hat + rot2_hat);
}

const core::Pose2& OdometryModel::Step(const core::Pose2& true_increment) {
  const core::Pose2 noisy = SampleIncrement(true_increment);
  pose_ = pose_ * noisy;
  pose_ = core::Pose2(pose_.x(), pose_.y(), core::NormalizeAngle(pose_.theta()));
  return pose_;
}

core::Pose2 AxisDriftOdometry::NoisyIncrement(const core::Pose2& d) {
  const AxisDriftOptions& o = options_;
  const double dist = d.translation().norm();
  // One constructor call, as the tests that this replaces wrote it: the order in which the
  // compiler draws the three numbers is the same as theirs, so their runs are unchanged.
  return core::Pose2(d.x() * o.scale_x + (o.sigma_x_m + o.sigma_x_per_m * dist) * n01_(rng_),
                     o.sigma_y_per_m > 0 ? d.y() + o.sigma_y_per_m * dist * n01_(rng_) : d.y(),
                     d.theta() * o.scale_theta + o.sigma_theta_rad * n01_(rng_) + o.bias_theta_rad);
}

}  // namespace adit::sim
