#include "frontend/local_slam.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>

#include "Eigen/Cholesky"
#include "absl/strings/str_cat.h"
#include "core/matching/ceres_scan_matcher.h"
#include "core/matching/correlative_scan_matcher.h"
#include "core/matching/point_cloud_filter.h"
#include "core/matching/probability_grid.h"
#include "frontend/scan_return_filter.h"
#include "nlohmann/json.hpp"

namespace adit::frontend {

namespace {

using Clock = std::chrono::steady_clock;

double Since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

}  // namespace

nlohmann::json LocalSlamStatsToJson(const LocalSlamStats& s) {
  return {{"scans", s.scans},
          {"inserted", s.inserted},
          {"submaps_finished", s.submaps_finished},
          {"correlative_searches", s.correlative_searches},
          {"correlative_failures", s.correlative_failures},
          {"grid_rebuilds", s.grid_rebuilds},
          {"lone_far_returns", s.lone_far_returns},
          {"matches_inconsistent", s.matches_inconsistent},
          {"matches_overriding_odometry", s.matches_overriding_odometry},
          {"matches_confined_to_odometry", s.matches_confined_to_odometry},
          {"matches_replaced_by_odometry", s.matches_replaced_by_odometry},
          {"seconds_correlative", s.seconds_correlative},
          {"seconds_refine", s.seconds_refine},
          {"seconds_insert", s.seconds_insert},
          {"seconds_rebuild", s.seconds_rebuild},
          {"seconds_total", s.seconds_total}};
}

struct LocalSlam::Impl {
  explicit Impl(const FrontendOptions& o)
      : filter(o),
        refiner([&] {
          core::CeresScanMatcherOptions c;
          c.occupied_space_weight = o.ceres.occupied_space_weight;
          c.translation_weight = o.ceres.translation_weight;
          c.rotation_weight = o.ceres.rotation_weight;
          c.max_iterations = o.ceres.max_iterations;
          c.covariance_inflation = o.ceres.covariance_inflation;
          return c;
        }()),
        startup_refiner([&] {
          core::CeresScanMatcherOptions c = refiner.options();
          c.translation_weight *= o.ceres.startup_translation_weight_factor;
          return c;
        }()) {}
  ScanReturnFilter filter;
  core::CeresScanMatcher refiner;
  core::CeresScanMatcher startup_refiner;
  core::PointCloud2 returns, free_rays, insert_points, match_points, scratch;
  Eigen::Matrix3d last_covariance = Eigen::Matrix3d::Identity() * 1e-4;
};

absl::StatusOr<std::unique_ptr<LocalSlam>> LocalSlam::Create(const FrontendOptions& options,
                                                             int32_t robot,
                                                             SubmapCallback on_submap) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  if (!on_submap) return absl::InvalidArgumentError("LocalSlam needs a submap callback");
  return std::unique_ptr<LocalSlam>(new LocalSlam(options, robot, std::move(on_submap)));
}

LocalSlam::LocalSlam(const FrontendOptions& options, int32_t robot, SubmapCallback on_submap)
    : options_(options), robot_(robot), impl_(std::make_unique<Impl>(options)),
      submaps_(options, robot, [on_submap = std::move(on_submap)](std::shared_ptr<core::Submap> s, int64_t) {
        on_submap(std::move(s));
      }) {}

LocalSlam::~LocalSlam() = default;

