#include "backend/global_map.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <map>

#include "backend/map_draw.h"
#include "core/grid_geometry.h"

namespace adit::backend {

using map_draw::Box;
using map_draw::SubmapBoxInMap;

int32_t LargestComponent(const MapSnapshot& snapshot) {
  std::map<int32_t, int64_t> submaps;  // component → submaps
  for (const auto& [id, submap] : snapshot.submaps) ++submaps[snapshot.ComponentOf(id.robot)];
  int32_t best = -1;
  int64_t most = 0;
  for (const auto& [component, count] : submaps) {  // ascending id: the first of a tie wins
    if (count > most) {
      best = component;
      most = count;
    }
  }
  return best;
}

namespace {

struct Item {
  core::Pose2 map_from_submap;
  const core::Submap* submap;
};

// The submaps drawn and the geometry of the map (width = height = 0: nothing to draw).
absl::StatusOr<core::GridGeometry> Layout(const MapSnapshot& snapshot,
                                          const GlobalMapOptions& options,
                                          std::vector<Item>* items) {
  if (!(options.resolution_m > 0) || !std::isfinite(options.resolution_m)) {
    return absl::InvalidArgumentError("resolution_m must be positive");
  }
  const int32_t component = options.component >= 0 ? options.component : LargestComponent(snapshot);
  Box all;
  for (const auto& [id, submap] : snapshot.submaps) {
    if (snapshot.ComponentOf(id.robot) != component) continue;
    const auto pose = snapshot.submap_poses.find(id);
    if (pose == snapshot.submap_poses.end()) continue;
    const core::GridGeometry& g = submap->grid_geometry;
    if (g.width <= 0 || g.height <= 0) continue;
    if (submap->grid_cells.size() != size_t(g.width) * size_t(g.height)) continue;
    items->push_back({pose->second, submap.get()});
    const Box b = SubmapBoxInMap(pose->second, g);
    all.Add(b.lo);
    all.Add(b.hi);
  }
  if (options.region_min_m && options.region_max_m) {
    all.lo = options.region_min_m->cwiseMax(all.lo);
    all.hi = options.region_max_m->cwiseMin(all.hi);
  }
  if (items->empty() || all.Empty()) {
    items->clear();
    core::GridGeometry geometry;
    geometry.resolution_m = options.resolution_m;
    return geometry;
  }
  return core::GridCoveringBox(all.lo, all.hi, options.resolution_m, options.max_cells, "global map");
}

}  // namespace

absl::StatusOr<core::GridGeometry> GlobalMapGeometry(const MapSnapshot& snapshot,
                                                     const GlobalMapOptions& options) {
  std::vector<Item> items;
  return Layout(snapshot, options, &items);
}

absl::StatusOr<core::OccupancyGrid> AssembleGlobalMap(const MapSnapshot& snapshot,
                                                      const GlobalMapOptions& options) {
  std::vector<Item> items;
  absl::StatusOr<core::GridGeometry> layout = Layout(snapshot, options, &items);
  if (!layout.ok()) return layout.status();
  const core::GridGeometry& geometry = *layout;
  core::OccupancyGridOptions grid_options;
  grid_options.resolution_m = options.resolution_m;
  grid_options.min_log_odds = -50;
  grid_options.max_log_odds = 50;
  if (items.empty()) return core::OccupancyGrid(grid_options);

  // The submaps' log-odds are summed in the map itself (unclamped, then clamped once): the map
  // is the only full-size buffer, and each submap's cells are decoded one submap at a time.
  core::OccupancyGrid map(grid_options, geometry);
  // The map's cell (0, 0) on the lattice (its origin is a multiple of the resolution).
  const core::LatticeCell origin = core::LatticeOrigin(geometry);
  const int64_t x0 = origin.x, y0 = origin.y;
  std::vector<uint8_t> cells;
  for (const Item& item : items) {
    const core::GridGeometry& g = item.submap->grid_geometry;
    const Box b = SubmapBoxInMap(item.map_from_submap, g);
    const double lo_x = std::floor(b.lo.x() / options.resolution_m) - double(x0);
    const double lo_y = std::floor(b.lo.y() / options.resolution_m) - double(y0);
    const double hi_x = std::floor(b.hi.x() / options.resolution_m) - double(x0);
    const double hi_y = std::floor(b.hi.y() / options.resolution_m) - double(y0);
    if (!(lo_x <= geometry.width - 1 && lo_y <= geometry.height - 1 && hi_x >= 0 && hi_y >= 0)) {
      continue;  // outside the region drawn
    }
    item.submap->grid_cells.DecodeInto(&cells);  // only the submaps the region shows
    map_draw::DrawSubmap(item.map_from_submap, g, cells.data(), options.resolution_m, x0, y0,
                         x0 + geometry.width - 1, y0 + geometry.height - 1,
                         [&](int64_t x, int64_t y, float log_odds) {
                           const int ix = int(x - x0), iy = int(y - y0);
                           map.SetLogOdds(ix, iy, map.LogOdds(ix, iy) + log_odds);
                         });
  }
  const float limit = map_draw::kMapLogOddsLimit;
  for (int y = 0; y < geometry.height; ++y)
    for (int x = 0; x < geometry.width; ++x) {
      if (map.IsKnown(x, y)) map.SetLogOdds(x, y, std::clamp(map.LogOdds(x, y), -limit, limit));
    }
  return map;
}

}  // namespace adit::backend
