// How well a stretch of one robot's map lies on another map under a hypothesised alignment:
// the evidence a join of two robots' maps needs beyond one pair of submaps (issue "Several
// robots, one map"; measured by bench/place_recognition_bench). One submap against one submap
// is weak evidence where corridors alias: on aces a true pair's points lie on the other visit's
// walls *less* well than a wrong alignment's (overlap mean 0.53 against 0.59). A neighbourhood
// tells them apart: the new submap and the submaps before it (placed by their own chain, which is
// accurate over a few submaps however the whole has drifted) against every old submap near where
// the hypothesis puts them. Under the true alignment the points fall on cells the old map knows
// (it saw the same place) and almost never on cells it saw free; under a wrong one many fall where
// the old map saw through (a wall where the other robot looked past).
// Every point is looked up in every old submap near it: a point is known when some old submap
// knows its cell, explained by the highest probability among them, and contradicted when that
// probability is below `free_probability` (every old submap that saw the cell saw it free).
// Thread-safety: a pure function of its inputs.
#pragma once

#include <cstdint>
#include <vector>

#include "core/laser_scan.h"
#include "core/occupancy_grid.h"
#include "core/pose2.h"

namespace adit::backend {

// Points of one submap, placed in the new side's frame.
struct PlacedPoints {
  core::Pose2 pose;  // new_from_submap
  const core::PointCloud2* points = nullptr;
};

// The cells of one old submap (core::OccupancyGrid::ToBytes encoding: 0 unknown, 1..255 the
// probability), placed in the old side's frame.
struct PlacedCells {
  core::Pose2 pose;  // old_from_submap
  const core::GridGeometry* geometry = nullptr;
  const uint8_t* cells = nullptr;  // geometry->width · geometry->height bytes
};

struct MapAgreement {
  int64_t points = 0;        // looked up
  int64_t known = 0;         // on a cell some old submap knows
  int64_t contradicted = 0;  // known, but every old submap that knows it saw it free
  double probability_sum = 0;  // of the best probability of the known points
  double known_fraction() const { return points > 0 ? double(known) / double(points) : 0; }
  double contradicted_fraction() const { return known > 0 ? double(contradicted) / double(known) : 0; }
  double mean() const { return known > 0 ? probability_sum / double(known) : 0; }
};

// The cells with each replaced by the highest byte within `radius_cells` (a square window; 0 =
// unknown stays the lowest): a point's cell then tells whether the old submap saw an obstacle, or
// knew the place, within that distance, so the check tolerates the small errors of the chain
// that places the new side (a wall point 5 cm off a thin wall falls on free cells). Separable
// max filter, O(cells).
std::vector<uint8_t> DilateCells(const core::GridGeometry& geometry, const std::vector<uint8_t>& cells,
                                 int radius_cells);

// The new side's points against the old side's cells, with the new side placed at
// `old_from_new` in the old side's frame.
MapAgreement EvaluateMapAgreement(const core::Pose2& old_from_new, const std::vector<PlacedPoints>& news,
                                  const std::vector<PlacedCells>& olds, double free_probability = 0.35);

}  // namespace adit::backend
