#include "core/ate.h"

#include <algorithm>
#include <cmath>
#include <numbers>

#include <Eigen/Geometry>

#include "absl/strings/str_cat.h"

namespace adit::core {

Pose2 AlignRigid2D(const std::vector<Eigen::Vector2d>& source, const std::vector<Eigen::Vector2d>& target) {
  Eigen::Vector2d mean_s = Eigen::Vector2d::Zero(), mean_t = Eigen::Vector2d::Zero();
  for (size_t i = 0; i < source.size(); ++i) {
    mean_s += source[i];
    mean_t += target[i];
  }
  mean_s /= double(source.size());
  mean_t /= double(source.size());
  // Maximise Σ (t_i - mean_t) · R (s_i - mean_s): R's angle = atan2(Σ s × t, Σ s · t).
  double dot = 0, cross = 0;
  for (size_t i = 0; i < source.size(); ++i) {
    const Eigen::Vector2d s = source[i] - mean_s, t = target[i] - mean_t;
    dot += s.dot(t);
    cross += s.x() * t.y() - s.y() * t.x();
  }
  const double theta = std::atan2(cross, dot);
  const Eigen::Vector2d translation = mean_t - Eigen::Rotation2Dd(theta) * mean_s;
  return Pose2(translation.x(), translation.y(), theta);
}

absl::StatusOr<AteResult> EvaluateAte(const std::vector<TimedPose2>& estimate,
                                      const std::vector<TimedPose2>& truth, const AteOptions& options) {
  if (!(options.time_tolerance_s >= 0) || !(options.rpe_delta_s >= 0)) {
    return absl::InvalidArgumentError("ate: time_tolerance_s and rpe_delta_s must be >= 0");
  }
  std::vector<size_t> order(truth.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::stable_sort(order.begin(), order.end(),
                   [&](size_t a, size_t b) { return truth[a].time_s < truth[b].time_s; });
  AteResult result;
  std::vector<TimedPose2> est, tru;  // matched pairs, in the estimate's order
  for (const TimedPose2& e : estimate) {
    auto it = std::lower_bound(order.begin(), order.end(), e.time_s,
                               [&](size_t i, double t) { return truth[i].time_s < t; });
    const TimedPose2* best = nullptr;
    for (auto c : {it, it == order.begin() ? it : it - 1}) {
      if (c == order.end()) continue;
      const TimedPose2& t = truth[*c];
      if (std::abs(t.time_s - e.time_s) <= options.time_tolerance_s &&
          (best == nullptr || std::abs(t.time_s - e.time_s) < std::abs(best->time_s - e.time_s))) {
        best = &t;
      }
    }
    if (best == nullptr) {
      ++result.unmatched;
      continue;
    }
    est.push_back(e);
    tru.push_back(*best);
  }
  result.matched = int64_t(est.size());
  if (est.size() < 2) {
    return absl::InvalidArgumentError(absl::StrCat(
        "ate: ", est.size(), " of ", estimate.size(), " estimated poses have a ground-truth pose within ",
        options.time_tolerance_s, " s (", truth.size(), " truth poses): are the timestamps the log's?"));
  }
  std::vector<Eigen::Vector2d> source, target;
  for (size_t i = 0; i < est.size(); ++i) {
    source.push_back(est[i].pose.translation());
    target.push_back(tru[i].pose.translation());
  }
  result.truth_from_estimate = AlignRigid2D(source, target);
  std::vector<double> errors;
  double sum = 0, sum2 = 0;
  for (size_t i = 0; i < est.size(); ++i) {
    const double e = ((result.truth_from_estimate * est[i].pose).translation() - target[i]).norm();
    errors.push_back(e);
    sum += e;
    sum2 += e * e;
    result.max_m = std::max(result.max_m, e);
  }
  result.mean_m = sum / double(errors.size());
  result.rmse_m = std::sqrt(sum2 / double(errors.size()));
  std::nth_element(errors.begin(), errors.begin() + long(errors.size() / 2), errors.end());
  result.median_m = errors[errors.size() / 2];

  double trans2 = 0, rot2 = 0;
  size_t j = 0;
  for (size_t i = 0; i < est.size(); ++i) {
    j = std::max(j, i + 1);
    while (j < est.size() && est[j].time_s - est[i].time_s < options.rpe_delta_s) ++j;
    if (j >= est.size()) break;
    const Pose2 err = tru[i].pose.between(tru[j].pose).between(est[i].pose.between(est[j].pose));
    trans2 += err.translation().squaredNorm();
    rot2 += err.theta() * err.theta();
    ++result.rpe_pairs;
  }
  if (result.rpe_pairs > 0) {
    result.rpe_trans_m = std::sqrt(trans2 / double(result.rpe_pairs));
    result.rpe_rot_deg = std::sqrt(rot2 / double(result.rpe_pairs)) * 180.0 / std::numbers::pi;
  }
  return result;
}

}  // namespace adit::core
