#include "frontend/rbpf/odometry_scan_check.h"

#include <algorithm>
#include <cmath>

#include "core/matching/correlative_scan_matcher.h"
#include "core/matching/point_cloud_filter.h"
#include "core/matching/probability_grid.h"
#include "frontend/rbpf/rbpf_mapper.h"

namespace adit::frontend {

OdometryScanCheck::OdometryScanCheck(const RbpfOptions& options)
    : options_(options), motion_(options),
      inserter_(core::ProbabilityGridInserterOptions{options.hit_probability, options.miss_probability, true}) {}

void OdometryScanCheck::Remember(int64_t scan_index, const RbpfScan& scan) {
  kept_.push_back({scan_index, scan.base_from_laser, scan.returns, scan.free_rays});
  while (kept_.size() > size_t(std::max(options_.odometry_match_scans, 1))) kept_.pop_front();
}

core::Pose2 OdometryScanCheck::Check(const core::Pose2& from, const TrajectoryNode* path, const RbpfScan& scan,
                                     const core::Pose2& u, bool* overridden) {
  *overridden = false;
  if (kept_.empty() || scan.match_points.empty()) return u;
  // The local map: the kept scans at the best particle's poses of them.
  core::ProbabilityGrid grid(options_.odometry_match_resolution_m);
  int inserted = 0;
  for (const TrajectoryNode* n = path; n != nullptr && inserted < int(kept_.size()); n = n->parent.get()) {
    const auto it = std::find_if(kept_.begin(), kept_.end(), [&](const Kept& k) { return k.scan_index == n->scan_index; });
    if (it == kept_.end()) continue;
    inserter_.Insert(n->pose * it->base_from_laser, it->returns, it->free_rays, &grid);
    ++inserted;
  }
  if (inserted == 0 || grid.empty()) return u;
  const core::FastCorrelativeScanMatcher matcher(grid, /*branch_and_bound_depth=*/4);
  const core::PointCloud2 points = core::VoxelFiltered(scan.match_points, options_.odometry_match_resolution_m);
  const core::Pose2 predicted = from * u;
  core::CorrelativeSearchWindow wide;
  wide.linear_window_m = options_.odometry_match_window_m;
  wide.angular_window_rad = options_.odometry_match_window_rad;
  wide.angular_step_rad = options_.odometry_match_angular_step_rad;
  core::FastCorrelativeScanMatcher::Scratch scratch;
  core::CorrelativeMatch best;
  if (!matcher.Match(predicted, points, wide, /*min_score=*/0.0, &best, &scratch)) return u;
  if (motion_.Mahalanobis2(best.pose, from, u) <= options_.odometry_gate_chi2) return u;
  // The best the odometry allows: its 3 σ window.
  const Eigen::Vector3d sigma = motion_.Sigma(u);
  core::CorrelativeSearchWindow near = wide;
  near.linear_window_m = std::min(wide.linear_window_m, 3 * std::max(sigma.x(), sigma.y()));
  near.angular_window_rad = std::min(wide.angular_window_rad, 3 * sigma.z());
  core::CorrelativeMatch consistent;
  const double consistent_score =
      matcher.Match(predicted, points, near, 0.0, &consistent, &scratch) ? consistent.score : 0.0;
  if (best.score <= consistent_score + options_.odometry_match_margin) return u;
  *overridden = true;
  return from.between(best.pose);
}

}  // namespace adit::frontend
