#include "core/matching/ceres_scan_matcher.h"

#include <algorithm>
#include <cmath>
#include <memory>

#include <Eigen/Eigenvalues>
#include <ceres/ceres.h>
#include <ceres/cubic_interpolation.h>

namespace adit::core {

namespace {

// ceres grid adapter: the correspondence cost 1 − p of each cell, rows = y, cols = x; cells
// outside the grid cost as much as unknown ones.
class CostGrid {
 public:
  enum { DATA_DIMENSION = 1 };
  explicit CostGrid(const ProbabilityGrid& grid)
      : grid_(grid), table_(CellValueToProbabilityTable().data()) {}
  void GetValue(int row, int col, double* f) const {
    const uint16_t v = (unsigned(col) < unsigned(grid_.width()) &&
                        unsigned(row) < unsigned(grid_.height()))
                           ? grid_.cells()[size_t(row) * size_t(grid_.width()) + size_t(col)]
                           : kUnknownCell;
    *f = 1.0 - double(table_[v]);
  }

 private:
  const ProbabilityGrid& grid_;
  const float* table_;
};

class OccupiedSpaceCost {
 public:
  OccupiedSpaceCost(double scale, const PointCloud2& points, const ProbabilityGrid& grid,
                    const ceres::BiCubicInterpolator<CostGrid>& interpolator)
      : scale_(scale), points_(points), interpolator_(interpolator),
        inv_res_(1.0 / grid.resolution_m()), origin_(grid.geometry().origin_m) {}

  template <typename T>
  bool operator()(const T* const pose, T* residual) const {
    const T c = ceres::cos(pose[2]), s = ceres::sin(pose[2]);
    for (size_t i = 0; i < points_.size(); ++i) {
      const T px = T(double(points_[i].x())), py = T(double(points_[i].y()));
      const T wx = c * px - s * py + pose[0];
      const T wy = s * px + c * py + pose[1];
      // Cell centres at integer coordinates.
      const T col = (wx - origin_.x()) * inv_res_ - 0.5;
      const T row = (wy - origin_.y()) * inv_res_ - 0.5;
      T cost;
      interpolator_.Evaluate(row, col, &cost);
      residual[i] = scale_ * cost;
    }
    return true;
  }

 private:
  double scale_;
  const PointCloud2& points_;
  const ceres::BiCubicInterpolator<CostGrid>& interpolator_;
  double inv_res_;
  Eigen::Vector2d origin_;
};

class PriorCost {
 public:
  PriorCost(const Eigen::Vector2d& t, double theta, double wt, double wr)
      : t_(t), theta_(theta), wt_(wt), wr_(wr) {}
  template <typename T>
  bool operator()(const T* const pose, T* residual) const {
    residual[0] = wt_ * (pose[0] - t_.x());
    residual[1] = wt_ * (pose[1] - t_.y());
    // Angle difference wrapped to (-pi, pi].
    T d = pose[2] - theta_;
    const double two_pi = 2.0 * M_PI;
    double dv;
    if constexpr (std::is_same_v<T, double>) {
      dv = d;
    } else {
      dv = d.a;
    }
    const double wrap = std::round(dv / two_pi) * two_pi;
    residual[2] = wr_ * (d - wrap);
    return true;
  }

