#include "core/matching/probability_grid_inserter.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace adit::core {

namespace {

double Odds(double p) { return p / (1.0 - p); }
double ProbabilityFromOdds(double o) { return o / (1.0 + o); }

// Table over all 65536 values: the updated value with the marker set; values that already
// carry the marker (updated in this scan) stay as they are.
std::vector<uint16_t> MakeUpdateTable(double update_probability) {
  std::vector<uint16_t> table(65536);
  const double factor = Odds(update_probability);
  for (int v = 0; v < 65536; ++v) {
    if (v & kUpdateMarker) {
      table[v] = uint16_t(v);
      continue;
    }
    const double p = v == kUnknownCell
                         ? update_probability
                         : ProbabilityFromOdds(Odds(CellValueToProbability(uint16_t(v))) * factor);
    table[v] = uint16_t(ProbabilityToCellValue(float(p)) | kUpdateMarker);
  }
  return table;
}

}  // namespace

ProbabilityGridInserter::ProbabilityGridInserter(const ProbabilityGridInserterOptions& options)
    : options_(options),
      hit_table_(MakeUpdateTable(options.hit_probability)),
      miss_table_(MakeUpdateTable(options.miss_probability)) {}

void ProbabilityGridInserter::Insert(const Pose2& grid_from_sensor, const PointCloud2& returns,
                                     const PointCloud2& free_rays, ProbabilityGrid* grid) {
  const Eigen::Vector2d origin = grid_from_sensor.translation();
  Eigen::Vector2d lo = origin, hi = origin;
  hits_world_.resize(returns.size());
  free_world_.resize(free_rays.size());
  for (size_t i = 0; i < returns.size(); ++i) {
    hits_world_[i] = grid_from_sensor * returns[i].cast<double>();
    lo = lo.cwiseMin(hits_world_[i]);
    hi = hi.cwiseMax(hits_world_[i]);
  }
  for (size_t i = 0; i < free_rays.size(); ++i) {
    free_world_[i] = grid_from_sensor * free_rays[i].cast<double>();
    lo = lo.cwiseMin(free_world_[i]);
    hi = hi.cwiseMax(free_world_[i]);
  }
  grid->GrowToContain(lo, hi);
  std::vector<uint16_t>& cells = grid->mutable_cells();
  updated_.clear();
  // Hits first: a cell that is both hit and crossed in this scan ends as a hit.
  for (const Eigen::Vector2d& p : hits_world_) {
    const Eigen::Array2i c = grid->CellOf(p);
    const size_t idx = grid->Index(c.x(), c.y());
    if (!(cells[idx] & kUpdateMarker)) updated_.push_back(idx);
    cells[idx] = hit_table_[cells[idx]];
  }
  if (options_.insert_free_space) {
    const double inv_res = 1.0 / grid->resolution_m();
    const Eigen::Vector2d o = (origin - grid->geometry().origin_m) * inv_res;
    for (const Eigen::Vector2d& p : hits_world_) {
      TraceMisses(o, (p - grid->geometry().origin_m) * inv_res, grid);
    }
    for (const Eigen::Vector2d& p : free_world_) {
      const Eigen::Vector2d e = (p - grid->geometry().origin_m) * inv_res;
      TraceMisses(o, e, grid);
      // The end cell of a free ray is free as well.
      const size_t idx = grid->Index(int(std::floor(e.x())), int(std::floor(e.y())));
      if (!(cells[idx] & kUpdateMarker)) updated_.push_back(idx);
      cells[idx] = miss_table_[cells[idx]];
    }
  }
  for (size_t idx : updated_) cells[idx] &= kMaxCellValue;
}

// Visits every cell the segment from -> to (continuous cell coordinates) crosses, except the
// cell of `to`, and applies a miss.
void ProbabilityGridInserter::TraceMisses(const Eigen::Vector2d& from, const Eigen::Vector2d& to,
                                          ProbabilityGrid* grid) {
  std::vector<uint16_t>& cells = grid->mutable_cells();
  int x = int(std::floor(from.x())), y = int(std::floor(from.y()));
  const int end_x = int(std::floor(to.x())), end_y = int(std::floor(to.y()));
  const double dx = to.x() - from.x(), dy = to.y() - from.y();
  const int step_x = dx > 0 ? 1 : -1, step_y = dy > 0 ? 1 : -1;
  const double inf = std::numeric_limits<double>::infinity();
  const double t_delta_x = dx != 0 ? std::abs(1.0 / dx) : inf;
  const double t_delta_y = dy != 0 ? std::abs(1.0 / dy) : inf;
  double t_max_x = dx > 0 ? (x + 1 - from.x()) * t_delta_x
                          : (dx < 0 ? (from.x() - x) * t_delta_x : inf);
  double t_max_y = dy > 0 ? (y + 1 - from.y()) * t_delta_y
                          : (dy < 0 ? (from.y() - y) * t_delta_y : inf);
  const int max_steps = std::abs(end_x - x) + std::abs(end_y - y);
  const int width = grid->width();
  for (int step = 0; step < max_steps; ++step) {
    const size_t idx = size_t(y) * size_t(width) + size_t(x);
    if (!(cells[idx] & kUpdateMarker)) {
      updated_.push_back(idx);
      cells[idx] = miss_table_[cells[idx]];
    }
    if (t_max_x < t_max_y) {
      t_max_x += t_delta_x;
      x += step_x;
    } else {
      t_max_y += t_delta_y;
      y += step_y;
    }
  }
}

}  // namespace adit::core
