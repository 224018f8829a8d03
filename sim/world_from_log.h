// A simulated world drawn from a laser log (issue 24's "worlds that nobody wrote by hand"): the
// scans are inserted at known laser poses into a log-odds occupancy grid (core/occupancy_grid.h),
// and the world's free space is the set of cells observed free (occupancy probability below
// `free_below`, and not in a sliver thinner than the opening; the strip the robot drove along
// is always free) that are 4-connected to a cell the laser stood on. Everything else is solid:
// walls, clutter, and space the log never looked into. The world is therefore closed wherever
// the log did not look, a simulated robot cannot drive into the unobserved, and its laser sees a
// wall where the log's view ended. The poses are a corrected log's own (the carmen-corrected
// logs: every FLASER pose is the corrected one) or an estimate such as `adit run`'s
// trajectory.txt or a simulator's LOG.truth (one laser pose per scan).
// Written as a ROS map_server map (core/map_io.h: 0 solid, 254 free) that `--world MAP.yaml`
// reads back (sim::World::FromRosMap).
// Thread-safety: a pure function.
#pragma once

#include <cstdint>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "core/laser_scan.h"
#include "core/map_io.h"
#include "core/pose2.h"

namespace adit::sim {

struct WorldFromScansOptions {
  double resolution_m = 0.05;  // cell size of the world image, in [0.01, 1] m
  double min_range_m = 0.05;   // shorter readings are dropped (the robot's own body)
  // A cell is free when its occupancy probability is below this, in (0, 0.5]: with the grid's
  // default log-odds one miss more than hits (0.40) is free, a wall hit as often as crossed is not.
  double free_below = 0.45;
  // Free space narrower than about twice this (a morphological opening with a square of this
  // half-width, in [0, 2] m) is made solid: the thin wedges that rays through windows, glass and
  // door gaps leave, where no robot fits. 0: off.
  double opening_m = 0.15;
  // The robot drove between consecutive laser poses: a band of this half-width (in [0, 2] m; 0:
  // off) along each step is free, so the path stays connected where people stood beside it, or
  // glass or a door gap left less than the opening. Steps longer than max_path_step_m (a jump in
  // the log) are not carved.
  double path_clearance_m = 0.2;
  double max_path_step_m = 3.0;
  absl::Status Validate() const;
};

struct DrawnWorld {
  core::MapImage image;    // 0 = solid, 254 = free; origin and resolution of the grid
  int64_t scans = 0;       // scans inserted
  int64_t free_cells = 0;  // cells of the connected free space
  double free_area_m2 = 0;
  int64_t poses_on_free = 0;  // laser poses whose cell is in the free space
  // Observed free but not in the world: slivers removed by the opening, and free space not
  // connected to the path (seen through gaps).
  int64_t dropped_free_cells = 0;
};

// `map_from_laser[i]` is the laser pose of `scans[i]`. Errors: sizes differ, no scan, options out
// of range, or no laser pose on a free cell.
absl::StatusOr<DrawnWorld> DrawWorldFromScans(const std::vector<core::LaserScan>& scans,
                                              const std::vector<core::Pose2>& map_from_laser,
                                              const WorldFromScansOptions& options = {});

}  // namespace adit::sim
