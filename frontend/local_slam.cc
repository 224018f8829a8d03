#include "frontend/local_slam.h"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <limits>

#include "Eigen/Cholesky"
#include "absl/strings/str_cat.h"
#include "core/matching/ceres_scan_matcher.h"
#include "core/matching/correlative_scan_matcher.h"
#include "core/matching/point_cloud_filter.h"
#include "core/matching/probability_grid.h"
#include "core/matching/probability_grid_inserter.h"
#include "nlohmann/json.hpp"

namespace adit::frontend {

namespace {

using Clock = std::chrono::steady_clock;

// Ranges seen so far in 0.25 m bins (up to 250 m), for the log's range distribution.
class RangeHistogram {
 public:
  void Add(double r) {
    ++counts_[size_t(std::clamp(r / kBin, 0.0, double(kBins - 1)))];
    ++total_;
  }
  // Upper edge of the bin holding quantile q; +inf until enough ranges were seen.
  double Quantile(double q) const {
    if (total_ < kMinSamples) return std::numeric_limits<double>::infinity();
    const double target = q * double(total_);
    double seen = 0;
    for (size_t b = 0; b < kBins; ++b) {
      seen += double(counts_[b]);
      if (seen >= target) return kBin * double(b + 1);
    }
    return std::numeric_limits<double>::infinity();
  }

 private:
  static constexpr double kBin = 0.25;
  static constexpr size_t kBins = 1000;
  static constexpr int64_t kMinSamples = 10000;
  std::array<int64_t, kBins> counts_{};
  int64_t total_ = 0;
};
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

struct LocalSlam::ActiveSubmap {
  int64_t index = 0;
  core::Pose2 local_pose;  // local_from_submap (translation only)
  core::ProbabilityGrid grid;
  core::PointCloud2 points;  // inserted returns, submap frame
  std::vector<core::TimedPose2> scan_poses;  // owned scans, submap frame
  int insertions = 0;
  double travel_m = 0;
  double first_time_s = 0, last_time_s = 0;
  bool has_time = false;
  core::FastCorrelativeScanMatcher matcher;
  int insertions_at_rebuild = -1;
  Eigen::Matrix3d origin_covariance = Eigen::Matrix3d::Zero();

