#include "backend/tiled_map.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <set>

#include "absl/strings/str_cat.h"
#include "backend/map_draw.h"
#include "core/grid_geometry.h"

namespace adit::backend {

namespace {

double Seconds(std::chrono::steady_clock::duration d) {
  return std::chrono::duration<double>(d).count();
}

int64_t FloorDiv(int64_t a, int64_t b) { return a >= 0 ? a / b : -((-a + b - 1) / b); }

// The tiles a submap's box covers (empty for a box beyond the int32 tile range).
std::vector<TileKey> TilesOf(const map_draw::Box& box, double res, int size) {
  std::vector<TileKey> tiles;
  const double s = double(size) * res;
  const double tx0 = std::floor(box.lo.x() / s), tx1 = std::floor(box.hi.x() / s);
  const double ty0 = std::floor(box.lo.y() / s), ty1 = std::floor(box.hi.y() / s);
  constexpr double kLimit = 1 << 30;
  if (!(tx0 >= -kLimit && ty0 >= -kLimit && tx1 <= kLimit && ty1 <= kLimit)) return tiles;
  if ((tx1 - tx0 + 1) * (ty1 - ty0 + 1) > 1 << 20) return tiles;  // no submap is that large
  for (int32_t ty = int32_t(ty0); ty <= int32_t(ty1); ++ty)
    for (int32_t tx = int32_t(tx0); tx <= int32_t(tx1); ++tx) tiles.emplace_back(tx, ty);
  return tiles;
}

// Largest displacement of the submap grid's corners between two poses of it.
double CornerMotion(const core::Pose2& a, const core::Pose2& b, const core::GridGeometry& g) {
  const Eigen::Vector2d size(g.width * g.resolution_m, g.height * g.resolution_m);
  double most = 0;
  for (int cx = 0; cx <= 1; ++cx)
    for (int cy = 0; cy <= 1; ++cy) {
      const Eigen::Vector2d p = g.origin_m + Eigen::Vector2d(cx * size.x(), cy * size.y());
      most = std::max(most, (a * p - b * p).norm());
    }
  return most;
}

bool Drawable(const core::Submap& submap) {
  const core::GridGeometry& g = submap.grid_geometry;
  return g.width > 0 && g.height > 0 &&
         submap.grid_cells.size() == size_t(g.width) * size_t(g.height);
}

}  // namespace

uint64_t DecodedCellsCache::BeginPass() {
  absl::MutexLock lock(&mutex_);
  return ++tick_;
}

std::shared_ptr<const std::vector<uint8_t>> DecodedCellsCache::Get(
    const std::shared_ptr<const core::Submap>& submap, uint64_t pass) {
  const core::SubmapId id = submap->id;
  {
    absl::MutexLock lock(&mutex_);
    const auto it = entries_.find(id);
    if (it != entries_.end() && it->second.source.lock() == submap) {
      it->second.last_use = ++tick_;
      ++stats_.hits;
      return it->second.cells;
    }
  }
  // Decoded outside the lock (two threads missing the same submap both decode it).
  auto cells = std::make_shared<const std::vector<uint8_t>>(submap->grid_cells.Decode());
  absl::MutexLock lock(&mutex_);
  ++stats_.misses;
  if (const auto it = entries_.find(id); it != entries_.end()) {  // stale, or decoded meanwhile
    stats_.bytes -= it->second.cells->size();
    entries_.erase(it);
  }
  const size_t need = cells->size();
  if (stats_.bytes + need > max_bytes_) DropExpiredLocked();
  while (stats_.bytes + need > max_bytes_) {
    // The least recently used entry not used in this pass.
    auto victim = entries_.end();
    for (auto it = entries_.begin(); it != entries_.end(); ++it) {
      if (it->second.last_use < pass &&
          (victim == entries_.end() || it->second.last_use < victim->second.last_use)) {
        victim = it;
      }
    }
    if (victim == entries_.end()) {
      ++stats_.not_kept;
      stats_.entries = entries_.size();
      return cells;
    }
    stats_.bytes -= victim->second.cells->size();
    entries_.erase(victim);
    ++stats_.evictions;
  }
  entries_[id] = Entry{submap, cells, ++tick_};
  stats_.bytes += need;
  stats_.entries = entries_.size();
  return cells;
}

void DecodedCellsCache::DropExpired() {
  absl::MutexLock lock(&mutex_);
  DropExpiredLocked();
}

void DecodedCellsCache::DropExpiredLocked() {
  for (auto it = entries_.begin(); it != entries_.end();) {
    if (it->second.source.expired()) {
      stats_.bytes -= it->second.cells->size();
      it = entries_.erase(it);
    } else {
      ++it;
    }
  }
  stats_.entries = entries_.size();
}

DecodedCellsCache::Stats DecodedCellsCache::stats() const {
  absl::MutexLock lock(&mutex_);
  return stats_;
}

TiledMap::TiledMap(const TiledMapOptions& options, int32_t component, uint64_t version,
                   MapTiles tiles, std::optional<std::pair<Eigen::Vector2d, Eigen::Vector2d>> bounds_m)
    : options_(options),
      component_(component),
      version_(version),
      tiles_(std::move(tiles)),
      bounds_m_(std::move(bounds_m)) {}

std::vector<std::shared_ptr<const MapTile>> TiledMap::ChangedSince(uint64_t since_version) const {
  std::vector<std::shared_ptr<const MapTile>> changed;
  for (const auto& [key, tile] : tiles_) {
    if (since_version == 0 || tile->version > since_version) changed.push_back(tile);
  }
  return changed;
}

Eigen::Vector2d TiledMap::TileOrigin(int32_t tile_x, int32_t tile_y) const {
  const double s = double(options_.tile_size_cells) * options_.resolution_m;
  return Eigen::Vector2d(tile_x * s, tile_y * s);
}

namespace {

// AssembleGlobalMap's layout over the drawn submaps' box `bounds` at `res`: the region's part of
// it, origin on the lattice; width = height = 0 when nothing is to be drawn.
absl::StatusOr<core::GridGeometry> CutGeometry(
    const std::optional<std::pair<Eigen::Vector2d, Eigen::Vector2d>>& bounds, double res,
    const std::optional<Eigen::Vector2d>& region_min_m,
    const std::optional<Eigen::Vector2d>& region_max_m, int64_t max_cells) {
  core::GridGeometry geometry;
  geometry.resolution_m = res;
  if (!bounds) return geometry;
  Eigen::Vector2d lo = bounds->first, hi = bounds->second;
  if (region_min_m && region_max_m) {
    lo = region_min_m->cwiseMax(lo);
    hi = region_max_m->cwiseMin(hi);
  }
  if (!(lo.x() <= hi.x() && lo.y() <= hi.y())) return geometry;
  return core::GridCoveringBox(lo, hi, res, max_cells, "global map");
}

core::OccupancyGridOptions MapGridOptions(double res) {
  core::OccupancyGridOptions grid_options;
  grid_options.resolution_m = res;
  grid_options.min_log_odds = -map_draw::kMapLogOddsLimit;
  grid_options.max_log_odds = map_draw::kMapLogOddsLimit;
  return grid_options;
}

}  // namespace

std::optional<int> TileResolutionFactor(double tile_resolution_m, double resolution_m) {
  if (!(tile_resolution_m > 0) || !(resolution_m > 0) || !std::isfinite(resolution_m)) {
    return std::nullopt;
  }
  const double ratio = resolution_m / tile_resolution_m;
  if (!(ratio >= 1.5 && ratio <= 1 << 20)) return std::nullopt;
  const int k = int(std::lround(ratio));
  if (!(std::abs(resolution_m - k * tile_resolution_m) <= 1e-9 * resolution_m)) return std::nullopt;
  return k;
}

absl::StatusOr<core::OccupancyGrid> TiledMap::Assemble(std::optional<Eigen::Vector2d> region_min_m,
                                                       std::optional<Eigen::Vector2d> region_max_m,
                                                       int64_t max_cells) const {
  const double res = options_.resolution_m;
  const core::OccupancyGridOptions grid_options = MapGridOptions(res);
  // The geometry of AssembleGlobalMap's Layout: the submaps' boxes within the region.
  absl::StatusOr<core::GridGeometry> layout =
      CutGeometry(bounds_m_, res, region_min_m, region_max_m, max_cells);
  if (!layout.ok()) return layout.status();
  const core::GridGeometry& geometry = *layout;
  if (geometry.width == 0) return core::OccupancyGrid(grid_options);
  std::vector<uint8_t> bytes(size_t(geometry.width) * size_t(geometry.height), 0);
  const int s = options_.tile_size_cells;
  const core::LatticeCell origin = core::LatticeOrigin(geometry);
  const int64_t x0 = origin.x, y0 = origin.y;
  const int64_t x1 = x0 + geometry.width - 1, y1 = y0 + geometry.height - 1;
  for (int64_t ty = FloorDiv(y0, s); ty <= FloorDiv(y1, s); ++ty) {
    for (int64_t tx = FloorDiv(x0, s); tx <= FloorDiv(x1, s); ++tx) {
      const MapTile* tile = tiles_.Find(int32_t(tx), int32_t(ty));
      if (tile == nullptr || tile->cells.empty()) continue;
      const uint8_t* cells = tile->cells.data();
      const int64_t cx0 = std::max(x0, tx * s), cx1 = std::min(x1, tx * s + s - 1);
      const int64_t cy0 = std::max(y0, ty * s), cy1 = std::min(y1, ty * s + s - 1);
      for (int64_t y = cy0; y <= cy1; ++y) {
        const uint8_t* from = cells + size_t(y - ty * s) * s + size_t(cx0 - tx * s);
        uint8_t* to = bytes.data() + size_t(y - y0) * geometry.width + size_t(cx0 - x0);
        std::copy(from, from + (cx1 - cx0 + 1), to);
      }
    }
  }
  return core::OccupancyGrid::FromBytes(grid_options, geometry, bytes);
}

absl::StatusOr<core::OccupancyGrid> TiledMap::AssembleCoarse(
    int factor, double resolution_m, std::optional<Eigen::Vector2d> region_min_m,
    std::optional<Eigen::Vector2d> region_max_m, int64_t max_cells) const {
  if (factor < 2 || TileResolutionFactor(options_.resolution_m, resolution_m) != factor) {
    return absl::InvalidArgumentError(absl::StrCat(
        "resolution ", resolution_m, " m is not ", factor, " x the tiles' ", options_.resolution_m, " m"));
  }
  const core::OccupancyGridOptions grid_options = MapGridOptions(resolution_m);
  absl::StatusOr<core::GridGeometry> layout =
      CutGeometry(bounds_m_, resolution_m, region_min_m, region_max_m, max_cells);
  if (!layout.ok()) return layout.status();
  const core::GridGeometry& geometry = *layout;
  if (geometry.width == 0) return core::OccupancyGrid(grid_options);
  std::vector<uint8_t> bytes(size_t(geometry.width) * size_t(geometry.height), 0);
  const int64_t s = options_.tile_size_cells;
  const int64_t k = factor, half = factor / 2;
  // Coarse lattice cell X samples the tiles' lattice cell k·X + ⌊k/2⌋.
  const core::LatticeCell origin = core::LatticeOrigin(geometry);
  const int64_t x0 = origin.x, y0 = origin.y;
  constexpr int64_t kTileLimit = int64_t{1} << 30;
  for (int64_t y = 0; y < geometry.height; ++y) {
    const int64_t fy = k * (y0 + y) + half;
    const int64_t ty = FloorDiv(fy, s);
    if (ty < -kTileLimit || ty > kTileLimit) continue;
    uint8_t* row = bytes.data() + size_t(y) * size_t(geometry.width);
    int64_t x = 0;
    while (x < geometry.width) {
      const int64_t fx = k * (x0 + x) + half;
      const int64_t tx = FloorDiv(fx, s);
      // The coarse cells of this row that fall in tile (tx, ty).
      const int64_t last_fx = tx * s + s - 1;
      const int64_t end = std::min<int64_t>(geometry.width, x + (last_fx - fx) / k + 1);
      if (tx >= -kTileLimit && tx <= kTileLimit) {
        const MapTile* tile = tiles_.Find(int32_t(tx), int32_t(ty));
        if (tile != nullptr && !tile->cells.empty()) {
          const uint8_t* cells = tile->cells.data() + size_t(fy - ty * s) * size_t(s);
          for (int64_t c = x; c < end; ++c) row[c] = cells[k * (x0 + c) + half - tx * s];
        }
      }
      x = end;
    }
  }
  return core::OccupancyGrid::FromBytes(grid_options, geometry, bytes);
}

TiledMapBuilder::TiledMapBuilder(const TiledMapOptions& options, int32_t component,
                                 DecodedCellsCache* cache)
    : options_(options), component_(component), cache_(cache) {
  current_ = std::make_shared<TiledMap>(options_, component_, 0, MapTiles{}, std::nullopt);
}

std::shared_ptr<const TiledMap> TiledMapBuilder::Update(const MapSnapshot& snapshot) {
  if (snapshot.version == current_->version() && current_->version() != 0) return current_;
  const auto start = std::chrono::steady_clock::now();
  last_stats_ = {};
  const double res = options_.resolution_m;
  const int s = options_.tile_size_cells;
  const double threshold_m = options_.redraw_fraction_of_cell * res;

  // Which submaps changed: the tiles under their old and new boxes are redrawn.
  std::set<TileKey> dirty;
  std::map<core::SubmapId, Drawn> next;
  for (const auto& [id, submap] : snapshot.submaps) {
    if (snapshot.ComponentOf(id.robot) != component_ || !Drawable(*submap)) continue;
    const auto pose = snapshot.submap_poses.find(id);
    if (pose == snapshot.submap_poses.end()) continue;
    const auto old = drawn_.find(id);
    if (old != drawn_.end() && old->second.submap == submap &&
        CornerMotion(old->second.map_from_submap, pose->second, submap->grid_geometry) <=
            threshold_m) {
      next.emplace(id, std::move(old->second));  // unchanged: keeps the pose it was drawn at
      drawn_.erase(old);
      continue;
    }
    ++last_stats_.submaps_changed;
    Drawn drawn{pose->second, submap,
                TilesOf(map_draw::SubmapBoxInMap(pose->second, submap->grid_geometry), res, s)};
    dirty.insert(drawn.tiles.begin(), drawn.tiles.end());
    if (old != drawn_.end()) {
      dirty.insert(old->second.tiles.begin(), old->second.tiles.end());
      drawn_.erase(old);
    }
    next.emplace(id, std::move(drawn));
  }
  for (const auto& [id, gone] : drawn_) {  // left the component (or the snapshot)
    ++last_stats_.submaps_changed;
    dirty.insert(gone.tiles.begin(), gone.tiles.end());
  }
  drawn_ = std::move(next);

  MapTiles tiles = current_->tiles();
  // Redraw the dirty tiles in batches (a bounded buffer of sums), each submap decoded once per
  // batch and drawn, in submap-id order, into the batch's tiles it covers.
  constexpr size_t kBatchTiles = 16;  // 5 MB of sums
  const std::vector<TileKey> dirty_list(dirty.begin(), dirty.end());
  std::vector<uint8_t> decoded;
  const uint64_t pass = cache_ != nullptr ? cache_->BeginPass() : 0;
  for (size_t begin = 0; begin < dirty_list.size(); begin += kBatchTiles) {
    const size_t end = std::min(dirty_list.size(), begin + kBatchTiles);
    std::map<TileKey, size_t> slot;  // tile → index in the batch
    for (size_t i = begin; i < end; ++i) slot.emplace(dirty_list[i], i - begin);
    std::vector<std::vector<float>> sums(end - begin);
    std::vector<std::vector<uint8_t>> known(end - begin);
    for (const auto& [id, drawn] : drawn_) {
      std::vector<size_t> covered;
      for (const TileKey& key : drawn.tiles) {
        if (const auto it = slot.find(key); it != slot.end()) covered.push_back(it->second);
      }
      if (covered.empty()) continue;
      const auto t_decode = std::chrono::steady_clock::now();
      const uint8_t* cells = nullptr;
      std::shared_ptr<const std::vector<uint8_t>> held;
      if (cache_ != nullptr) {
        held = cache_->Get(drawn.submap, pass);
        cells = held->data();
      } else {
        drawn.submap->grid_cells.DecodeInto(&decoded);
        cells = decoded.data();
      }
      const auto t_draw = std::chrono::steady_clock::now();
      last_stats_.decode_s += Seconds(t_draw - t_decode);
      ++last_stats_.submaps_drawn;
      for (size_t k : covered) {
        const TileKey& key = dirty_list[begin + k];
        if (sums[k].empty()) {
          sums[k].assign(size_t(s) * s, 0.f);
          known[k].assign(size_t(s) * s, 0);
        }
        const int64_t x0 = int64_t(key.first) * s, y0 = int64_t(key.second) * s;
        float* sum = sums[k].data();
        uint8_t* seen = known[k].data();
        map_draw::DrawSubmapSums(drawn.map_from_submap, drawn.submap->grid_geometry, cells,
                                 res, x0, y0, s, sum, seen);
      }
      last_stats_.draw_s += Seconds(std::chrono::steady_clock::now() - t_draw);
    }
    const auto t_encode = std::chrono::steady_clock::now();
    for (size_t k = 0; k < end - begin; ++k) {
      const TileKey& key = dirty_list[begin + k];
      auto tile = std::make_shared<MapTile>();
      tile->tile_x = key.first;
      tile->tile_y = key.second;
      tile->version = snapshot.version;
      if (!sums[k].empty()) {
        tile->cells.assign(size_t(s) * s, 0);
        const float limit = map_draw::kMapLogOddsLimit;
        for (size_t i = 0; i < tile->cells.size(); ++i) {
          if (!known[k][i]) continue;
          tile->cells[i] = core::OccupancyGrid::LogOddsToByte(std::clamp(sums[k][i], -limit, limit));
          ++tile->known_cells;
        }
      }
      if (tile->known_cells > 0) tile->compressed = core::GridCells(tile->cells);
      if (tile->known_cells == 0) {
        tile->cells.clear();
        const MapTile* drawn = tiles.Find(key.first, key.second);
        if (drawn == nullptr) continue;  // never drawn: nothing to clear
        if (drawn->cells.empty()) continue;  // already empty
      }
      ++last_stats_.tiles_redrawn;
      tiles.Set(key, std::move(tile));
    }
    last_stats_.encode_s += Seconds(std::chrono::steady_clock::now() - t_encode);
  }
  std::optional<std::pair<Eigen::Vector2d, Eigen::Vector2d>> bounds;
  if (!drawn_.empty()) {
    map_draw::Box all;
    for (const auto& [id, drawn] : drawn_) {
      const map_draw::Box b = map_draw::SubmapBoxInMap(drawn.map_from_submap, drawn.submap->grid_geometry);
      all.Add(b.lo);
      all.Add(b.hi);
    }
    bounds = std::make_pair(all.lo, all.hi);
  }
  current_ = std::make_shared<TiledMap>(options_, component_, snapshot.version, std::move(tiles),
                                        std::move(bounds));
  last_stats_.seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return current_;
}

}  // namespace adit::backend
