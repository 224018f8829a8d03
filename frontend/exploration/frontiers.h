// Frontiers on an exploration grid (docs/design.md "Exploration"; Yamauchi 1997, with the
// utility of Burgard et al. 2005): a frontier cell is a free cell with an unknown 4-neighbour,
// cells outside the raster counting as unknown (so free space running off the map's box is a
// frontier, not the end of the world). Frontier cells are grouped 8-connected into frontiers; a
// frontier smaller than min_cells is noise. Each frontier's goal is the frontier cell that is
// cheapest to reach: the robot (a disc of robot_radius_m) reaches it when some cell it fits on
// within goal_tolerance_m is on the path field. Its gain is the unknown area a laser at the goal
// would see within sensor_range_m (64 rays, each stopped by the first occupied cell; unknown
// behind a wall is not gain); its utility is gain_m2 − cost_weight_m2_per_m × path cost.
// Thread-safety: a pure function.
#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "absl/status/status.h"
#include "frontend/exploration/exploration_grid.h"

namespace adit::exploration {

struct FrontierOptions {
  double robot_radius_m = 0.3;        // the disc the robot fits in (its clearance), [0, 5] m
  double goal_tolerance_m = 0.6;      // a frontier cell this close to a reachable cell is reached
  double sensor_range_m = 4.0;        // the gain rays' length, (0, 50] m
  int min_cells = 8;                  // smaller frontiers are ignored, [1, 1e6]
  double cost_weight_m2_per_m = 1.0;  // m² of gain that one metre of path is worth, [0, 1e3]
  double start_snap_m =
      1.0;  // a robot inside the clearance margin starts from a fit cell this near
  absl::Status Validate() const;
};

struct Frontier {
  int64_t cells = 0;
  Eigen::Vector2d centroid_m = Eigen::Vector2d::Zero();
  Eigen::Vector2d goal_m = Eigen::Vector2d::Zero();  // the cheapest frontier cell's centre
  double facing_rad = 0;  // from the goal towards its unknown neighbours: where to look
  bool reachable = false;
  double path_cost_m = 0;  // to the goal (+inf when unreachable)
  double gain_m2 = 0;
  double utility = 0;  // −inf when unreachable
};

struct FrontierSearch {
  std::vector<Frontier> frontiers;  // best utility first; unreachable ones last
  int64_t frontier_cells = 0;
  int64_t reachable = 0;    // frontiers with a path
  bool start_fits = false;  // the robot (or a cell within start_snap_m) fits on free space
  Eigen::Vector2d start_m = Eigen::Vector2d::Zero();  // the centre of the cell paths start from
};

FrontierSearch FindFrontiers(const ExplorationGrid& grid, const Eigen::Vector2d& robot_m,
                             const FrontierOptions& options);

}  // namespace adit::exploration
