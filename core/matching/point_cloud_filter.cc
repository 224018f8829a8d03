#include "core/matching/point_cloud_filter.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <utility>
#include <vector>

namespace adit::core {

void VoxelFilter(const PointCloud2& in, double voxel_size_m, PointCloud2* out) {
  out->clear();
  if (!(voxel_size_m > 0)) {
    out->assign(in.begin(), in.end());
    return;
  }
  thread_local std::vector<std::pair<int64_t, uint32_t>> keys;
  thread_local std::vector<uint32_t> kept;
  keys.resize(in.size());
  const double inv = 1.0 / voxel_size_m;
  for (size_t i = 0; i < in.size(); ++i) {
    const int64_t kx = int64_t(std::floor(double(in[i].x()) * inv));
    const int64_t ky = int64_t(std::floor(double(in[i].y()) * inv));
    keys[i] = {(kx << 32) ^ (ky & 0xffffffff), uint32_t(i)};
  }
  std::sort(keys.begin(), keys.end());
  kept.clear();
  for (size_t i = 0; i < keys.size(); ++i) {
    if (i == 0 || keys[i].first != keys[i - 1].first) kept.push_back(keys[i].second);
  }
  std::sort(kept.begin(), kept.end());
  out->reserve(kept.size());
  for (uint32_t i : kept) out->push_back(in[i]);
}

PointCloud2 VoxelFiltered(const PointCloud2& in, double voxel_size_m) {
  PointCloud2 out;
  VoxelFilter(in, voxel_size_m, &out);
  return out;
}

void AdaptiveVoxelFilter(const PointCloud2& in, const AdaptiveVoxelFilterOptions& options,
                         PointCloud2* out) {
  thread_local PointCloud2 ranged, trial;
  ranged.clear();
  const float max2 = float(options.max_range_m * options.max_range_m);
  for (const Point2& p : in) {
    if (p.squaredNorm() <= max2) ranged.push_back(p);
  }
  if (int(ranged.size()) <= options.min_num_points) {
    out->assign(ranged.begin(), ranged.end());
    return;
  }
  VoxelFilter(ranged, options.max_length_m, out);
  if (int(out->size()) >= options.min_num_points) return;
  // Binary search for the largest edge that keeps min_num_points.
  double high = options.max_length_m, low = high;
  for (int i = 0; i < 20; ++i) {
    low /= 2;
    VoxelFilter(ranged, low, &trial);
    if (int(trial.size()) >= options.min_num_points) break;
  }
  for (int i = 0; i < 8 && high - low > 1e-3; ++i) {
    const double mid = 0.5 * (low + high);
    VoxelFilter(ranged, mid, out);
    if (int(out->size()) >= options.min_num_points) {
      low = mid;
    } else {
      high = mid;
    }
  }
  VoxelFilter(ranged, low, out);
}

}  // namespace adit::core
