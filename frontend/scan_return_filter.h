// The front-end's beam filter (LocalSlam's range filter, also used by the RBPF's submap
// streaming so its submaps are built from the same points): a laser scan's beams become
// returns (laser frame; min_range_m <= r < the scan's own max range and <= max_range_m) and,
// with missing_data_ray_length_m > 0, free rays of that length for no-return beams. A lone
// return (neither adjacent beam has a return) farther than the 99.9th percentile of the log's
// ranges so far is a spurious long reading among no-returns (the hospital log's 40–66 m values
// among its 81.9 m no-returns) and is dropped (drop_lone_far_returns): decided from the log's
// own range distribution, so no per-log range limit is needed.
// Thread-safety: none (the range distribution is state); one filter per scan stream.
#pragma once

#include <array>
#include <cstdint>

#include "core/laser_scan.h"
#include "frontend/frontend_options.h"

namespace adit::frontend {

class ScanReturnFilter {
 public:
  explicit ScanReturnFilter(const FrontendOptions& options) : options_(options) {}

  // Replaces *returns and *free_rays with the scan's (laser frame).
  void Split(const core::LaserScan& scan, core::PointCloud2* returns, core::PointCloud2* free_rays);
  // Lone far returns dropped so far.
  int64_t lone_far_returns() const { return lone_far_returns_; }

 private:
  // Ranges seen so far in 0.25 m bins (up to 250 m), for the log's range distribution.
  class RangeHistogram {
   public:
    void Add(double r);
    // Upper edge of the bin holding quantile q; +inf until enough ranges were seen.
    double Quantile(double q) const;

   private:
    static constexpr double kBin = 0.25;
    static constexpr size_t kBins = 1000;
    static constexpr int64_t kMinSamples = 10000;
    std::array<int64_t, kBins> counts_{};
    int64_t total_ = 0;
  };

  FrontendOptions options_;
  RangeHistogram range_histogram_;
  int64_t lone_far_returns_ = 0;
};

}  // namespace adit::frontend