absl::Status LocalSlam::AddScan(const core::LaserScan& scan) {
  if (finished_) return absl::FailedPreconditionError("LocalSlam::AddScan after Finish");
  if (scan.ranges_m.empty()) {
    return absl::InvalidArgumentError(absl::StrCat("scan ", scan.sequence, " has no beams"));
  }
  if (!std::isfinite(scan.angle_min_rad) || !std::isfinite(scan.angle_increment_rad) ||
      !scan.laser_pose.IsFinite() || !std::isfinite(scan.time_s)) {
    return absl::InvalidArgumentError(
        absl::StrCat("scan ", scan.sequence, " has a non-finite pose, time or beam geometry"));
  }
  const auto t0 = Clock::now();
  ++stats_.scans;
  // Range filter: returns, and no-return beams as optional free rays.
  Impl& im = *impl_;
  im.filter.Split(scan, &im.returns, &im.free_rays);
  stats_.lone_far_returns = im.filter.lone_far_returns();
  const core::Pose2 odometry_delta =
      have_last_ ? last_laser_odom_.between(scan.laser_pose) : core::Pose2();
  core::VoxelFilter(im.returns, options_.point_filters.voxel_filter_size_m, &im.insert_points);
  core::AdaptiveVoxelFilter(
      im.insert_points,
      core::AdaptiveVoxelFilterOptions{options_.point_filters.adaptive_max_length_m,
                                       options_.point_filters.adaptive_min_num_points,
                                       options_.point_filters.adaptive_max_range_m},
      &im.match_points);

  const core::Pose2 predicted = have_last_ ? last_local_pose_ * odometry_delta : scan.laser_pose;
  step_ = odometry_delta;
  if (!submaps_.started()) submaps_.Start(predicted, stats_.scans);
  core::Pose2 pose = predicted;
  Eigen::Matrix3d covariance = im.last_covariance;
  if (submaps_.front().insertions > 0 && !im.match_points.empty()) {
    pose = MatchScan(predicted, odometry_delta, scan.time_s - last_time_s_, &covariance);
    im.last_covariance = covariance;
  }
  local_trajectory_.push_back({scan.time_s, pose});
  if (have_last_) {
    velocity_ = last_local_pose_.between(pose);
    velocity_dt_s_ = scan.time_s - last_time_s_;
    have_velocity_ = true;
  }
  have_last_ = true;
  last_time_s_ = scan.time_s;
  last_local_pose_ = pose;
  last_laser_odom_ = scan.laser_pose;
  // Travel, the owner's scan pose, the motion filter and the insertion (a submap created by it
  // keeps the covariance of the match that placed its origin); a finished submap goes to the
  // callback.
  submaps_.AddScan(scan.time_s, pose, im.insert_points, im.free_rays, im.last_covariance, stats_.scans);
  stats_.inserted = submaps_.inserted();
  stats_.submaps_finished = submaps_.submaps_finished();
  stats_.seconds_insert = submaps_.seconds_insert();
  stats_.seconds_total += Since(t0);
  return absl::OkStatus();
}

Eigen::Matrix3d LocalSlam::OdometryCovariance(const core::Pose2& delta) const {
  const double d = delta.translation().norm(), a = std::abs(delta.theta());
  const FrontendOptions& o = options_;
  const double st = o.odometry_check.sigma_translation_m + o.odometry_check.sigma_translation_per_m * d +
                    o.odometry_check.sigma_translation_per_rad * a;
  const double sr = o.odometry_check.sigma_rotation_rad + o.odometry_check.sigma_rotation_per_rad * a +
                    o.odometry_check.sigma_rotation_per_m * d;
  // Isotropic in translation, so the same in the previous pose's frame and the local frame.
  return Eigen::Vector3d(st * st, st * st, sr * sr).asDiagonal();
}

namespace {

// (x, y, θ) of b relative to a in the common frame (not a's frame), angle wrapped.
Eigen::Vector3d Offset(const core::Pose2& a, const core::Pose2& b) {
  return Eigen::Vector3d(b.x() - a.x(), b.y() - a.y(), core::NormalizeAngle(b.theta() - a.theta()));
}

}  // namespace

bool LocalSlam::SearchGridStale(const SubmapBuilder::ActiveSubmap& front) const {
  if (!front.matcher.built()) return true;
  const int since = front.insertions - front.insertions_at_rebuild;
  if (since >= options_.correlative.rebuild_insertions) return true;
  // A scan far from the previous one sees much that the latest scans saw and the grids lack.
  const FrontendCorrelativeSearchOptions& o = options_.correlative;
  return since > 0 &&
         ((o.rebuild_step_m > 0 && step_.translation().norm() >= o.rebuild_step_m) ||
          (o.rebuild_step_rad > 0 && std::abs(step_.theta()) >= o.rebuild_step_rad));
}

core::ScanMatchResult LocalSlam::SearchAndRefine(const core::Pose2& initial, double linear_window_m,
                                                 double angular_window_rad) {
  Impl& im = *impl_;
  SubmapBuilder::ActiveSubmap& front = submaps_.front();
  core::Pose2 candidate = initial;
  if (options_.correlative.enabled) {
    if (SearchGridStale(front)) {
      const auto tr = Clock::now();
      front.matcher.Rebuild(front.grid);
      front.insertions_at_rebuild = front.insertions;
      ++stats_.grid_rebuilds;
      stats_.seconds_rebuild += Since(tr);
    }
    const auto tc = Clock::now();
    core::CorrelativeSearchWindow window;
    window.linear_window_m = std::min(linear_window_m, options_.correlative.linear_window_m);
    window.angular_window_rad = std::min(angular_window_rad, options_.correlative.angular_window_rad);
    window.angular_step_rad = options_.correlative.angular_step_rad;
    window.translation_penalty_per_m2 = options_.correlative.translation_penalty;
    window.rotation_penalty_per_rad2 = options_.correlative.rotation_penalty;
    core::CorrelativeMatch match;
    ++stats_.correlative_searches;
    if (front.matcher.Match(initial, im.match_points, window, options_.correlative.min_score,
                            &match)) {
      candidate = match.pose;
    } else {
      ++stats_.correlative_failures;
    }
    stats_.seconds_correlative += Since(tc);
  }
  const auto tf = Clock::now();
  core::ScanMatchResult result;
  const Eigen::Vector2d prior_translation =
      options_.ceres.prior_to_prediction ? initial.translation() : candidate.translation();
  if (startup_ && front.insertions >= options_.ceres.startup_insertions) startup_ = false;
  const core::CeresScanMatcher& refiner = startup_ ? im.startup_refiner : im.refiner;
  refiner.Match(front.grid, im.match_points, candidate, prior_translation, candidate.theta(),
                &result);
  stats_.seconds_refine += Since(tf);
  return result;
}

