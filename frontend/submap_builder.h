// SubmapBuilder: one robot's submaps from scans whose poses are known (docs/design.md "Scan matching
// and submaps"; Hess et al. 2016 §IV's two overlapping active submaps; Groundhog §3's local
// maps). Scans come in order, each with its pose in the robot's local frame (the laser's);
// every scan's pose goes to the front (oldest) active submap, which owns it; a scan that moved
// enough since the last inserted one (motion filter) is inserted into every active submap. A
// new submap starts when the newest has half of `submap_insertions` or `submap_travel_m`; the
// front one is finished after all of either (once the next has a quarter) and handed to the
// callback at once as a core::Submap: the cropped grid's bytes, the voxel-filtered points, the
// poses of the scans it owns, the sequential constraint to the previous submap with its
// covariance (sequential σ of the travel between the two plus the covariance given for the
// scan that placed its origin). Used by LocalSlam (poses from its scan matching, which matches
// against front()) and by the RBPF's submap streaming (poses from the best particle's path), so
// a server sees the same kind of submaps from both.
// Thread-safety: none; one thread adds scans and receives the callbacks.
#pragma once

#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <vector>

#include <Eigen/Core>

#include "core/laser_scan.h"
#include "core/matching/correlative_scan_matcher.h"
#include "core/matching/probability_grid.h"
#include "core/matching/probability_grid_inserter.h"
#include "core/pose2.h"
#include "core/submap.h"
#include "frontend/frontend_options.h"

namespace adit::frontend {

class SubmapBuilder {
 public:
  struct ActiveSubmap {
    int64_t index = 0;
    int64_t origin_key = 0;  // the caller's key of the scan that placed the origin
    core::Pose2 local_pose;  // local_from_submap (translation only)
    core::ProbabilityGrid grid;
    core::PointCloud2 points;  // inserted returns, submap frame
    std::vector<core::TimedPose2> scan_poses;  // owned scans, submap frame
    int insertions = 0;
    double travel_m = 0;
    double first_time_s = 0, last_time_s = 0;
    bool has_time = false;
    Eigen::Matrix3d origin_covariance = Eigen::Matrix3d::Zero();
    // LocalSlam's search grids of this submap (the builder does not use them).
    core::FastCorrelativeScanMatcher matcher;
    int insertions_at_rebuild = -1;

    ActiveSubmap(double resolution_m, int depth) : grid(resolution_m), matcher(depth) {}
  };
  // A finished submap and the key of the scan that placed its origin.
  using SubmapCallback = std::function<void(std::shared_ptr<core::Submap>, int64_t origin_key)>;

  // `options` must be valid (FrontendOptions::Validate); `robot` goes into the submaps' ids.
  SubmapBuilder(const FrontendOptions& options, int32_t robot, SubmapCallback on_submap);

  // Before the first scan: the first submap, its origin at `local_pose` (translation only).
  void Start(const core::Pose2& local_pose, int64_t key);
  bool started() const { return !active_.empty(); }
  // The oldest active submap (scans are matched against it and owned by it); after Start.
  ActiveSubmap& front() { return *active_.front(); }
  const ActiveSubmap& front() const { return *active_.front(); }

  // The next scan at `local_pose` (laser in the local frame; Start first): counts its travel
  // for every active submap, gives its pose to the front one, and inserts `insert_points`
  // (returns) and `free_rays` (laser frame) when it passes the motion filter and has returns.
  // `origin_covariance` is kept for a submap whose origin this insertion places. `key`
  // identifies the scan for the callback (e.g. its index in the log). Returns whether it was
  // inserted.
  bool AddScan(double time_s, const core::Pose2& local_pose, const core::PointCloud2& insert_points,
               const core::PointCloud2& free_rays, const Eigen::Matrix3d& origin_covariance,
               int64_t key);
  // Finishes the front submap when it owns scans (the one that owns the last scans) and drops
  // the others: everything inserted into them is in a finished one too. AddScan afterwards
  // starts nothing new (call Start again for a new sequence).
  void Finish();

  int64_t inserted() const { return inserted_; }
  int64_t submaps_finished() const { return submaps_finished_; }
  double seconds_insert() const { return seconds_insert_; }

 private:
  void Insert(double time_s, const core::Pose2& local_pose, const core::PointCloud2& insert_points,
              const core::PointCloud2& free_rays, const Eigen::Matrix3d& origin_covariance, int64_t key);
  void FinishFront();

  FrontendOptions options_;
  int32_t robot_;
  SubmapCallback on_submap_;
  core::ProbabilityGridInserter inserter_;
  std::deque<std::unique_ptr<ActiveSubmap>> active_;
  int64_t next_submap_index_ = 0;
  bool have_last_ = false;
  core::Pose2 last_local_pose_;
  bool have_inserted_ = false;
  core::Pose2 last_inserted_pose_;
  double last_inserted_time_s_ = 0;
  core::Pose2 last_finished_local_pose_;  // local pose of the last finished submap
  bool have_finished_ = false;
  int64_t inserted_ = 0;
  int64_t submaps_finished_ = 0;
  double seconds_insert_ = 0;
};

}  // namespace adit::frontend
