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
  return {std::max(o.min_sigma_m, o.srr * dx + o.srt * dth + o.sxy * dy),
          std::max(o.min_sigma_m, o.srr * dy + o.srt * dth + o.sxy * dx),
          std::max(o.min_sigma_rad, o.str * std::hypot(dx, dy) + o.stt * dth)};
}

core::Pose2 MotionModel::Sample(const core::Pose2& previous, const core::Pose2& u,
                                std::mt19937_64* rng) const {
  Eigen::Vector3d sigma = Sigma(u);
  if (options_.odometry_outlier_probability > 0 &&
      std::uniform_real_distribution<double>(0, 1)(*rng) < options_.odometry_outlier_probability) {
    sigma *= options_.odometry_outlier_sigma_scale;
  }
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
  const double eps = options_.odometry_outlier_probability;
  if (eps <= 0) return -0.5 * z2 + log_norm;
  // log((1 − ε) N(z) + ε N(z / k) / k³), by log-sum-exp.
  const double k = options_.odometry_outlier_sigma_scale;
  const double inlier = std::log1p(-eps) - 0.5 * z2 + log_norm;
  const double outlier = std::log(eps) - 0.5 * z2 / (k * k) + log_norm - 3 * std::log(k);
  const double hi = std::max(inlier, outlier);
  return hi + std::log(std::exp(inlier - hi) + std::exp(outlier - hi));
}

double MotionModel::Mahalanobis2(const core::Pose2& x, const core::Pose2& previous,
                                 const core::Pose2& u) const {
  return Normalized(x, previous, u, Sigma(u)).squaredNorm();
}

}  // namespace adit::frontend
