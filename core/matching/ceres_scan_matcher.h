// Nonlinear scan-to-grid refinement (Hess et al. 2016 §IV.B, Cartographer's CeresScanMatcher2D):
// minimise Σ_i (w_occ/√N · (1 − P_smooth(T·p_i)))² + (w_t·(t − t_prior))² + (w_r·(θ − θ_prior))²
// over T = (x, y, θ), where P_smooth is the grid's probability interpolated bicubically
// (ceres::BiCubicInterpolator, unknown cells at kMinProbability), with Levenberg-Marquardt.
// The covariance of the result comes from the Gauss-Newton Hessian of the occupied-space term
// (plus the priors' information), scaled by the residual variance and by an inflation factor
// for correlated points, then clamped to sane bounds so it is always symmetric positive
// definite; it is large along a corridor's axis and small across it.
// Thread-safety: Match is const and reentrant.
#pragma once

#include <Eigen/Core>

#include "core/laser_scan.h"
#include "core/matching/probability_grid.h"
#include "core/pose2.h"

namespace adit::core {

struct CeresScanMatcherOptions {
  double occupied_space_weight = 1.0;
  double translation_weight = 10.0;  // prior on the translation (per metre)
  double rotation_weight = 40.0;     // prior on the rotation (per radian)
  int max_iterations = 20;
  // Covariance: Σ = inflation · σ² · H⁻¹, eigenvalues clamped to the bounds below.
  double covariance_inflation = 10.0;
  double min_sigma_translation_m = 0.005;
  double max_sigma_translation_m = 1.0;
  double min_sigma_rotation_rad = 0.001;
  double max_sigma_rotation_rad = 0.3;
};

struct ScanMatchResult {
  Pose2 pose;                         // grid_from_scan
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Identity();  // of (x, y, θ) in the grid frame
  double score = 0;                   // mean interpolated probability at `pose`
  int iterations = 0;
  bool converged = false;
};

class CeresScanMatcher {
 public:
  explicit CeresScanMatcher(const CeresScanMatcherOptions& options = {}) : options_(options) {}

  // Refines `initial` (grid_from_scan); the priors pull toward `prior_translation` and
  // `prior_rotation_rad`. Returns false only when there are no points.
  bool Match(const ProbabilityGrid& grid, const PointCloud2& points, const Pose2& initial,
             const Eigen::Vector2d& prior_translation, double prior_rotation_rad,
             ScanMatchResult* result) const;

  // Mean interpolated probability and the clamped covariance at `pose` (no optimisation).
  void Evaluate(const ProbabilityGrid& grid, const PointCloud2& points, const Pose2& pose,
                double* score, Eigen::Matrix3d* covariance) const;

  const CeresScanMatcherOptions& options() const { return options_; }

 private:
  CeresScanMatcherOptions options_;
};

// Clamps the eigenvalues of the translational 2x2 block and the rotational variance of a
// covariance to [min², max²] (keeping correlations), symmetrising it: always SPD.
Eigen::Matrix3d ClampCovariance(const Eigen::Matrix3d& covariance, double min_sigma_t,
                                double max_sigma_t, double min_sigma_r, double max_sigma_r);

}  // namespace adit::core
