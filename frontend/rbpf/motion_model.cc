#include "frontend/rbpf/motion_model.h"

#include <algorithm>
#include <cmath>
#include <numbers>

namespace adit::frontend {

namespace {

// The offset of x from the odometry's prediction, in the previous pose's frame, over σ.
Eigen::Vector3d Normalized(const core::Pose2& x, const core::Pose2& previous, const core::Pose2& u,
                           const Eigen::Vector3d& sigma) {
  const core::Pose2 delta = previous.between(x);
  const Eigen::Vector3d e(delta.x() - u.x(), delta.y() - u.y(),
                          core::NormalizeAngle(delta.theta() - u.theta()));
  return e.cwiseQuotient(sigma);
}

}  // namespace

Eigen::Vector3d MotionModel::Sigma(const core::Pose2& u) const {
  const double dx = std::abs(u.x()), dy = std::abs(u.y()), dth = std::abs(u.theta());
  const RbpfOptions& o = options_;
  return {std::max(o.motion_model.min_sigma_m, o.motion_model.srr * dx + o.motion_model.srt * dth + o.motion_model.sxy * dy),
          std::max(o.motion_model.min_sigma_m, o.motion_model.srr * dy + o.motion_model.srt * dth + o.motion_model.sxy * dx),
          std::max(o.motion_model.min_sigma_rad, o.motion_model.str * std::hypot(dx, dy) + o.motion_model.stt * dth)};
}

core::Pose2 MotionModel::Sample(const core::Pose2& previous, const core::Pose2& u,
                                std::mt19937_64* rng) const {
  const Eigen::Vector3d sigma = Sigma(u);
  std::normal_distribution<double> normal;
  const core::Pose2 noisy(u.x() + sigma.x() * normal(*rng), u.y() + sigma.y() * normal(*rng),
                          u.theta() + sigma.z() * normal(*rng));
  return previous * noisy;
}

double MotionModel::LogDensity(const core::Pose2& x, const core::Pose2& previous,
                               const core::Pose2& u) const {
  const Eigen::Vector3d sigma = Sigma(u);
  const double z2 = Normalized(x, previous, u, sigma).squaredNorm();
  const double log_norm = -std::log(sigma.prod()) - 1.5 * std::log(2 * std::numbers::pi);
  return -0.5 * z2 + log_norm;
}

double MotionModel::Mahalanobis2(const core::Pose2& x, const core::Pose2& previous,
                                 const core::Pose2& u) const {
  return Normalized(x, previous, u, Sigma(u)).squaredNorm();
}

}  // namespace adit::frontend
