// The scoring of bench/join_bench: whether robots that the map joined are joined in the right
// place, against ground truth (the corrected poses of the log they were cut from).
// The join is judged where it matters, where the robots meet: over every pair of poses (i of
// robot a, j of robot b) whose true positions lie within near_m of each other, the error of the
// estimated relative pose against the true one, E = (T_i⁻¹·T_j)⁻¹ · (X_i⁻¹·X_j) (the relations
// metric restricted to the pairs across the join); its mean |translation| and mean |rotation|.
// (A fit of each robot's whole trajectory to the truth would blame the join for a robot's own
// distortion: on several of these logs one robot's own error is ~1 m.) Robots that never come
// within near_m of each other have no such pair: the error is then that of the two robots' rigid
// fits to the truth (core/ate.h's alignment, truth_from_a⁻¹ · truth_from_b), its rotation and the
// RMS over both robots' positions p of |truth_from_a · p − truth_from_b · p|.
// A join is wrong when the translation error exceeds max_m (0.5 m) or the rotation max_deg (2°).
// Thread-safety: pure functions.
#pragma once

#include <cstdint>
#include <vector>

#include "core/pose2.h"

namespace adit::bench {

struct JoinError {
  double trans_m = 0;  // mean |E.t| over the near pairs (or the fits' RMS displacement)
  double rot_deg = 0;  // mean |E.θ| (or the fits' rotation), degrees
  int64_t pairs = 0;   // near pairs (0: judged by the fits)
};

// One robot's poses: estimated (in its component's map frame) and true, index by index.
struct ScoredTrajectory {
  std::vector<core::Pose2> estimate;
  std::vector<core::Pose2> truth;
};

// The fits' error (see the header).
JoinError FitJoinError(const core::Pose2& truth_from_a, const core::Pose2& truth_from_b,
                       const std::vector<Eigen::Vector2d>& positions);

// The error of the join of a and b (see the header); every pose pair is visited, so long
// trajectories should be subsampled by the caller.
JoinError ScoreJoin(const ScoredTrajectory& a, const ScoredTrajectory& b, double near_m = 10.0);

inline bool IsWrongJoin(const JoinError& e, double max_m = 0.5, double max_deg = 2.0) {
  return e.trans_m > max_m || e.rot_deg > max_deg;
}

}  // namespace adit::bench
