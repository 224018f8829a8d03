// Helpers for 3x3 covariance / information matrices of (x, y, theta).
// Thread-safety: pure functions.
#pragma once

#include <Eigen/Core>

namespace adit::core {

using Covariance3 = Eigen::Matrix3d;
using Information3 = Eigen::Matrix3d;

// True when every entry is finite, the matrix is symmetric (relative tolerance) and
// positive definite (Cholesky succeeds with positive pivots).
bool IsSymmetricPositiveDefinite(const Eigen::Matrix3d& m, double symmetry_tol = 1e-9);

// Inverse of an SPD matrix via LDLT; the caller checks IsSymmetricPositiveDefinite first.
Eigen::Matrix3d InverseSpd(const Eigen::Matrix3d& m);

// Upper-triangular U with UᵀU = m (so ‖U e‖² = eᵀ m e).
Eigen::Matrix3d UpperCholesky(const Eigen::Matrix3d& m);

// Diagonal covariance from standard deviations.
Eigen::Matrix3d DiagonalCovariance(double sigma_x_m, double sigma_y_m, double sigma_theta_rad);

}  // namespace adit::core
