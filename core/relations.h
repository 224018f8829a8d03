// The relations metric of Kümmerle et al. 2009, "On measuring the accuracy of SLAM algorithms"
// (Autonomous Robots 27:397-407): a `.relations` file lists relative poses δ*_ij between pairs of
// scan timestamps (`t1 t2 x y z roll pitch yaw`, one per line; only x, y, yaw are used in 2-D).
// For each relation, δ = pose(t1)⁻¹ · pose(t2) from the evaluated trajectory and the error is
// ε = δ*⁻¹ · δ; the translational error is ‖ε.translation‖ (m), the rotational |ε.θ| (deg, θ
// normalised to [-π, π)). Reported: mean and standard deviation (population, 1/N) of the absolute
// and of the squared errors, over the relations whose two timestamps are both in the trajectory.
// Timestamps are matched to the nearest trajectory time within a tolerance (1e-3 s by default:
// the relations print 6 decimals); a relation with an unmatched timestamp counts as missing.
// Thread-safety: pure functions.
#pragma once

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "core/pose2.h"

namespace adit::core {

struct Relation {
  double t1_s = 0, t2_s = 0;
  Pose2 delta;   // pose(t1)⁻¹ · pose(t2), ground truth
};

// Reads a .relations file (plain or .gz). Blank lines and '#' comments are skipped; any other
// line must hold exactly 8 finite numbers, else InvalidArgument "PATH:LINE: reason".
absl::StatusOr<std::vector<Relation>> ReadRelations(const std::string& path);

struct RelationsOptions {
  double time_tolerance_s = 1e-3;
};

struct RelationsResult {
  int64_t pairs = 0;     // relations evaluated
  int64_t missing = 0;   // relations with a timestamp not found in the trajectory
  double trans_mean_m = 0, trans_std_m = 0;          // |translational error|
  double trans2_mean_m2 = 0, trans2_std_m2 = 0;      // squared translational error
  double rot_mean_deg = 0, rot_std_deg = 0;          // |rotational error|
  double rot2_mean_deg2 = 0, rot2_std_deg2 = 0;      // squared rotational error
  double trans_max_m = 0, rot_max_deg = 0;
};

// Evaluates `trajectory` (any order; times need not be monotonic) against `relations`.
RelationsResult EvaluateRelations(const std::vector<TimedPose2>& trajectory,
                                  const std::vector<Relation>& relations,
                                  const RelationsOptions& options = {});

}  // namespace adit::core