  ActiveSubmap(double resolution_m, int depth) : grid(resolution_m), matcher(depth) {}
};

struct LocalSlam::Impl {
  explicit Impl(const FrontendOptions& o)
      : inserter(core::ProbabilityGridInserterOptions{o.hit_probability, o.miss_probability, true}),
        refiner([&] {
          core::CeresScanMatcherOptions c;
          c.occupied_space_weight = o.ceres_occupied_space_weight;
          c.translation_weight = o.ceres_translation_weight;
          c.rotation_weight = o.ceres_rotation_weight;
          c.max_iterations = o.ceres_max_iterations;
          c.covariance_inflation = o.match_covariance_inflation;
          return c;
        }()),
        startup_refiner([&] {
          core::CeresScanMatcherOptions c = refiner.options();
          c.translation_weight *= o.startup_translation_weight_factor;
          return c;
        }()) {}
  core::ProbabilityGridInserter inserter;
  core::CeresScanMatcher refiner;
  core::CeresScanMatcher startup_refiner;
  core::PointCloud2 returns, free_rays, insert_points, match_points, scratch;
  Eigen::Matrix3d last_covariance = Eigen::Matrix3d::Identity() * 1e-4;
  RangeHistogram range_histogram;
};

absl::StatusOr<std::unique_ptr<LocalSlam>> LocalSlam::Create(const FrontendOptions& options,
                                                             int32_t robot,
                                                             SubmapCallback on_submap) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  if (!on_submap) return absl::InvalidArgumentError("LocalSlam needs a submap callback");
  return std::unique_ptr<LocalSlam>(new LocalSlam(options, robot, std::move(on_submap)));
}

LocalSlam::LocalSlam(const FrontendOptions& options, int32_t robot, SubmapCallback on_submap)
    : options_(options), robot_(robot), on_submap_(std::move(on_submap)),
      impl_(std::make_unique<Impl>(options)) {}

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
  im.returns.clear();
  im.free_rays.clear();
  const double sensor_max = scan.max_range_m > 0 ? scan.max_range_m : 1e9;
  const core::Pose2 odometry_delta =
      have_last_ ? last_laser_odom_.between(scan.laser_pose) : core::Pose2();
  const size_t beams = scan.ranges_m.size();
  auto is_return = [&](size_t i) {
    const double r = scan.ranges_m[i];
    return std::isfinite(r) && r >= options_.min_range_m && r < sensor_max;
  };
  // A lone return (both adjacent beams without a return) farther than nearly every return that
  // has a neighbour (the 99.9th percentile of this log's ranges so far) is a spurious long
  // reading (the hospital log's 40–66 m values among its 81.9 m no-returns), not a surface:
  // decided from the log's own range distribution, so no per-log range limit is needed.
  const double lone_limit = im.range_histogram.Quantile(0.999);
  auto isolated = [&](size_t i) {
    if (!options_.drop_lone_far_returns || beams < 3) return false;
    for (size_t j : {i - 1, i + 1}) {
      if (j < beams && is_return(j)) return false;
    }
    return true;
  };
  for (size_t i = 0; i < beams; ++i) {
    const double r = scan.ranges_m[i];
    if (!std::isfinite(r) || r < options_.min_range_m) continue;
    const double a = scan.angle(i);
    if (r < sensor_max) {
      if (isolated(i)) {
        if (r > lone_limit) {
          ++stats_.lone_far_returns;
          continue;
        }
      } else if (options_.drop_lone_far_returns) {
        im.range_histogram.Add(r);
      }
    }
    if (r >= sensor_max || r > options_.max_range_m) {
      if (options_.missing_data_ray_length_m > 0) {
        const double l = std::min(options_.missing_data_ray_length_m, r);
        im.free_rays.emplace_back(float(l * std::cos(a)), float(l * std::sin(a)));
      }
      continue;
    }
    im.returns.emplace_back(float(r * std::cos(a)), float(r * std::sin(a)));
  }
  core::VoxelFilter(im.returns, options_.voxel_filter_size_m, &im.insert_points);
  core::AdaptiveVoxelFilter(
      im.insert_points,
      core::AdaptiveVoxelFilterOptions{options_.adaptive_max_length_m,
                                       options_.adaptive_min_num_points,
                                       options_.adaptive_max_range_m},
      &im.match_points);

  const core::Pose2 predicted = have_last_ ? last_local_pose_ * odometry_delta : scan.laser_pose;
  if (active_.empty()) {
    auto submap = std::make_unique<ActiveSubmap>(options_.resolution_m, options_.correlative_depth);
    submap->index = next_submap_index_++;
    submap->local_pose = core::Pose2(predicted.x(), predicted.y(), 0.0);
    active_.push_back(std::move(submap));
  }
  core::Pose2 pose = predicted;
  Eigen::Matrix3d covariance = im.last_covariance;
  if (active_.front()->insertions > 0 && !im.match_points.empty()) {
    pose = MatchScan(predicted, odometry_delta, scan.time_s - last_time_s_, &covariance);
    im.last_covariance = covariance;
  }
  // Travel since the previous scan counts for every active submap.
  if (have_last_) {
    const double step = (pose.translation() - last_local_pose_.translation()).norm();
    for (auto& s : active_) s->travel_m += step;
  }
  ActiveSubmap& owner = *active_.front();
  owner.scan_poses.push_back({scan.time_s, owner.local_pose.inverse() * pose});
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

  // Motion filter.
  bool insert = !have_inserted_;
  if (!insert) {
    const core::Pose2 d = last_inserted_pose_.between(pose);
    insert = d.translation().norm() >= options_.motion_filter_distance_m ||
             std::abs(d.theta()) >= options_.motion_filter_angle_rad ||
             std::abs(scan.time_s - last_inserted_time_s_) >= options_.motion_filter_time_s;
  }
  if (insert && !im.insert_points.empty()) {
    InsertScan(scan, pose);
    // Keep the covariance of the match that placed a newly created submap's origin.
  }
  stats_.seconds_total += Since(t0);
  return absl::OkStatus();
}

