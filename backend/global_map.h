// Assembles the global occupancy map from the submap grids at their optimised poses
// (docs/design.md data flow step 5). Each submap's cells are resampled into the map frame and
// fused as a sum of log-odds, so evidence from overlapping submaps (and robots) adds up.
// A map draws the submaps of one connected component (MapSnapshot::robot_component) only: the
// map frames of different components are unrelated, so drawing them together would be wrong.
// Thread-safety: pure function of an immutable snapshot; safe from any thread.
#pragma once

#include <cstdint>
#include <optional>

#include <Eigen/Core>

#include "absl/status/statusor.h"
#include "backend/types/map_snapshot.h"
#include "core/occupancy_grid.h"

namespace adit::backend {

struct GlobalMapOptions {
  double resolution_m = 0.05;
  // Optional region of interest in the map frame: [min, max] corners. Empty = everything.
  std::optional<Eigen::Vector2d> region_min_m;
  std::optional<Eigen::Vector2d> region_max_m;
  // The component to draw (its id: the smallest robot id in it). -1: LargestComponent().
  int32_t component = -1;
  int64_t max_cells = 64LL << 20;     // refuse to build larger maps (ResourceExhausted)
};

// The component a map draws by default: the one with the most submaps, ties to the smallest
// component id; -1 when the snapshot has no submap.
int32_t LargestComponent(const MapSnapshot& snapshot);

absl::StatusOr<core::OccupancyGrid> AssembleGlobalMap(const MapSnapshot& snapshot,
                                                      const GlobalMapOptions& options = {});

// The geometry AssembleGlobalMap would draw (width = height = 0 for an empty map), with the
// same refusals (ResourceExhausted beyond options.max_cells, computed in double: never an
// overflowed size). Lets a caller budget the memory of a build before starting it.
absl::StatusOr<core::GridGeometry> GlobalMapGeometry(const MapSnapshot& snapshot,
                                                     const GlobalMapOptions& options = {});

}  // namespace adit::backend
