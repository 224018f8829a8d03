#include "frontend/rbpf/scan_likelihood.h"

#include <cmath>
#include <limits>

namespace adit::frontend {

ScanScore ScanLikelihood::Evaluate(const core::TiledOccupancyGrid& map, const core::Pose2& map_from_robot,
                                   const core::PointCloud2& points) const {
  ScanScore score;
  if (points.empty()) return score;
  const double c = std::cos(map_from_robot.theta()), s = std::sin(map_from_robot.theta());
  const double tx = map_from_robot.x(), ty = map_from_robot.y();
  const double res = map.resolution_m();
  const double inv_two_sigma2 = 0.5 / (options_.likelihood.sigma_m * options_.likelihood.sigma_m);
  const int k = options_.likelihood.kernel_cells;
  int hits = 0;
  double sum = 0;
  for (const core::Point2& p : points) {
    const double wx = tx + c * p.x() - s * p.y(), wy = ty + s * p.x() + c * p.y();
    const Eigen::Array2i cell = map.CellOf({wx, wy});
    double best_d2 = std::numeric_limits<double>::infinity();
    for (int dy = -k; dy <= k; ++dy) {
      for (int dx = -k; dx <= k; ++dx) {
        const int x = cell.x() + dx, y = cell.y() + dy;
        if (map.LogOdds(x, y) <= 0.f) continue;
        const double ex = (x + 0.5) * res - wx, ey = (y + 0.5) * res - wy;
        best_d2 = std::min(best_d2, ex * ex + ey * ey);
      }
    }
    if (std::isfinite(best_d2)) {
      ++hits;
      sum -= best_d2 * inv_two_sigma2;
    } else {
      sum -= options_.likelihood.no_hit_penalty;
    }
  }
  score.log_likelihood = sum;
  score.hit_fraction = double(hits) / double(points.size());
  return score;
}

core::Pose2 ScanLikelihood::Match(const core::TiledOccupancyGrid& map, const core::Pose2& start,
                                  const core::PointCloud2& points, ScanScore* score) const {
  core::Pose2 best = start;
  ScanScore best_score = Evaluate(map, best, points);
  double step_m = options_.matcher.linear_step_m, step_rad = options_.matcher.angular_step_rad;
  constexpr int kMaxClimbs = 100;  // per step size; a bound, never reached on real scans
  for (int refinement = 0; refinement <= options_.matcher.refinements; ++refinement) {
    for (int climb = 0; climb < kMaxClimbs; ++climb) {
      const core::Pose2 moves[6] = {
          {best.x() + step_m, best.y(), best.theta()}, {best.x() - step_m, best.y(), best.theta()},
          {best.x(), best.y() + step_m, best.theta()}, {best.x(), best.y() - step_m, best.theta()},
          {best.x(), best.y(), best.theta() + step_rad}, {best.x(), best.y(), best.theta() - step_rad}};
      int chosen = -1;
      ScanScore chosen_score = best_score;
      for (int m = 0; m < 6; ++m) {
        const ScanScore s = Evaluate(map, moves[m], points);
        if (s.log_likelihood > chosen_score.log_likelihood) chosen = m, chosen_score = s;
      }
      if (chosen < 0) break;
      best = moves[chosen];
      best_score = chosen_score;
    }
    step_m *= 0.5;
    step_rad *= 0.5;
  }
  if (score != nullptr) *score = best_score;
  return best;
}

}  // namespace adit::frontend
