// Odometry motion model of the RBPF mapper (GMapping's MotionModel, seed 000 §3's p(x_t | x_{t-1},
// u_{t-1})): the relative motion u = odom_{t-1}⁻¹ · odom_t is perturbed in the robot frame by
// independent Gaussian noise on (dx, dy, dθ) whose standard deviations grow linearly with the
// motion (RbpfOptions srr, srt, str, stt, sxy; at least min_sigma_*). Sample draws x_t,
// LogDensity evaluates the same density (in 1 / (m² rad)), so the improved proposal can multiply
// it in; Mahalanobis2 is the squared distance of x from the odometry (the odometry check's gate).
// Thread-safety: const methods, the caller's generator.
#pragma once

#include <random>

#include <Eigen/Core>

#include "core/pose2.h"
#include "frontend/rbpf/rbpf_options.h"

namespace adit::frontend {

class MotionModel {
 public:
  explicit MotionModel(const RbpfOptions& options) : options_(options) {}

  // Standard deviations of (dx, dy, dθ) for the odometry motion u.
  Eigen::Vector3d Sigma(const core::Pose2& u) const;
  // x_{t-1} · (u ⊕ noise).
  core::Pose2 Sample(const core::Pose2& previous, const core::Pose2& u, std::mt19937_64* rng) const;
  // log p(x | previous, u).
  double LogDensity(const core::Pose2& x, const core::Pose2& previous, const core::Pose2& u) const;
  // (x's offset from previous · u)ᵀ Σ⁻¹ (…).
  double Mahalanobis2(const core::Pose2& x, const core::Pose2& previous, const core::Pose2& u) const;

 private:
  RbpfOptions options_;
};

}  // namespace adit::frontend
