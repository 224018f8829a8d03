#include "frontend/rbpf/rbpf_submap_streamer.h"

#include <algorithm>
#include <cmath>

#include "core/matching/point_cloud_filter.h"
#include "core/submap.h"

namespace adit::frontend {

RbpfSubmapStreamer::RbpfSubmapStreamer(std::span<const core::LaserScan> scans, const RbpfOptions& options,
                                       const FrontendOptions& submap_options, int32_t robot,
                                       core::SubmapSink* sink)
    : scans_(scans),
      lag_steps_(options.streaming.submap_lag_steps),
      sink_(sink),
      interpolator_(scans, options),
      filter_(submap_options),
      builder_(submap_options, robot,
               [this](std::shared_ptr<core::Submap> submap, int64_t origin_scan) {
                 OnSubmap(std::move(submap), origin_scan);
               }),
      submap_options_(submap_options) {}

ProcessedPath RbpfSubmapStreamer::BestPathFrom(const RbpfMapper& mapper, int64_t from_scan) {
  ProcessedPath path;
  for (const TrajectoryNode* n = mapper.particles()[size_t(mapper.BestParticle())].trajectory.get(); n != nullptr;
       n = n->parent.get()) {
    path.emplace_back(n->scan_index, n->pose);
    if (n->scan_index <= from_scan) break;
  }
  std::reverse(path.begin(), path.end());
  return path;
}

int64_t RbpfSubmapStreamer::OldestNeededScan() const {
  // The first uncommitted scan and the origins of the submaps a finished one is tied to (the
  // last finished and the front active one).
  int64_t from = int64_t(next_scan_);
  if (builder_.started()) from = std::min(from, builder_.front().origin_key);
  if (have_previous_) from = std::min(from, previous_origin_scan_);
  return from;
}

absl::Status RbpfSubmapStreamer::AfterStep(const RbpfMapper& mapper) {
  if (!sink_status_.ok()) return sink_status_;
  const ProcessedPath path = BestPathFrom(mapper, OldestNeededScan());
  // The processed scan lag_steps back; the scans before it are committed.
  if (path.size() <= size_t(lag_steps_)) return absl::OkStatus();
  const int64_t anchor = path[path.size() - 1 - size_t(lag_steps_)].first;
  if (anchor <= int64_t(next_scan_)) return absl::OkStatus();
  return Commit(path, size_t(anchor));
}

absl::Status RbpfSubmapStreamer::Finish(const RbpfMapper& mapper) {
  if (!sink_status_.ok()) return sink_status_;
  const ProcessedPath path = BestPathFrom(mapper, OldestNeededScan());
  if (absl::Status s = Commit(path, scans_.size()); !s.ok()) return s;
  path_ = &path;
  builder_.Finish();
  path_ = nullptr;
  if (!sink_status_.ok()) return sink_status_;
  return sink_->Flush();
}

absl::Status RbpfSubmapStreamer::Commit(const ProcessedPath& path, size_t end) {
  path_ = &path;
  for (; next_scan_ < end && sink_status_.ok(); ++next_scan_) {
    const core::LaserScan& scan = scans_[next_scan_];
    if (scan.ranges_m.empty()) continue;  // as LocalSlam: a scan without beams has no pose
    const core::Pose2 laser = interpolator_.PoseOnPath(next_scan_, path) * scan.base_from_laser;
    committed_.push_back({scan.time_s, laser});
    committed_scans_.push_back(int64_t(next_scan_));
    filter_.Split(scan, &returns_, &free_rays_);
    core::VoxelFilter(returns_, submap_options_.point_filters.voxel_filter_size_m, &insert_points_);
    if (!builder_.started()) builder_.Start(laser, int64_t(next_scan_));
    builder_.AddScan(scan.time_s, laser, insert_points_, free_rays_, Eigen::Matrix3d::Zero(), int64_t(next_scan_));
  }
  path_ = nullptr;
  return sink_status_;
}

core::Pose2 RbpfSubmapStreamer::OriginOnPath(int64_t scan) const {
  const core::Pose2 laser = interpolator_.PoseOnPath(size_t(scan), *path_) * scans_[size_t(scan)].base_from_laser;
  return core::Pose2(laser.x(), laser.y(), 0.0);
}

void RbpfSubmapStreamer::OnSubmap(std::shared_ptr<core::Submap> submap, int64_t origin_scan) {
  if (!sink_status_.ok()) return;
  if (have_previous_ && path_ != nullptr) {
    // Both origins on the current path: the odometry between them from one trajectory.
    submap->previous_from_this = OriginOnPath(previous_origin_scan_).between(OriginOnPath(origin_scan));
  }
  have_previous_ = true;
  previous_origin_scan_ = origin_scan;
  ++submaps_;
  sink_status_ = sink_->Add(std::move(submap));
}

}  // namespace adit::frontend
