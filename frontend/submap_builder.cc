#include "frontend/submap_builder.h"

#include <algorithm>
#include <chrono>
#include <cmath>

#include "core/matching/point_cloud_filter.h"

namespace adit::frontend {

SubmapBuilder::SubmapBuilder(const FrontendOptions& options, int32_t robot, SubmapCallback on_submap)
    : options_(options), robot_(robot), on_submap_(std::move(on_submap)),
      inserter_(core::ProbabilityGridInserterOptions{options.submaps.hit_probability, options.submaps.miss_probability, true}) {}

void SubmapBuilder::Start(const core::Pose2& local_pose, int64_t key) {
  if (!active_.empty()) return;
  auto submap = std::make_unique<ActiveSubmap>(options_.submaps.resolution_m, options_.correlative.depth);
  submap->index = next_submap_index_++;
  submap->origin_key = key;
  submap->local_pose = core::Pose2(local_pose.x(), local_pose.y(), 0.0);
  active_.push_back(std::move(submap));
}

bool SubmapBuilder::AddScan(double time_s, const core::Pose2& local_pose, const core::PointCloud2& insert_points,
                            const core::PointCloud2& free_rays, const Eigen::Matrix3d& origin_covariance,
                            int64_t key) {
  if (active_.empty()) return false;
  // Travel since the previous scan counts for every active submap.
  if (have_last_) {
    const double step = (local_pose.translation() - last_local_pose_.translation()).norm();
    for (auto& s : active_) s->travel_m += step;
  }
  ActiveSubmap& owner = *active_.front();
  owner.scan_poses.push_back({time_s, owner.local_pose.inverse() * local_pose});
  have_last_ = true;
  last_local_pose_ = local_pose;
  // Motion filter.
  bool insert = !have_inserted_;
  if (!insert) {
    const core::Pose2 d = last_inserted_pose_.between(local_pose);
    insert = d.translation().norm() >= options_.motion_filter.distance_m ||
             std::abs(d.theta()) >= options_.motion_filter.angle_rad ||
             std::abs(time_s - last_inserted_time_s_) >= options_.motion_filter.time_s;
  }
  if (!insert || insert_points.empty()) return false;
  Insert(time_s, local_pose, insert_points, free_rays, origin_covariance, key);
  return true;
}

void SubmapBuilder::Insert(double time_s, const core::Pose2& local_pose, const core::PointCloud2& insert_points,
                           const core::PointCloud2& free_rays, const Eigen::Matrix3d& origin_covariance,
                           int64_t key) {
  const auto ti = std::chrono::steady_clock::now();
  const int half_insertions = std::max(1, options_.submaps.insertions / 2);
  const double half_travel = options_.submaps.travel_m / 2;
  const ActiveSubmap& back = *active_.back();
  if (back.insertions >= half_insertions || back.travel_m >= half_travel) {
    auto submap = std::make_unique<ActiveSubmap>(options_.submaps.resolution_m, options_.correlative.depth);
    submap->index = next_submap_index_++;
    submap->origin_key = key;
    submap->local_pose = core::Pose2(local_pose.x(), local_pose.y(), 0.0);
    submap->origin_covariance = origin_covariance;
    active_.push_back(std::move(submap));
  }
  for (auto& s : active_) {
    const core::Pose2 submap_from_scan = s->local_pose.inverse() * local_pose;
    inserter_.Insert(submap_from_scan, insert_points, free_rays, &s->grid);
    for (const core::Point2& p : insert_points) {
      s->points.push_back((submap_from_scan * p.cast<double>()).cast<float>());
    }
    ++s->insertions;
    if (!s->has_time) {
      s->first_time_s = time_s;
      s->has_time = true;
    }
    s->last_time_s = time_s;
  }
  ++inserted_;
  have_inserted_ = true;
  last_inserted_pose_ = local_pose;
  last_inserted_time_s_ = time_s;
  seconds_insert_ += std::chrono::duration<double>(std::chrono::steady_clock::now() - ti).count();
  const ActiveSubmap& front = *active_.front();
  if (active_.size() >= 2 &&
      (front.insertions >= options_.submaps.insertions || front.travel_m >= options_.submaps.travel_m) &&
      (active_[1]->insertions >= std::max(1, half_insertions / 2) || active_[1]->travel_m >= half_travel / 2)) {
    FinishFront();
  }
}

void SubmapBuilder::FinishFront() {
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
  core::VoxelFilter(s->points, options_.submaps.points_voxel_m, &submap->points);
  submap->scan_poses = std::move(s->scan_poses);
  submap->local_pose = s->local_pose;
  const core::Pose2 previous = have_finished_ ? last_finished_local_pose_ : core::Pose2();
  submap->previous_from_this = have_finished_ ? previous.between(s->local_pose) : s->local_pose;
  const double d = submap->previous_from_this.translation().norm();
  const double st = options_.sequential.sigma_translation_m + options_.sequential.sigma_translation_per_m * d;
  const double sr = options_.sequential.sigma_rotation_rad + options_.sequential.sigma_rotation_per_m * d;
  Eigen::Matrix3d cov = Eigen::Vector3d(st * st, st * st, sr * sr).asDiagonal();
  cov += s->origin_covariance;
  submap->covariance = 0.5 * (cov + cov.transpose());
  last_finished_local_pose_ = s->local_pose;
  have_finished_ = true;
  ++submaps_finished_;
  on_submap_(std::move(submap), s->origin_key);
}

void SubmapBuilder::Finish() {
  // The front submap owns the scans since the previous one finished; when the log ends right
  // after a submap finished it owns none, and everything inserted into it is also in the
  // submap finished before: nothing to send (the server refuses a submap without scans).
  if (!active_.empty() && !active_.front()->scan_poses.empty()) FinishFront();
  active_.clear();
}

}  // namespace adit::frontend
