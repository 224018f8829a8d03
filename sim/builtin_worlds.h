// Procedural worlds for the simulator, each with the default waypoint route that drives its
// loops, generated from parameters and a seed (the seed places the wall features: door
// recesses, cabinets, boxes, pillar roughness; the layout is fixed by the parameters).
//   corridor_loop       a long corridor ending in a loop of corridors: the Sieg Hall shape of
//                       seed 000 Fig. 1. Route: down the corridor, once round the loop, back.
//   nested_loops        two nested loops (seed 000 Fig. 4/10): an outer ring of corridors with a
//                       cross corridor making a smaller loop inside it. Route: the outer loop,
//                       the inner loop, the outer loop again.
//   parallel_hallways   parallel, alike hallways joined at both ends (Groundhog Fig. 7, the
//                       data-association trap). Route: a serpentine through every hallway, then
//                       back along the end corridor to the first one.
//   mine_grid           a room-and-pillar mine: a grid of square pillars between roadways, nearly
//                       featureless. Route: round the outer roadways and through the middle ones.
// Walls are carved out of solid rock (World::Fill + ClearRectangle), so every world is closed.
// Thread-safety: pure functions.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>

#include "absl/status/statusor.h"
#include "core/pose2.h"
#include "sim/world.h"

namespace adit::sim {

struct SimWorld {
  std::string name;
  World world;
  core::Pose2 start;                       // the robot's true start pose
  std::vector<Eigen::Vector2d> route;      // waypoints after the start
};

struct BuiltinWorldInfo {
  std::string name;
  std::string description;
};

// Door recesses, cabinets and boxes along the walls (0 = bare walls).
struct WallFeatureOptions {
  double mean_spacing_m = 4.0;  // mean distance between features along a wall
  double recess_depth_m = 0.3;
  double box_size_m = 0.5;
};

struct CorridorLoopOptions {
  double corridor_length_m = 40.0;  // the straight corridor before the loop
  double loop_width_m = 18.0;
  double loop_height_m = 12.0;
  double corridor_width_m = 2.2;
  WallFeatureOptions features;
};

struct NestedLoopsOptions {
  double outer_width_m = 30.0;
  double outer_height_m = 20.0;
  double inner_width_m = 17.0;  // the cross corridor's distance from the left side
  double corridor_width_m = 2.2;
  WallFeatureOptions features;
};

struct ParallelHallwaysOptions {
  int hallways = 3;
  double length_m = 30.0;
  double spacing_m = 6.0;  // centre to centre
  double corridor_width_m = 2.0;
  WallFeatureOptions features = {.mean_spacing_m = 6.0};
};

struct MineGridOptions {
  int pillars_x = 3, pillars_y = 2;
  double pillar_size_m = 6.0;
  double roadway_width_m = 4.0;
  double roughness_m = 0.15;  // seeded jitter of each pillar side (the rock is not square)
};

SimWorld MakeCorridorLoop(const CorridorLoopOptions& options, uint64_t seed);
SimWorld MakeNestedLoops(const NestedLoopsOptions& options, uint64_t seed);
SimWorld MakeParallelHallways(const ParallelHallwaysOptions& options, uint64_t seed);
SimWorld MakeMineGrid(const MineGridOptions& options, uint64_t seed);

// The built-in worlds with their default options.
std::vector<BuiltinWorldInfo> BuiltinWorlds();
// NotFound naming the known worlds for an unknown name.
absl::StatusOr<SimWorld> MakeBuiltinWorld(std::string_view name, uint64_t seed);

// Length of the polyline start -> route.
double RouteLength(const SimWorld& world);

}  // namespace adit::sim
