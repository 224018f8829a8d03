#include "backend/global_map.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <map>

#include "absl/strings/str_cat.h"

namespace adit::backend {

namespace {

struct Box {
  Eigen::Vector2d lo = Eigen::Vector2d::Constant(std::numeric_limits<double>::infinity());
  Eigen::Vector2d hi = Eigen::Vector2d::Constant(-std::numeric_limits<double>::infinity());
  void Add(const Eigen::Vector2d& p) { lo = lo.cwiseMin(p); hi = hi.cwiseMax(p); }
  bool Empty() const { return !(lo.x() <= hi.x() && lo.y() <= hi.y()); }
};

Box SubmapBoxInMap(const core::Pose2& map_from_submap, const core::GridGeometry& g) {
  Box box;
  const Eigen::Vector2d size(g.width * g.resolution_m, g.height * g.resolution_m);
  for (int cx = 0; cx <= 1; ++cx)
    for (int cy = 0; cy <= 1; ++cy)
      box.Add(map_from_submap * (g.origin_m + Eigen::Vector2d(cx * size.x(), cy * size.y())));
  return box;
}

}  // namespace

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
  core::GridGeometry geometry;
  geometry.resolution_m = options.resolution_m;
  if (items->empty() || all.Empty()) {
    items->clear();
    return geometry;
  }
  // Sizes in double first: a tiny resolution or a far-flung submap must be refused, not wrap
  // around int (the map is at most max_cells, so its sides fit an int once checked).
  geometry.origin_m = (all.lo / options.resolution_m).array().floor().matrix() * options.resolution_m;
  const double width = std::ceil((all.hi.x() - geometry.origin_m.x()) / options.resolution_m) + 1;
  const double height = std::ceil((all.hi.y() - geometry.origin_m.y()) / options.resolution_m) + 1;
  if (!(width * height <= double(options.max_cells)) || !(width <= double(options.max_cells)) ||
      !(height <= double(options.max_cells))) {
    return absl::ResourceExhaustedError(absl::StrCat(
        "global map of ", absl::SixDigits(width), "x", absl::SixDigits(height), " cells at ",
        options.resolution_m, " m exceeds the limit of ", options.max_cells, " cells"));
  }
  geometry.width = int(width);
  geometry.height = int(height);
  return geometry;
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
  std::array<float, 256> log_odds_of_byte{};
  for (int b = 1; b < 256; ++b) {
    const double prob = std::clamp(core::OccupancyGrid::ByteToProbability(uint8_t(b)), 0.02, 0.98);
    log_odds_of_byte[b] = float(std::log(prob / (1 - prob)));
  }
  std::vector<uint8_t> cells;
  for (const Item& item : items) {
    const core::GridGeometry& g = item.submap->grid_geometry;
    const Box b = SubmapBoxInMap(item.map_from_submap, g);
    const core::Pose2 submap_from_map = item.map_from_submap.inverse();
    const Eigen::Matrix2d r = submap_from_map.rotation();
    const Eigen::Vector2d t = submap_from_map.translation();
    // The submap's cells in the map, clamped in double (a submap far outside the region would
    // overflow an int cell index).
    const Eigen::Vector2d lo =
        ((b.lo - geometry.origin_m) / options.resolution_m).array().floor().matrix();
    const Eigen::Vector2d hi =
        ((b.hi - geometry.origin_m) / options.resolution_m).array().floor().matrix();
    if (!(lo.x() <= geometry.width - 1 && lo.y() <= geometry.height - 1 && hi.x() >= 0 &&
          hi.y() >= 0)) {
      continue;  // outside the region drawn
    }
    item.submap->grid_cells.DecodeInto(&cells);  // only the submaps the region shows
    const int x0 = int(std::max(0.0, lo.x()));
    const int x1 = int(std::min(double(geometry.width - 1), hi.x()));
    const int y0 = int(std::max(0.0, lo.y()));
    const int y1 = int(std::min(double(geometry.height - 1), hi.y()));
    for (int y = y0; y <= y1; ++y) {
      for (int x = x0; x <= x1; ++x) {
        // Nearest submap cell under this map cell's centre.
        const Eigen::Vector2d p = r * map.CellCenter(x, y) + t;
        const Eigen::Vector2d c = (p - g.origin_m) / g.resolution_m;
        const int sx = int(std::floor(c.x())), sy = int(std::floor(c.y()));
        if (sx < 0 || sy < 0 || sx >= g.width || sy >= g.height) continue;
        const uint8_t byte = cells[size_t(sy) * g.width + sx];
        if (byte == 0) continue;
        map.SetLogOdds(x, y, map.LogOdds(x, y) + log_odds_of_byte[byte]);
      }
    }
  }
  for (int y = 0; y < geometry.height; ++y)
    for (int x = 0; x < geometry.width; ++x) {
      if (map.IsKnown(x, y)) map.SetLogOdds(x, y, std::clamp(map.LogOdds(x, y), -50.f, 50.f));
    }
  return map;
}

}  // namespace adit::backend
