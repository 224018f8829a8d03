#include "frontend/scan_return_filter.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace adit::frontend {

void ScanReturnFilter::RangeHistogram::Add(double r) {
  ++counts_[size_t(std::clamp(r / kBin, 0.0, double(kBins - 1)))];
  ++total_;
}

double ScanReturnFilter::RangeHistogram::Quantile(double q) const {
  if (total_ < kMinSamples) return std::numeric_limits<double>::infinity();
  const double target = q * double(total_);
  double seen = 0;
  for (size_t b = 0; b < kBins; ++b) {
    seen += double(counts_[b]);
    if (seen >= target) return kBin * double(b + 1);
  }
  return std::numeric_limits<double>::infinity();
}

void ScanReturnFilter::Split(const core::LaserScan& scan, core::PointCloud2* returns,
                             core::PointCloud2* free_rays) {
  returns->clear();
  free_rays->clear();
  const double sensor_max = scan.max_range_m > 0 ? scan.max_range_m : 1e9;
  const size_t beams = scan.ranges_m.size();
  auto is_return = [&](size_t i) {
    const double r = scan.ranges_m[i];
    return std::isfinite(r) && r >= options_.range_filter.min_range_m && r < sensor_max;
  };
  const double lone_limit = range_histogram_.Quantile(0.999);
  auto isolated = [&](size_t i) {
    if (!options_.range_filter.drop_lone_far_returns || beams < 3) return false;
    for (size_t j : {i - 1, i + 1}) {
      if (j < beams && is_return(j)) return false;
    }
    return true;
  };
  for (size_t i = 0; i < beams; ++i) {
    const double r = scan.ranges_m[i];
    if (!std::isfinite(r) || r < options_.range_filter.min_range_m) continue;
    const double a = scan.angle(i);
    if (r < sensor_max) {
      if (isolated(i)) {
        if (r > lone_limit) {
          ++lone_far_returns_;
          continue;
        }
      } else if (options_.range_filter.drop_lone_far_returns) {
        range_histogram_.Add(r);
      }
    }
    if (r >= sensor_max || r > options_.range_filter.max_range_m) {
      if (options_.range_filter.missing_data_ray_length_m > 0) {
        const double l = std::min(options_.range_filter.missing_data_ray_length_m, r);
        free_rays->emplace_back(float(l * std::cos(a)), float(l * std::sin(a)));
      }
      continue;
    }
    returns->emplace_back(float(r * std::cos(a)), float(r * std::sin(a)));
  }
}

}  // namespace adit::frontend
