#include "core/occupancy_grid.h"

#include <algorithm>
#include <cmath>

#include "core/grid_line.h"

namespace adit::core {

namespace {
constexpr int kGrowMarginCells = 64;
}  // namespace

OccupancyGrid::OccupancyGrid(const OccupancyGridOptions& options) : options_(options) {
  geometry_.resolution_m = options.resolution_m;
}

OccupancyGrid::OccupancyGrid(const OccupancyGridOptions& options, const GridGeometry& geometry)
    : options_(options), geometry_(geometry) {
  options_.resolution_m = geometry.resolution_m;
  log_odds_.assign(size_t(geometry_.width) * size_t(geometry_.height), 0.f);
  known_.assign(log_odds_.size(), 0);
}

Eigen::Array2i OccupancyGrid::CellOf(const Eigen::Vector2d& p) const {
  const Eigen::Vector2d c = (p - geometry_.origin_m) / geometry_.resolution_m;
  return {int(std::floor(c.x())), int(std::floor(c.y()))};
}

Eigen::Vector2d OccupancyGrid::CellCenter(int ix, int iy) const {
  return geometry_.origin_m + geometry_.resolution_m * Eigen::Vector2d(ix + 0.5, iy + 0.5);
}

void OccupancyGrid::EnsureContains(const Eigen::Vector2d& min_m, const Eigen::Vector2d& max_m) {
  const double res = geometry_.resolution_m;
  if (geometry_.width == 0 || geometry_.height == 0) {
    const Eigen::Vector2d lo = min_m - Eigen::Vector2d::Constant(kGrowMarginCells * res);
    geometry_.origin_m = (lo / res).array().floor().matrix() * res;
    const Eigen::Vector2d span = max_m - geometry_.origin_m;
    geometry_.width = int(std::ceil(span.x() / res)) + kGrowMarginCells;
    geometry_.height = int(std::ceil(span.y() / res)) + kGrowMarginCells;
    log_odds_.assign(size_t(geometry_.width) * size_t(geometry_.height), 0.f);
    known_.assign(log_odds_.size(), 0);
    return;
  }
  const Eigen::Array2i lo = CellOf(min_m), hi = CellOf(max_m);
  if (lo.x() >= 0 && lo.y() >= 0 && hi.x() < geometry_.width && hi.y() < geometry_.height) return;
  const int add_left = lo.x() < 0 ? -lo.x() + kGrowMarginCells : 0;
  const int add_bottom = lo.y() < 0 ? -lo.y() + kGrowMarginCells : 0;
  const int add_right = hi.x() >= geometry_.width ? hi.x() - geometry_.width + 1 + kGrowMarginCells : 0;
  const int add_top = hi.y() >= geometry_.height ? hi.y() - geometry_.height + 1 + kGrowMarginCells : 0;
  GridGeometry g = geometry_;
  g.width += add_left + add_right;
  g.height += add_bottom + add_top;
  g.origin_m -= res * Eigen::Vector2d(add_left, add_bottom);
  std::vector<float> lo_odds(size_t(g.width) * size_t(g.height), 0.f);
  std::vector<uint8_t> known(lo_odds.size(), 0);
  for (int y = 0; y < geometry_.height; ++y) {
    const size_t src = size_t(y) * geometry_.width;
    const size_t dst = size_t(y + add_bottom) * g.width + add_left;
    std::copy_n(log_odds_.begin() + src, geometry_.width, lo_odds.begin() + dst);
    std::copy_n(known_.begin() + src, geometry_.width, known.begin() + dst);
  }
  geometry_ = g;
  log_odds_ = std::move(lo_odds);
  known_ = std::move(known);
}

void OccupancyGrid::Update(int ix, int iy, float delta) {
  if (!Contains(ix, iy)) return;
  const size_t i = Index(ix, iy);
  log_odds_[i] = std::clamp(log_odds_[i] + delta, float(options_.min_log_odds),
                            float(options_.max_log_odds));
  known_[i] = 1;
}

void OccupancyGrid::SetLogOdds(int ix, int iy, float value) {
  if (!Contains(ix, iy)) return;
  log_odds_[Index(ix, iy)] = value;
  known_[Index(ix, iy)] = 1;
}

double OccupancyGrid::Probability(int ix, int iy) const {
  if (!Contains(ix, iy) || !known_[Index(ix, iy)]) return 0.5;
  return 1.0 - 1.0 / (1.0 + std::exp(double(log_odds_[Index(ix, iy)])));
}


void OccupancyGrid::InsertScan(const Pose2& grid_from_scan, const PointCloud2& points) {
  if (points.empty()) return;
  const Eigen::Vector2d origin = grid_from_scan.translation();
  Eigen::Vector2d lo = origin, hi = origin;
  std::vector<Eigen::Vector2d> world(points.size());
  for (size_t i = 0; i < points.size(); ++i) {
    world[i] = grid_from_scan * points[i].cast<double>();
    lo = lo.cwiseMin(world[i]);
    hi = hi.cwiseMax(world[i]);
  }
  EnsureContains(lo, hi);
  const Eigen::Array2i o = CellOf(origin);
  const float miss = float(options_.miss_log_odds), hit = float(options_.hit_log_odds);
  // Misses first, then hits, so a cell that is both hit and crossed in one scan ends occupied.
  std::vector<Eigen::Array2i> ends(world.size());
  for (size_t i = 0; i < world.size(); ++i) {
    ends[i] = CellOf(world[i]);
    TraceLine(o, ends[i], [&](int x, int y, bool last) {
      if (!last) Update(x, y, miss);
    });
  }
  for (const auto& e : ends) Update(e.x(), e.y(), hit);
}

void OccupancyGrid::InsertFreeRay(const Eigen::Vector2d& from_m, const Eigen::Vector2d& to_m) {
  EnsureContains(from_m.cwiseMin(to_m), from_m.cwiseMax(to_m));
  const float miss = float(options_.miss_log_odds);
  TraceLine(CellOf(from_m), CellOf(to_m), [&](int x, int y, bool) { Update(x, y, miss); });
}

std::vector<uint8_t> OccupancyGrid::ToBytes() const {
  std::vector<uint8_t> out(log_odds_.size());
  for (size_t i = 0; i < out.size(); ++i) {
    if (!known_[i]) {
      out[i] = 0;
      continue;
    }
    out[i] = LogOddsToByte(log_odds_[i]);
  }
  return out;
}

uint8_t OccupancyGrid::LogOddsToByte(float log_odds) {
  const double p = 1.0 - 1.0 / (1.0 + std::exp(double(log_odds)));
  return uint8_t(std::lround(1.0 + 254.0 * p));
}

OccupancyGrid OccupancyGrid::FromBytes(const OccupancyGridOptions& options,
                                       const GridGeometry& geometry,
                                       const std::vector<uint8_t>& cells) {
  OccupancyGrid grid(options, geometry);
  const size_t n = std::min(cells.size(), grid.log_odds_.size());
  for (size_t i = 0; i < n; ++i) {
    if (cells[i] == 0) continue;
    const double p = std::clamp(ByteToProbability(cells[i]), 1e-4, 1.0 - 1e-4);
    grid.log_odds_[i] = float(std::log(p / (1.0 - p)));
    grid.known_[i] = 1;
  }
  return grid;
}

}  // namespace adit::core
