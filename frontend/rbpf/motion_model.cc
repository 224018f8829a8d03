#include "frontend/rbpf/motion_model.h"

#include <algorithm>
#include <cmath>
#include <numbers>

namespace adit::frontend {

Eigen::Vector3d MotionModel::Sigma(const core::Pose2& u) const {
  const double dx = std::abs(u.x()), dy = std::abs(u.y()), dth = std::abs(u.theta());
  const RbpfOptions& o = options_;
  return {std::max(o.min_sigma_m, o.srr * dx + o.srt * dth + o.sxy * dy),
          std::max(o.min_sigma_m, o.srr * dy + o.srt * dth + o.sxy * dx),
          std::max(o.min_sigma_rad, o.str * std::hypot(dx, dy) + o.stt * dth)};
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
  const core::Pose2 delta = previous.between(x);
  const Eigen::Vector3d e(delta.x() - u.x(), delta.y() - u.y(),
                          core::NormalizeAngle(delta.theta() - u.theta()));
  const Eigen::Vector3d z = e.cwiseQuotient(sigma);
  return -0.5 * z.squaredNorm() - std::log(sigma.prod()) - 1.5 * std::log(2 * std::numbers::pi);
}

}  // namespace adit::frontend
