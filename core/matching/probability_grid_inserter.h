// Inserts laser scans into a ProbabilityGrid (Cartographer's ProbabilityGridRangeDataInserter2D):
// the end cell of each return gets a "hit" odds update, every cell crossed by a ray (exact grid
// traversal, Amanatides & Woo 1987) a "miss" update; each cell is updated at most once per scan
// (hits win), through precomputed tables, so insertion does no exp/log and no allocation once
// the scratch buffers have grown. Rays of no-return beams can be inserted as free space only.
// Thread-safety: none (scratch buffers); one inserter per thread.
#pragma once

#include <cstdint>
#include <vector>

#include "core/laser_scan.h"
#include "core/matching/probability_grid.h"
#include "core/pose2.h"

namespace adit::core {

struct ProbabilityGridInserterOptions {
  double hit_probability = 0.55;   // p(occupied | end point in cell)
  double miss_probability = 0.49;  // p(occupied | ray crosses cell)
  bool insert_free_space = true;
};

class ProbabilityGridInserter {
 public:
  explicit ProbabilityGridInserter(const ProbabilityGridInserterOptions& options = {});

  // `returns` and `free_rays` are in the sensor frame; the sensor sits at grid_from_sensor.
  // `free_rays` are end points of rays that are free up to the end point (no-return beams,
  // shortened); they add misses only. The grid grows to contain everything.
  void Insert(const Pose2& grid_from_sensor, const PointCloud2& returns,
              const PointCloud2& free_rays, ProbabilityGrid* grid);

  const ProbabilityGridInserterOptions& options() const { return options_; }

 private:
  void TraceMisses(const Eigen::Vector2d& from_cell, const Eigen::Vector2d& to_cell,
                   ProbabilityGrid* grid);

  ProbabilityGridInserterOptions options_;
  std::vector<uint16_t> hit_table_, miss_table_;
  std::vector<size_t> updated_;
  std::vector<Eigen::Vector2d> hits_world_, free_world_;
};

}  // namespace adit::core
