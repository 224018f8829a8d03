#include "testing/join_score.h"

#include <cmath>
#include <numbers>

#include "core/ate.h"

namespace adit::bench {
namespace {

double WrappedDeg(double theta) {
  return std::abs(std::remainder(theta, 2 * std::numbers::pi)) * 180.0 / std::numbers::pi;
}

std::vector<Eigen::Vector2d> Positions(const std::vector<core::Pose2>& poses) {
  std::vector<Eigen::Vector2d> p;
  p.reserve(poses.size());
  for (const core::Pose2& pose : poses) p.push_back(pose.translation());
  return p;
}

}  // namespace

JoinError FitJoinError(const core::Pose2& truth_from_a, const core::Pose2& truth_from_b,
                       const std::vector<Eigen::Vector2d>& positions) {
  JoinError e;
  e.rot_deg = WrappedDeg(truth_from_a.between(truth_from_b).theta());
  if (positions.empty()) return e;
  double sum = 0;
  for (const Eigen::Vector2d& p : positions) sum += (truth_from_a * p - truth_from_b * p).squaredNorm();
  e.trans_m = std::sqrt(sum / double(positions.size()));
  return e;
}

JoinError ScoreJoin(const ScoredTrajectory& a, const ScoredTrajectory& b, double near_m) {
  JoinError e;
  double trans = 0, rot = 0;
  for (size_t i = 0; i < a.truth.size(); ++i) {
    for (size_t j = 0; j < b.truth.size(); ++j) {
      if ((a.truth[i].translation() - b.truth[j].translation()).norm() > near_m) continue;
      const core::Pose2 error = a.truth[i].between(b.truth[j]).between(a.estimate[i].between(b.estimate[j]));
      trans += error.translation().norm();
      rot += WrappedDeg(error.theta());
      ++e.pairs;
    }
  }
  if (e.pairs > 0) {
    e.trans_m = trans / double(e.pairs);
    e.rot_deg = rot / double(e.pairs);
    return e;
  }
  if (a.truth.size() < 2 || b.truth.size() < 2) return e;
  std::vector<Eigen::Vector2d> positions = Positions(a.estimate);
  const std::vector<Eigen::Vector2d> pb = Positions(b.estimate);
  positions.insert(positions.end(), pb.begin(), pb.end());
  return FitJoinError(core::AlignRigid2D(Positions(a.estimate), Positions(a.truth)),
                      core::AlignRigid2D(pb, Positions(b.truth)), positions);
}

}  // namespace adit::bench
