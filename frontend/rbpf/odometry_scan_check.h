// The RBPF's once-per-scan odometry check (RbpfOptions::match_odometry; issue 11's fr079, whose
// odometry loses its sign while reversing and under-reports turns in place): before the
// particles move, the processed scan is matched once (not per particle) against a local map of
// the last odometry_match_scans processed scans, placed at the best particle's poses of them,
// with the branch-and-bound correlative matcher of core/matching (Olson 2009) in a wide window
// (±odometry_match_window_m, ±odometry_match_window_rad) around the odometry's prediction from
// the best particle's pose, and in the odometry's own window (3 σ of the motion model). When the
// wide match lies beyond odometry_gate_chi2 of the odometry (the motion model's Mahalanobis
// distance) and its score (mean probability of the points' cells) beats the odometry window's
// best by odometry_match_margin, the matched motion replaces the odometry's as the motion input
// of every particle (the motion model's Gaussian is then centred on it): the particles that
// follow the scans are no longer the ones the odometry term crushes. The same decision for all
// particles, from the scans alone: it does not depend on a particle's own map or draw.
// Thread-safety: none; the mapper's thread, between steps.
#pragma once

#include <cstdint>
#include <deque>

#include "core/laser_scan.h"
#include "core/matching/probability_grid_inserter.h"
#include "core/pose2.h"
#include "frontend/rbpf/motion_model.h"
#include "frontend/rbpf/rbpf_options.h"

namespace adit::frontend {

struct RbpfScan;
struct TrajectoryNode;

class OdometryScanCheck {
 public:
  explicit OdometryScanCheck(const RbpfOptions& options);

  // The motion input for the step: `u` (the odometry's, from the best particle's pose `from`
  // whose path ends in `path`), or the matched motion when the check overrides it (*overridden).
  core::Pose2 Check(const core::Pose2& from, const TrajectoryNode* path, const RbpfScan& scan,
                    const core::Pose2& u, bool* overridden);
  // After the step: keeps the scan for the local maps of the next ones.
  void Remember(int64_t scan_index, const RbpfScan& scan);

 private:
  struct Kept {
    int64_t scan_index = 0;
    core::Pose2 base_from_laser;
    core::PointCloud2 returns, free_rays;  // laser frame
  };
  RbpfOptions options_;
  MotionModel motion_;
  core::ProbabilityGridInserter inserter_;
  std::deque<Kept> kept_;
};

}  // namespace adit::frontend
