// Absolute trajectory error (ATE) and relative pose error (RPE) of an estimated trajectory
// against ground truth (Sturm et al. 2012, the TUM RGB-D benchmark's definitions, in SE(2)).
// Poses are matched by timestamp: each estimated pose takes the ground-truth pose of the nearest
// timestamp within time_tolerance_s (others are counted as unmatched). The estimate is aligned
// to the truth with the rigid transform (rotation + translation, no scale) minimising the sum of
// squared position errors: Umeyama 1991 / Horn 1987 in 2-D, closed form (the rotation angle is
// atan2 of the cross/dot sums of the centred point sets). Then
//   ATE: rmse_m, mean_m, median_m, max_m of |aligned estimated position - true position|;
//   RPE: over pairs of matched poses (i, j), j the first pose at least rpe_delta_s after i
//        (rpe_delta_s = 0: consecutive poses), the error E = (T_i⁻¹ T_j)⁻¹ (E_i⁻¹ E_j) of the
//        relative motion: rpe_trans_m = RMSE of |E.t|, rpe_rot_deg = RMSE of |E.θ|
//        (independent of the alignment).
// Thread-safety: pure functions.
#pragma once

#include <cstdint>
#include <vector>

#include "absl/status/statusor.h"
#include "core/pose2.h"

namespace adit::core {

struct AteOptions {
  double time_tolerance_s = 1e-3;
  double rpe_delta_s = 1.0;
};

struct AteResult {
  int64_t matched = 0;     // estimated poses with a ground-truth pose
  int64_t unmatched = 0;   // estimated poses without one
  double rmse_m = 0, mean_m = 0, median_m = 0, max_m = 0;
  int64_t rpe_pairs = 0;
  double rpe_trans_m = 0, rpe_rot_deg = 0;
  Pose2 truth_from_estimate;  // the alignment
};

// The rigid transform T minimising Σ |T · source_i - target_i|² (same-size, non-empty sets).
Pose2 AlignRigid2D(const std::vector<Eigen::Vector2d>& source, const std::vector<Eigen::Vector2d>& target);

// InvalidArgument when fewer than 2 poses match (or an option is invalid).
absl::StatusOr<AteResult> EvaluateAte(const std::vector<TimedPose2>& estimate,
                                      const std::vector<TimedPose2>& truth,
                                      const AteOptions& options = {});

}  // namespace adit::core
