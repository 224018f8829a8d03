// Point cloud filters for scan matching (Cartographer's VoxelFilter and AdaptiveVoxelFilter):
// a voxel filter keeps the first point of every occupied square voxel (in input order); the
// adaptive filter picks the largest voxel edge (up to max_length_m) that still keeps at least
// min_num_points points, so sparse scans are not thinned and dense ones are.
// Thread-safety: functions are reentrant (scratch is thread_local).
#pragma once

#include "core/laser_scan.h"

namespace adit::core {

// Keeps input order. voxel_size_m <= 0 copies.
void VoxelFilter(const PointCloud2& in, double voxel_size_m, PointCloud2* out);
PointCloud2 VoxelFiltered(const PointCloud2& in, double voxel_size_m);

struct AdaptiveVoxelFilterOptions {
  double max_length_m = 0.5;
  int min_num_points = 200;
  double max_range_m = 50.0;  // points farther from the origin are dropped
};

void AdaptiveVoxelFilter(const PointCloud2& in, const AdaptiveVoxelFilterOptions& options,
                         PointCloud2* out);

}  // namespace adit::core
