// Occupancy grid in log-odds with ray insertion (Bresenham), growing on demand.
// Cell (ix, iy) covers [origin + ix*res, origin + (ix+1)*res) in x (same in y); row-major,
// iy = 0 is the bottom row (world y grows with iy). Unknown cells are distinct from p = 0.5.
// Thread-safety: none; one writer, or const access from many readers.
#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "core/grid_geometry.h"
#include "core/laser_scan.h"
#include "core/pose2.h"

namespace adit::core {

struct OccupancyGridOptions {
  double resolution_m = 0.05;
  double hit_log_odds = 0.85;     // p(occ | hit) ≈ 0.70
  double miss_log_odds = -0.41;   // p(occ | miss) ≈ 0.40
  double min_log_odds = -4.0;     // clamp, so a cell can change its mind
  double max_log_odds = 4.0;
};

class OccupancyGrid {
 public:
  explicit OccupancyGrid(const OccupancyGridOptions& options = {});
  OccupancyGrid(const OccupancyGridOptions& options, const GridGeometry& geometry);

  const GridGeometry& geometry() const { return geometry_; }
  const OccupancyGridOptions& options() const { return options_; }
  int width() const { return geometry_.width; }
  int height() const { return geometry_.height; }
  double resolution_m() const { return geometry_.resolution_m; }

  // Cell index of a world point (floor); may be outside the grid.
  Eigen::Array2i CellOf(const Eigen::Vector2d& p_m) const;
  Eigen::Vector2d CellCenter(int ix, int iy) const;
  bool Contains(int ix, int iy) const {
    return ix >= 0 && iy >= 0 && ix < geometry_.width && iy < geometry_.height;
  }

  // Grows the grid so that the world box [min, max] is inside it (with a margin).
  void EnsureContains(const Eigen::Vector2d& min_m, const Eigen::Vector2d& max_m);

  // Inserts a scan: points (in the scan frame) transformed by grid_from_scan; cells along each
  // ray from the sensor origin are updated as misses, the end cell as a hit. Rays of
  // no-return beams can be inserted as free space up to `free_range` with InsertFreeRay.
  void InsertScan(const Pose2& grid_from_scan, const PointCloud2& points_in_scan);
  void InsertFreeRay(const Eigen::Vector2d& from_m, const Eigen::Vector2d& to_m);

  bool IsKnown(int ix, int iy) const { return known_[Index(ix, iy)] != 0; }
  float LogOdds(int ix, int iy) const { return log_odds_[Index(ix, iy)]; }
  // Probability of occupancy; 0.5 for unknown or out-of-grid cells.
  double Probability(int ix, int iy) const;
  void SetLogOdds(int ix, int iy, float value);  // marks the cell known

  // Compact encoding used by the submap message and storage: one byte per cell,
  // 0 = unknown, 1..255 = probability round(1 + 254 p).
  std::vector<uint8_t> ToBytes() const;
  static OccupancyGrid FromBytes(const OccupancyGridOptions& options, const GridGeometry& geometry,
                                 const std::vector<uint8_t>& cells);
  static double ByteToProbability(uint8_t b) { return b == 0 ? 0.5 : (b - 1) / 254.0; }
  // The byte of a known cell with this log-odds (ToBytes's encoding).
  static uint8_t LogOddsToByte(float log_odds);

 private:
  size_t Index(int ix, int iy) const { return size_t(iy) * size_t(geometry_.width) + size_t(ix); }
  void Update(int ix, int iy, float delta);

  OccupancyGridOptions options_;
  GridGeometry geometry_;
  std::vector<float> log_odds_;
  std::vector<uint8_t> known_;
};

}  // namespace adit::core
