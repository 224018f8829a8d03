// A probability grid suited for scan matching and fast submap building (Cartographer's
// ProbabilityGrid design): one uint16 per cell, 0 = unknown, 1..32767 = occupancy probability
// linearly in [kMinProbability, kMaxProbability]. Lookups are a table read (no exp); updates
// go through precomputed hit/miss tables (ProbabilityGridInserter). Built from a
// core::OccupancyGrid, from a submap's byte cells (OccupancyGrid::ToBytes encoding) or filled
// by an inserter; converts back to the byte encoding for core::Submap.
// Cell (ix, iy) covers [origin + ix*res, origin + (ix+1)*res) (same as core::OccupancyGrid).
// Thread-safety: none; one writer, or const access from many readers.
#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "absl/status/statusor.h"
#include "core/occupancy_grid.h"

namespace adit::core {

inline constexpr float kMinProbability = 0.1f;
inline constexpr float kMaxProbability = 0.9f;
inline constexpr uint16_t kUnknownCell = 0;
inline constexpr uint16_t kMaxCellValue = 32767;
inline constexpr uint16_t kUpdateMarker = 32768;

// Probability <-> cell value (values are clamped to [kMinProbability, kMaxProbability]).
uint16_t ProbabilityToCellValue(float probability);
// Probability of a value (kMinProbability for unknown); the update marker is ignored.
float CellValueToProbability(uint16_t value);
// Table of CellValueToProbability for all 65536 values (marker bit included).
const std::vector<float>& CellValueToProbabilityTable();

class ProbabilityGrid {
 public:
  explicit ProbabilityGrid(double resolution_m = 0.05);
  explicit ProbabilityGrid(const GridGeometry& geometry);

  static ProbabilityGrid FromOccupancyGrid(const OccupancyGrid& grid);
  // InvalidArgument when cells.size() != width * height or the geometry is invalid.
  static absl::StatusOr<ProbabilityGrid> FromBytes(const GridGeometry& geometry,
                                                   const std::vector<uint8_t>& cells);

  const GridGeometry& geometry() const { return geometry_; }
  int width() const { return geometry_.width; }
  int height() const { return geometry_.height; }
  double resolution_m() const { return geometry_.resolution_m; }
  bool empty() const { return geometry_.width == 0 || geometry_.height == 0; }

  Eigen::Array2i CellOf(const Eigen::Vector2d& p_m) const;
  Eigen::Vector2d CellCenter(int ix, int iy) const;
  bool Contains(int ix, int iy) const {
    return ix >= 0 && iy >= 0 && ix < geometry_.width && iy < geometry_.height;
  }
  size_t Index(int ix, int iy) const {
    return size_t(iy) * size_t(geometry_.width) + size_t(ix);
  }

  uint16_t value(int ix, int iy) const { return Contains(ix, iy) ? cells_[Index(ix, iy)] : 0; }
  bool IsKnown(int ix, int iy) const { return value(ix, iy) != kUnknownCell; }
  // kMinProbability for unknown and out-of-grid cells (an unexplained point scores low).
  float Probability(int ix, int iy) const {
    return CellValueToProbability(value(ix, iy));
  }
  void SetProbability(int ix, int iy, float probability);

  // Grows the grid (keeping its cells) so that the world box [min, max] is inside it with a
  // margin; returns true when it grew.
  bool GrowToContain(const Eigen::Vector2d& min_m, const Eigen::Vector2d& max_m);

  // Raw cells, row-major (for inserters and matchers).
  std::vector<uint16_t>& mutable_cells() { return cells_; }
  const std::vector<uint16_t>& cells() const { return cells_; }

  // The byte encoding of core::Submap / OccupancyGrid::ToBytes: 0 unknown, round(1 + 254 p).
  std::vector<uint8_t> ToBytes() const;
  // Smallest box of known cells, as [min_cell, max_cell] (inclusive); empty grid: min > max.
  void KnownBounds(Eigen::Array2i* min_cell, Eigen::Array2i* max_cell) const;
  // Crops to the known cells plus `margin_cells`.
  ProbabilityGrid Cropped(int margin_cells) const;

 private:
  GridGeometry geometry_;
  std::vector<uint16_t> cells_;
};

}  // namespace adit::core