 private:
  Eigen::Vector2d t_;
  double theta_, wt_, wr_;
};

}  // namespace

Eigen::Matrix3d ClampCovariance(const Eigen::Matrix3d& covariance, double min_sigma_t,
                                double max_sigma_t, double min_sigma_r, double max_sigma_r) {
  Eigen::Matrix3d c = 0.5 * (covariance + covariance.transpose());
  if (!c.allFinite()) c = Eigen::Matrix3d::Identity();
  // Normalise so that the lower bounds are 1 in every coordinate, clamp the eigenvalues from
  // below (and from above at the largest ratio), then cap the variances by row/column scaling.
  const Eigen::Vector3d s(1.0 / min_sigma_t, 1.0 / min_sigma_t, 1.0 / min_sigma_r);
  const Eigen::Matrix3d n = s.asDiagonal() * c * s.asDiagonal();
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(n);
  const double max_ratio =
      std::max(max_sigma_t / min_sigma_t, max_sigma_r / min_sigma_r);
  Eigen::Vector3d ev = eig.eigenvalues();
  for (int i = 0; i < 3; ++i) ev[i] = std::clamp(ev[i], 1.0, max_ratio * max_ratio);
  Eigen::Matrix3d clamped = eig.eigenvectors() * ev.asDiagonal() * eig.eigenvectors().transpose();
  clamped = s.cwiseInverse().asDiagonal() * clamped * s.cwiseInverse().asDiagonal();
  const Eigen::Vector3d max_var(max_sigma_t * max_sigma_t, max_sigma_t * max_sigma_t,
                                max_sigma_r * max_sigma_r);
  Eigen::Vector3d scale;
  for (int i = 0; i < 3; ++i) {
    scale[i] = clamped(i, i) > max_var[i] ? std::sqrt(max_var[i] / clamped(i, i)) : 1.0;
  }
  clamped = scale.asDiagonal() * clamped * scale.asDiagonal();
  return 0.5 * (clamped + clamped.transpose());
}

void CeresScanMatcher::Evaluate(const ProbabilityGrid& grid, const PointCloud2& points,
                                const Pose2& pose, double* score,
                                Eigen::Matrix3d* covariance) const {
  const CostGrid cost_grid(grid);
  const ceres::BiCubicInterpolator<CostGrid> interp(cost_grid);
  const double inv_res = 1.0 / grid.resolution_m();
  const Eigen::Vector2d origin = grid.geometry().origin_m;
  const double c = std::cos(pose.theta()), s = std::sin(pose.theta());
  Eigen::Matrix3d h = Eigen::Matrix3d::Zero();
  double sum_cost = 0, sum_cost2 = 0;
  for (const Point2& p : points) {
    const double px = p.x(), py = p.y();
    const double wx = c * px - s * py + pose.x(), wy = s * px + c * py + pose.y();
    double f, dfdr, dfdc;
    interp.Evaluate((wy - origin.y()) * inv_res - 0.5, (wx - origin.x()) * inv_res - 0.5, &f,
                    &dfdr, &dfdc);
    sum_cost += f;
    sum_cost2 += f * f;
    // d cost / d (x, y, θ)
    const Eigen::Vector3d j(dfdc * inv_res, dfdr * inv_res,
                            (dfdc * (-s * px - c * py) + dfdr * (c * px - s * py)) * inv_res);
    h += j * j.transpose();
  }
  const double n = double(std::max<size_t>(points.size(), 1));
  *score = 1.0 - sum_cost / n;
  if (covariance != nullptr) {
    const double dof = std::max(1.0, n - 3.0);
    const double sigma2 = std::max(sum_cost2 / dof, 1e-4);
    // Gauss-Newton covariance σ² H⁻¹ of the occupied-space term; a weak regulariser at the
    // upper bounds keeps degenerate directions (a corridor's axis) finite.
    Eigen::Matrix3d info = h / sigma2;
    info += Eigen::Vector3d(1.0 / std::pow(options_.max_sigma_translation_m, 2),
                            1.0 / std::pow(options_.max_sigma_translation_m, 2),
                            1.0 / std::pow(options_.max_sigma_rotation_rad, 2))
                .asDiagonal();
    const Eigen::Matrix3d cov = info.inverse() * options_.covariance_inflation;
    *covariance = ClampCovariance(cov, options_.min_sigma_translation_m,
                                  options_.max_sigma_translation_m,
                                  options_.min_sigma_rotation_rad,
                                  options_.max_sigma_rotation_rad);
  }
}

bool CeresScanMatcher::Match(const ProbabilityGrid& grid, const PointCloud2& points,
                             const Pose2& initial, const Eigen::Vector2d& prior_translation,
                             double prior_rotation_rad, ScanMatchResult* result) const {
  if (points.empty() || grid.empty()) return false;
  const CostGrid cost_grid(grid);
  const ceres::BiCubicInterpolator<CostGrid> interp(cost_grid);
  double pose[3] = {initial.x(), initial.y(), initial.theta()};
  ceres::Problem::Options problem_options;
  problem_options.cost_function_ownership = ceres::TAKE_OWNERSHIP;
  ceres::Problem problem(problem_options);
  auto* occupied = new ceres::AutoDiffCostFunction<OccupiedSpaceCost, ceres::DYNAMIC, 3>(
      new OccupiedSpaceCost(options_.occupied_space_weight / std::sqrt(double(points.size())),
                            points, grid, interp),
      int(points.size()));
  problem.AddResidualBlock(occupied, nullptr, pose);
  problem.AddResidualBlock(
      new ceres::AutoDiffCostFunction<PriorCost, 3, 3>(
          new PriorCost(prior_translation, prior_rotation_rad, options_.translation_weight,
                        options_.rotation_weight)),
      nullptr, pose);
  ceres::Solver::Options solver_options;
  solver_options.linear_solver_type = ceres::DENSE_QR;
  solver_options.max_num_iterations = options_.max_iterations;
  solver_options.num_threads = 1;
  solver_options.logging_type = ceres::SILENT;
  solver_options.minimizer_progress_to_stdout = false;
  solver_options.use_nonmonotonic_steps = false;
  ceres::Solver::Summary summary;
  ceres::Solve(solver_options, &problem, &summary);
  result->pose = Pose2(pose[0], pose[1], pose[2]);
  result->iterations = int(summary.iterations.size());
  result->converged = summary.termination_type == ceres::CONVERGENCE;
  Evaluate(grid, points, result->pose, &result->score, &result->covariance);
  return true;
}

}  // namespace adit::core
