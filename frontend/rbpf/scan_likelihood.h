// Scan likelihood p(z | m, x) and scan matching of the RBPF mapper, evaluated directly on a
// particle's copy-on-write map (core::TiledOccupancyGrid), after GMapping's ScanMatcher:
//   per end point, the nearest occupied cell (log-odds > 0) within ±kernel_cells cells at
//   distance d contributes log p = -d² / (2 σ²), no occupied cell -no_hit_penalty;
//   the scan's log-likelihood is the sum over the used beams.
// Match() is GMapping's hill climbing from a start pose: the best of the six moves ±step in x,
// y, θ while one improves, then the steps are halved, `match_refinements` times. The particle
// maps change every step and differ between particles, so nothing is precomputed per map (a
// likelihood field or a core::ProbabilityGrid for core/matching's matchers would have to be
// rebuilt per particle and scan, which costs more than the matching itself).
// Thread-safety: const methods; the grid is only read.
#pragma once

#include "core/laser_scan.h"
#include "core/pose2.h"
#include "core/tiled_occupancy_grid.h"
#include "frontend/rbpf/rbpf_options.h"

namespace adit::frontend {

struct ScanScore {
  double log_likelihood = 0;  // untempered
  double hit_fraction = 0;    // beams with an occupied cell in their kernel
};

class ScanLikelihood {
 public:
  explicit ScanLikelihood(const RbpfOptions& options) : options_(options) {}

  // `points` in the robot frame, the robot at map_from_robot.
  ScanScore Evaluate(const core::TiledOccupancyGrid& map, const core::Pose2& map_from_robot,
                     const core::PointCloud2& points) const;
  // The local maximum of the log-likelihood reached by hill climbing from `start`.
  core::Pose2 Match(const core::TiledOccupancyGrid& map, const core::Pose2& start,
                    const core::PointCloud2& points, ScanScore* score) const;

 private:
  RbpfOptions options_;
};

}  // namespace adit::frontend
