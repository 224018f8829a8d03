// The relations metric of Kümmerle et al. 2009, "On measuring the accuracy of SLAM algorithms"
// (Autonomous Robots 27:397-407): a `.relations` file lists relative poses δ*_ij between pairs of
// scan timestamps (`t1 t2 x y z roll pitch yaw`, one per line; only x, y, yaw are used in 2-D).
// For each relation, δ = pose(t1)⁻¹ · pose(t2) from the evaluated trajectory and the error is
// ε = δ*⁻¹ · δ; the translational error is ‖ε.translation‖ (m), the rotational |ε.θ| (deg, θ
// normalised to [-π, π)). Reported: mean and standard deviation (population, 1/N) of the absolute
// and of the squared errors, over the relations whose two timestamps are both in the trajectory.
// Timestamps are matched to the nearest trajectory time within a tolerance (1e-3 s by default:
// the relations print 6 decimals); a relation with an unmatched timestamp counts as missing.
// Per-time-gap diagnosis: the evaluated relations are also split by their time gap |t2 − t1|
// (the file's timestamps, rounded to 1 µs) into the bins [0, 2 s), [2, 10 s), [10, 60 s) and
// [60 s, ∞) (kRelationGapEdgesS, kRelationGapBinNames), each with the same statistics of the
// absolute errors (mean, population std, max): a short-gap bin shows local (front-end) drift,
// a long-gap bin global consistency (loop closures).
// Thread-safety: pure functions.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/statusor.h"
#include "core/pose2.h"

namespace adit::core {

struct Relation {
  double t1_s = 0, t2_s = 0;
  Pose2 delta;   // pose(t1)⁻¹ · pose(t2), ground truth
};

// Reads a .relations file (plain or .gz). Blank lines and '#' comments are skipped; any other
// line must hold exactly 8 finite numbers within their ranges (core/text_fields.h: t1, t2 within
// ±1e10 s, x, y, z within ±1e6 m, roll, pitch, yaw within ±1e6 rad), else InvalidArgument
// "PATH:LINE: reason" naming the field.
absl::StatusOr<std::vector<Relation>> ReadRelations(const std::string& path);
// The same over the bytes of such a file in memory; `name` stands for the path in messages.
absl::StatusOr<std::vector<Relation>> ReadRelationsBytes(std::string name, std::string bytes);

struct RelationsOptions {
  double time_tolerance_s = 1e-3;
};

// Time-gap bins: bin i holds the relations with kRelationGapEdgesS[i-1] <= gap <
// kRelationGapEdgesS[i] (the first from 0, the last to ∞); a gap exactly on an edge goes to the
// upper bin (2.0 s is in "lt_10s").
inline constexpr std::array<double, 3> kRelationGapEdgesS = {2.0, 10.0, 60.0};
inline constexpr int kRelationGapBins = int(kRelationGapEdgesS.size()) + 1;
inline constexpr std::array<std::string_view, kRelationGapBins> kRelationGapBinNames = {
    "lt_2s", "lt_10s", "lt_60s", "ge_60s"};

// The bin index (0 .. kRelationGapBins-1) of a relation's gap |t2 − t1|, rounded to 1 µs so that
// a gap printed as e.g. 2.000000 s lands on the edge despite the subtraction of large timestamps.
int RelationGapBin(const Relation& relation);

// Statistics of the absolute errors of one time-gap bin (definitions as in RelationsResult).
struct RelationsGapStats {
  int64_t pairs = 0;
  double trans_mean_m = 0, trans_std_m = 0;
  double rot_mean_deg = 0, rot_std_deg = 0;
  double trans_max_m = 0, rot_max_deg = 0;
};

struct RelationsResult {
  int64_t pairs = 0;     // relations evaluated
  int64_t missing = 0;   // relations with a timestamp not found in the trajectory
  double trans_mean_m = 0, trans_std_m = 0;          // |translational error|
  double trans2_mean_m2 = 0, trans2_std_m2 = 0;      // squared translational error
  double rot_mean_deg = 0, rot_std_deg = 0;          // |rotational error|
  double rot2_mean_deg2 = 0, rot2_std_deg2 = 0;      // squared rotational error
  double trans_max_m = 0, rot_max_deg = 0;
  // The evaluated relations split by time gap, indexed like kRelationGapBinNames (the bins' pairs
  // sum to `pairs`; a bin without pairs has all statistics 0).
  std::array<RelationsGapStats, kRelationGapBins> by_gap{};
};

// Evaluates `trajectory` (any order; times need not be monotonic) against `relations`.
RelationsResult EvaluateRelations(const std::vector<TimedPose2>& trajectory,
                                  const std::vector<Relation>& relations,
                                  const RelationsOptions& options = {});

}  // namespace adit::core