core::Pose2 LocalSlam::ConstantVelocityPrediction(double dt_s) const {
  const double k = std::clamp(dt_s / velocity_dt_s_, 0.0, 2.0);
  const core::Pose2 step(velocity_.x() * k, velocity_.y() * k, velocity_.theta() * k);
  return submaps_.front().local_pose.inverse() * (last_local_pose_ * step);
}

core::Pose2 LocalSlam::MatchScan(const core::Pose2& predicted_local,
                                 const core::Pose2& odometry_delta, double dt_s,
                                 Eigen::Matrix3d* covariance) {
  Impl& im = *impl_;
  const SubmapBuilder::ActiveSubmap& front = submaps_.front();
  // Poses in the submap frame, which has the local frame's orientation: offsets and
  // covariances compare as they are.
  const core::Pose2 initial = front.local_pose.inverse() * predicted_local;
  core::ScanMatchResult result = SearchAndRefine(initial);
  if (options_.odometry_check.gate_chi2 <= 0 || startup_) {
    *covariance = result.covariance;
    return front.local_pose * result.pose;
  }
  const Eigen::Matrix3d odometry_cov = OdometryCovariance(odometry_delta);
  // Does a match agree with the odometry, under both uncertainties?
  const auto agrees = [&](const core::ScanMatchResult& r) {
    const Eigen::Vector3d d = Offset(initial, r.pose);
    return d.dot((odometry_cov + r.covariance).ldlt().solve(d)) <= options_.odometry_check.gate_chi2;
  };
  if (agrees(result)) {
    if (odometry_suspect_ && have_velocity_ && velocity_dt_s_ > 0) {
      // The previous match overrode the odometry: until the two agree again, the scans'
      // own constant-velocity hypothesis competes on score.
      core::ScanMatchResult other = SearchAndRefine(ConstantVelocityPrediction(dt_s));
      if (other.score > result.score && !agrees(other)) {
        ++stats_.matches_inconsistent;
        ++stats_.matches_overriding_odometry;
        *covariance = other.covariance;
        return front.local_pose * other.pose;
      }
    }
    odometry_suspect_ = false;
    *covariance = result.covariance;
    return front.local_pose * result.pose;
  }
  // The match disagrees with the odometry beyond both uncertainties: either the match is wrong
  // (aliasing, clutter) or the odometry is (fr079 reports forward motion while the robot
  // reverses). Two more searches: one from the scans' own constant-velocity prediction (the
  // odometry may be the one that is wrong), one confined to the odometry's 3σ window (the best
  // pose the odometry allows). The unconstrained winner is kept only when its score beats the
  // odometry-consistent one by match_override_margin; otherwise the consistent match is kept,
  // or the odometry pose itself when no match inside its window passes the check.
  ++stats_.matches_inconsistent;
  if (have_velocity_ && velocity_dt_s_ > 0) {
    core::ScanMatchResult other = SearchAndRefine(ConstantVelocityPrediction(dt_s));
    if (other.score > result.score) result = other;
  }
  const double sigma_t = std::sqrt(odometry_cov(0, 0)), sigma_r = std::sqrt(odometry_cov(2, 2));
  core::ScanMatchResult consistent = SearchAndRefine(initial, 3 * sigma_t, 3 * sigma_r);
  const bool consistent_ok = agrees(consistent);
  if (!consistent_ok) {
    const auto tf = Clock::now();
    consistent.pose = initial;
    im.refiner.Evaluate(front.grid, im.match_points, initial, &consistent.score, nullptr);
    consistent.covariance = odometry_cov;
    stats_.seconds_refine += Since(tf);
  }
  if (result.score > consistent.score + options_.odometry_check.override_margin) {
    ++stats_.matches_overriding_odometry;
    odometry_suspect_ = true;
    *covariance = result.covariance;
    return front.local_pose * result.pose;
  }
  odometry_suspect_ = false;
  if (consistent_ok) {
    ++stats_.matches_confined_to_odometry;
  } else {
    ++stats_.matches_replaced_by_odometry;
  }
  *covariance = consistent.covariance;
  return front.local_pose * consistent.pose;
}

void LocalSlam::Finish() {
  if (finished_) return;
  finished_ = true;
  submaps_.Finish();
  stats_.submaps_finished = submaps_.submaps_finished();
}

}  // namespace adit::frontend
