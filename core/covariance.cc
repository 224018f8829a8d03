#include "core/covariance.h"

#include <cmath>

#include <Eigen/Cholesky>

namespace adit::core {

bool IsSymmetricPositiveDefinite(const Eigen::Matrix3d& m, double symmetry_tol) {
  if (!m.allFinite()) return false;
  const double scale = std::max(1.0, m.cwiseAbs().maxCoeff());
  if ((m - m.transpose()).cwiseAbs().maxCoeff() > symmetry_tol * scale) return false;
  Eigen::LLT<Eigen::Matrix3d> llt(m);
  if (llt.info() != Eigen::Success) return false;
  const Eigen::Matrix3d l = llt.matrixL();
  return (l.diagonal().array() > 0).all();
}

Eigen::Matrix3d InverseSpd(const Eigen::Matrix3d& m) {
  return m.ldlt().solve(Eigen::Matrix3d::Identity());
}

Eigen::Matrix3d UpperCholesky(const Eigen::Matrix3d& m) {
  Eigen::LLT<Eigen::Matrix3d> llt(m);
  return llt.matrixU();
}

Eigen::Matrix3d DiagonalCovariance(double sx, double sy, double st) {
  return Eigen::Vector3d(sx * sx, sy * sy, st * st).asDiagonal();
}

}  // namespace adit::core
