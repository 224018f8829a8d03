// RbpfSubmapStreamer: the best particle's trajectory as one robot's submaps for a map server
// (issue 11, `adit rbpf --server`), through the same core::SubmapSink seam as `adit run`. The
// particles' poses are revised by every resampling (the best particle changes, and with it its
// ancestry in the trajectory tree), a server's submaps are not: so a scan is committed only
// once RbpfOptions::submap_lag_steps processed scans followed it, with its pose on the best
// particle's path at that time (a scan between processed ones blended from the two around it,
// as RunRbpf's trajectory: ScanPoseInterpolator). Committed scans go, in order, through the
// front-end's ScanReturnFilter and SubmapBuilder (frontend/submap_builder.h): the same beams,
// motion filter, grids, points and submap cuts as LocalSlam's, so the server sees submaps like
// any other robot's; each one is handed to the sink when the builder finishes it, once, and
// never revised. The sequential constraint (previous_from_this) between two submaps is the
// relative pose of their origins on one path: the best particle's when the later one is
// finished (the earlier one's own pose may have come from another). Finish() commits the rest
// from the final best path, finishes the last submap and flushes the sink.
// The poses sent are the laser's, as LocalSlam's, in the filter's map frame (the odometry frame
// of the first scan).
// Thread-safety: none; one caller, after each RbpfMapper::Process.
#pragma once

#include <cstdint>
#include <span>
#include <vector>

#include "absl/status/status.h"
#include "core/laser_scan.h"
#include "core/pose2.h"
#include "core/submap_sink.h"
#include "frontend/frontend_options.h"
#include "frontend/rbpf/rbpf_mapper.h"
#include "frontend/rbpf/rbpf_options.h"
#include "frontend/rbpf/scan_pose_interpolator.h"
#include "frontend/scan_return_filter.h"
#include "frontend/submap_builder.h"

namespace adit::frontend {

class RbpfSubmapStreamer {
 public:
  // `scans` (the log's, in order; processed or not) and `sink` must outlive the streamer;
  // `submap_options` must be valid (FrontendOptions::Validate). `robot` goes into the ids.
  RbpfSubmapStreamer(std::span<const core::LaserScan> scans, const RbpfOptions& options,
                     const FrontendOptions& submap_options, int32_t robot, core::SubmapSink* sink);

  // After mapper.Process: commits the scans before the processed scan submap_lag_steps back on
  // the best particle's path. The sink's first error (after it nothing more is sent).
  absl::Status AfterStep(const RbpfMapper& mapper);
  // After the last scan: commits the rest from the best particle's path, finishes the last
  // submap, flushes the sink.
  absl::Status Finish(const RbpfMapper& mapper);

  int64_t submaps() const { return submaps_; }
  // The laser pose (map frame) each committed scan was sent with, in order, and its scan index.
  const std::vector<core::TimedPose2>& committed() const { return committed_; }
  const std::vector<int64_t>& committed_scans() const { return committed_scans_; }

 private:
  // The best particle's processed-scan poses from the one at or before `from_scan` on.
  static ProcessedPath BestPathFrom(const RbpfMapper& mapper, int64_t from_scan);
  // The oldest scan a commit may need the path at.
  int64_t OldestNeededScan() const;
  // Commits scans [next_scan_, end) with poses on `path`.
  absl::Status Commit(const ProcessedPath& path, size_t end);
  void OnSubmap(std::shared_ptr<core::Submap> submap, int64_t origin_scan);
  // A submap origin (translation of the laser pose, as SubmapBuilder places it) on `path_`.
  core::Pose2 OriginOnPath(int64_t scan) const;

  std::span<const core::LaserScan> scans_;
  int lag_steps_;
  core::SubmapSink* sink_;
  ScanPoseInterpolator interpolator_;
  ScanReturnFilter filter_;
  SubmapBuilder builder_;
  FrontendOptions submap_options_;
  size_t next_scan_ = 0;           // first scan not committed yet
  const ProcessedPath* path_ = nullptr;  // the path of the current Commit (for OnSubmap)
  bool have_previous_ = false;
  int64_t previous_origin_scan_ = 0;  // origin of the last finished submap
  absl::Status sink_status_;
  int64_t submaps_ = 0;
  std::vector<core::TimedPose2> committed_;
  std::vector<int64_t> committed_scans_;
  core::PointCloud2 returns_, free_rays_, insert_points_;
};

}  // namespace adit::frontend