Eigen::Matrix3d LocalSlam::OdometryCovariance(const core::Pose2& delta) const {
  const double d = delta.translation().norm(), a = std::abs(delta.theta());
  const FrontendOptions& o = options_;
  const double st = o.odometry_sigma_translation_m + o.odometry_sigma_translation_per_m * d +
                    o.odometry_sigma_translation_per_rad * a;
  const double sr = o.odometry_sigma_rotation_rad + o.odometry_sigma_rotation_per_rad * a +
                    o.odometry_sigma_rotation_per_m * d;
  // Isotropic in translation, so the same in the previous pose's frame and the local frame.
  return Eigen::Vector3d(st * st, st * st, sr * sr).asDiagonal();
}

namespace {

// (x, y, θ) of b relative to a in the common frame (not a's frame), angle wrapped.
Eigen::Vector3d Offset(const core::Pose2& a, const core::Pose2& b) {
  return Eigen::Vector3d(b.x() - a.x(), b.y() - a.y(), core::NormalizeAngle(b.theta() - a.theta()));
}

}  // namespace

core::ScanMatchResult LocalSlam::SearchAndRefine(const core::Pose2& initial, double linear_window_m,
                                                 double angular_window_rad) {
  Impl& im = *impl_;
  ActiveSubmap& front = *active_.front();
  core::Pose2 candidate = initial;
  if (options_.use_correlative_search) {
    if (!front.matcher.built() ||
        front.insertions - front.insertions_at_rebuild >= options_.correlative_rebuild_insertions) {
      const auto tr = Clock::now();
      front.matcher.Rebuild(front.grid);
      front.insertions_at_rebuild = front.insertions;
      ++stats_.grid_rebuilds;
      stats_.seconds_rebuild += Since(tr);
    }
    const auto tc = Clock::now();
    core::CorrelativeSearchWindow window;
    window.linear_window_m = std::min(linear_window_m, options_.correlative_linear_window_m);
    window.angular_window_rad = std::min(angular_window_rad, options_.correlative_angular_window_rad);
    window.angular_step_rad = options_.correlative_angular_step_rad;
    window.translation_penalty_per_m2 = options_.correlative_translation_penalty;
    window.rotation_penalty_per_rad2 = options_.correlative_rotation_penalty;
    core::CorrelativeMatch match;
    ++stats_.correlative_searches;
    if (front.matcher.Match(initial, im.match_points, window, options_.correlative_min_score,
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
      options_.prior_to_prediction ? initial.translation() : candidate.translation();
  if (startup_ && front.insertions >= options_.startup_insertions) startup_ = false;
  const core::CeresScanMatcher& refiner = startup_ ? im.startup_refiner : im.refiner;
  refiner.Match(front.grid, im.match_points, candidate, prior_translation, candidate.theta(),
                &result);
  stats_.seconds_refine += Since(tf);
  return result;
}

core::Pose2 LocalSlam::ConstantVelocityPrediction(double dt_s) const {
  const double k = std::clamp(dt_s / velocity_dt_s_, 0.0, 2.0);
  const core::Pose2 step(velocity_.x() * k, velocity_.y() * k, velocity_.theta() * k);
  return active_.front()->local_pose.inverse() * (last_local_pose_ * step);
}

core::Pose2 LocalSlam::MatchScan(const core::Pose2& predicted_local,
                                 const core::Pose2& odometry_delta, double dt_s,
                                 Eigen::Matrix3d* covariance) {
  Impl& im = *impl_;
  ActiveSubmap& front = *active_.front();
  // Poses in the submap frame, which has the local frame's orientation: offsets and
  // covariances compare as they are.
  const core::Pose2 initial = front.local_pose.inverse() * predicted_local;
  core::ScanMatchResult result = SearchAndRefine(initial);
  if (options_.match_gate_chi2 <= 0 || startup_) {
    *covariance = result.covariance;
    return front.local_pose * result.pose;
  }
  const Eigen::Matrix3d odometry_cov = OdometryCovariance(odometry_delta);
  // Does a match agree with the odometry, under both uncertainties?
  const auto agrees = [&](const core::ScanMatchResult& r) {
    const Eigen::Vector3d d = Offset(initial, r.pose);
    return d.dot((odometry_cov + r.covariance).ldlt().solve(d)) <= options_.match_gate_chi2;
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
  if (result.score > consistent.score + options_.match_override_margin) {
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

void LocalSlam::InsertScan(const core::LaserScan& scan, const core::Pose2& local_pose) {
  Impl& im = *impl_;
  const auto ti = Clock::now();
  const int half_insertions = std::max(1, options_.submap_insertions / 2);
  const double half_travel = options_.submap_travel_m / 2;
  const ActiveSubmap& back = *active_.back();
  if (back.insertions >= half_insertions || back.travel_m >= half_travel) {
    auto submap = std::make_unique<ActiveSubmap>(options_.resolution_m, options_.correlative_depth);
    submap->index = next_submap_index_++;
    submap->local_pose = core::Pose2(local_pose.x(), local_pose.y(), 0.0);
    submap->origin_covariance = im.last_covariance;
    active_.push_back(std::move(submap));
  }
  for (auto& s : active_) {
    const core::Pose2 submap_from_scan = s->local_pose.inverse() * local_pose;
    im.inserter.Insert(submap_from_scan, im.insert_points, im.free_rays, &s->grid);
    for (const core::Point2& p : im.insert_points) {
      s->points.push_back((submap_from_scan * p.cast<double>()).cast<float>());
    }
    ++s->insertions;
    if (!s->has_time) {
      s->first_time_s = scan.time_s;
      s->has_time = true;
    }
    s->last_time_s = scan.time_s;
  }
  ++stats_.inserted;
  have_inserted_ = true;
  last_inserted_pose_ = local_pose;
  last_inserted_time_s_ = scan.time_s;
  stats_.seconds_insert += Since(ti);
  const ActiveSubmap& front = *active_.front();
  if (active_.size() >= 2 &&
      (front.insertions >= options_.submap_insertions ||
       front.travel_m >= options_.submap_travel_m) &&
      (active_[1]->insertions >= std::max(1, half_insertions / 2) ||
       active_[1]->travel_m >= half_travel / 2)) {
    FinishFront();
  }
}

void LocalSlam::FinishFront() {
  std::unique_ptr<ActiveSubmap> s = std::move(active_.front());
  active_.pop_front();
  auto submap = std::make_shared<core::Submap>();
  submap->id = core::SubmapId{robot_, s->index};
  if (!s->scan_poses.empty()) {
    // The time span of its scans (timestamps run backwards in some logs, e.g. intel: the first
    // scan is not always the earliest).
    const auto [earliest, latest] = std::minmax_element(
        s->scan_poses.begin(), s->scan_poses.end(),
        [](const core::TimedPose2& a, const core::TimedPose2& b) { return a.time_s < b.time_s; });
    submap->first_scan_time_s = earliest->time_s;
    submap->last_scan_time_s = latest->time_s;
  } else {
    submap->first_scan_time_s = s->first_time_s;
    submap->last_scan_time_s = s->last_time_s;
  }
  const core::ProbabilityGrid cropped = s->grid.Cropped(1);
  submap->grid_geometry = cropped.geometry();
  submap->grid_cells = core::GridCells(cropped.ToBytes());
  core::VoxelFilter(s->points, options_.submap_points_voxel_m, &submap->points);
  submap->scan_poses = std::move(s->scan_poses);
  submap->local_pose = s->local_pose;
  const core::Pose2 previous = have_finished_ ? last_finished_local_pose_ : core::Pose2();
  submap->previous_from_this = have_finished_ ? previous.between(s->local_pose) : s->local_pose;
  const double d = submap->previous_from_this.translation().norm();
  const double st = options_.sequential_sigma_translation_m +
                    options_.sequential_sigma_translation_per_m * d;
  const double sr = options_.sequential_sigma_rotation_rad +
                    options_.sequential_sigma_rotation_per_m * d;
  Eigen::Matrix3d cov = Eigen::Vector3d(st * st, st * st, sr * sr).asDiagonal();
  cov += s->origin_covariance;
  submap->covariance = 0.5 * (cov + cov.transpose());
  last_finished_local_pose_ = s->local_pose;
  have_finished_ = true;
  ++stats_.submaps_finished;
  on_submap_(std::move(submap));
}

void LocalSlam::Finish() {
  if (finished_) return;
  finished_ = true;
  // The front submap owns the scans since the previous one finished; when the log ends right
  // after a submap finished it owns none, and everything inserted into it is also in the
  // submap finished before: nothing to send (the server refuses a submap without scans).
  if (!active_.empty() && !active_.front()->scan_poses.empty()) FinishFront();
  active_.clear();
}

}  // namespace adit::frontend
