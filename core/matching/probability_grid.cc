#include "core/matching/probability_grid.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"

namespace adit::core {

namespace {
constexpr int kGrowMarginCells = 40;

std::vector<float> MakeProbabilityTable() {
  std::vector<float> table(65536);
  for (int v = 0; v < 65536; ++v) {
    const int value = v & kMaxCellValue;
    table[v] = value == kUnknownCell
                   ? kMinProbability
                   : kMinProbability + (kMaxProbability - kMinProbability) *
                                           float(value - 1) / float(kMaxCellValue - 1);
  }
  return table;
}
}  // namespace

const std::vector<float>& CellValueToProbabilityTable() {
  static const std::vector<float> table = MakeProbabilityTable();
  return table;
}

uint16_t ProbabilityToCellValue(float probability) {
  const float p = std::clamp(probability, kMinProbability, kMaxProbability);
  return uint16_t(1 + std::lround((p - kMinProbability) / (kMaxProbability - kMinProbability) *
                                  float(kMaxCellValue - 1)));
}

float CellValueToProbability(uint16_t value) { return CellValueToProbabilityTable()[value]; }

ProbabilityGrid::ProbabilityGrid(double resolution_m) { geometry_.resolution_m = resolution_m; }

ProbabilityGrid::ProbabilityGrid(const GridGeometry& geometry)
    : geometry_(geometry), cells_(size_t(geometry.width) * size_t(geometry.height), 0) {}

ProbabilityGrid ProbabilityGrid::FromOccupancyGrid(const OccupancyGrid& grid) {
  ProbabilityGrid out(grid.geometry());
  for (int iy = 0; iy < grid.height(); ++iy) {
    for (int ix = 0; ix < grid.width(); ++ix) {
      if (grid.IsKnown(ix, iy)) out.SetProbability(ix, iy, float(grid.Probability(ix, iy)));
    }
  }
  return out;
}

absl::StatusOr<ProbabilityGrid> ProbabilityGrid::FromBytes(const GridGeometry& geometry,
                                                           const std::vector<uint8_t>& cells) {
  if (geometry.width < 0 || geometry.height < 0 || !(geometry.resolution_m > 0) ||
      !std::isfinite(geometry.resolution_m)) {
    return absl::InvalidArgumentError("grid geometry is invalid");
  }
  if (cells.size() != size_t(geometry.width) * size_t(geometry.height)) {
    return absl::InvalidArgumentError(absl::StrCat("grid has ", cells.size(), " cells, expected ",
                                                   geometry.width, "x", geometry.height));
  }
  ProbabilityGrid out(geometry);
  uint16_t table[256];
  table[0] = kUnknownCell;
  for (int b = 1; b < 256; ++b) table[b] = ProbabilityToCellValue(float((b - 1) / 254.0));
  for (size_t i = 0; i < cells.size(); ++i) out.cells_[i] = table[cells[i]];
  return out;
}

Eigen::Array2i ProbabilityGrid::CellOf(const Eigen::Vector2d& p) const {
  const Eigen::Vector2d c = (p - geometry_.origin_m) / geometry_.resolution_m;
  return {int(std::floor(c.x())), int(std::floor(c.y()))};
}

Eigen::Vector2d ProbabilityGrid::CellCenter(int ix, int iy) const {
  return geometry_.origin_m + geometry_.resolution_m * Eigen::Vector2d(ix + 0.5, iy + 0.5);
}

void ProbabilityGrid::SetProbability(int ix, int iy, float probability) {
  if (!Contains(ix, iy)) return;
  cells_[Index(ix, iy)] = ProbabilityToCellValue(probability);
}

bool ProbabilityGrid::GrowToContain(const Eigen::Vector2d& min_m, const Eigen::Vector2d& max_m) {
  const double res = geometry_.resolution_m;
  if (empty()) {
    const Eigen::Vector2d lo = min_m - Eigen::Vector2d::Constant(kGrowMarginCells * res);
    geometry_.origin_m = (lo / res).array().floor().matrix() * res;
    const Eigen::Vector2d span = max_m - geometry_.origin_m;
    geometry_.width = int(std::ceil(span.x() / res)) + kGrowMarginCells;
    geometry_.height = int(std::ceil(span.y() / res)) + kGrowMarginCells;
    cells_.assign(size_t(geometry_.width) * size_t(geometry_.height), 0);
    return true;
  }
  const Eigen::Array2i lo = CellOf(min_m), hi = CellOf(max_m);
  if (lo.x() >= 0 && lo.y() >= 0 && hi.x() < geometry_.width && hi.y() < geometry_.height) {
    return false;
  }
  const int add_left = lo.x() < 0 ? -lo.x() + kGrowMarginCells : 0;
  const int add_bottom = lo.y() < 0 ? -lo.y() + kGrowMarginCells : 0;
  const int add_right =
      hi.x() >= geometry_.width ? hi.x() - geometry_.width + 1 + kGrowMarginCells : 0;
  const int add_top =
      hi.y() >= geometry_.height ? hi.y() - geometry_.height + 1 + kGrowMarginCells : 0;
  GridGeometry g = geometry_;
  g.width += add_left + add_right;
  g.height += add_bottom + add_top;
  g.origin_m -= res * Eigen::Vector2d(add_left, add_bottom);
  std::vector<uint16_t> cells(size_t(g.width) * size_t(g.height), 0);
  for (int y = 0; y < geometry_.height; ++y) {
    std::copy_n(cells_.begin() + size_t(y) * geometry_.width, geometry_.width,
                cells.begin() + size_t(y + add_bottom) * g.width + add_left);
  }
  geometry_ = g;
  cells_ = std::move(cells);
  return true;
}

std::vector<uint8_t> ProbabilityGrid::ToBytes() const {
  std::vector<uint8_t> out(cells_.size());
  const auto& table = CellValueToProbabilityTable();
  for (size_t i = 0; i < cells_.size(); ++i) {
    const uint16_t v = cells_[i] & kMaxCellValue;
    out[i] = v == kUnknownCell ? 0 : uint8_t(std::lround(1.0f + 254.0f * table[v]));
  }
  return out;
}

void ProbabilityGrid::KnownBounds(Eigen::Array2i* min_cell, Eigen::Array2i* max_cell) const {
  *min_cell = Eigen::Array2i(geometry_.width, geometry_.height);
  *max_cell = Eigen::Array2i(-1, -1);
  for (int iy = 0; iy < geometry_.height; ++iy) {
    const uint16_t* row = cells_.data() + size_t(iy) * geometry_.width;
    int first = -1, last = -1;
    for (int ix = 0; ix < geometry_.width; ++ix) {
      if (row[ix] != kUnknownCell) {
        if (first < 0) first = ix;
        last = ix;
      }
    }
    if (first < 0) continue;
    min_cell->x() = std::min(min_cell->x(), first);
    max_cell->x() = std::max(max_cell->x(), last);
    min_cell->y() = std::min(min_cell->y(), iy);
    max_cell->y() = std::max(max_cell->y(), iy);
  }
}

ProbabilityGrid ProbabilityGrid::Cropped(int margin_cells) const {
  Eigen::Array2i lo, hi;
  KnownBounds(&lo, &hi);
  if (lo.x() > hi.x()) return ProbabilityGrid(geometry_.resolution_m);
  lo -= margin_cells;
  hi += margin_cells;
  GridGeometry g;
  g.resolution_m = geometry_.resolution_m;
  g.origin_m = geometry_.origin_m + geometry_.resolution_m * lo.cast<double>().matrix();
  g.width = hi.x() - lo.x() + 1;
  g.height = hi.y() - lo.y() + 1;
  ProbabilityGrid out(g);
  for (int iy = 0; iy < g.height; ++iy) {
    for (int ix = 0; ix < g.width; ++ix) {
      out.cells_[out.Index(ix, iy)] = value(ix + lo.x(), iy + lo.y());
    }
  }
  return out;
}

}  // namespace adit::core
