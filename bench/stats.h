// Summary statistics of the benches' samples. Every bench takes its percentiles (p50, p95, p99,
// ...) from here, so that a p95 in one bench's JSON is the same statistic as in another's.
// Thread-safety: pure functions; safe from any thread.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <vector>

namespace adit::bench {

// The q-quantile (q in [0, 1]) of the samples, by linear interpolation between the order
// statistics: with the samples sorted, x_0 <= ... <= x_(n-1), and h = q (n - 1),
//   Percentile = x_⌊h⌋ + (h - ⌊h⌋) (x_⌈h⌉ - x_⌊h⌋).
// This is Hyndman & Fan's type 7, the default of NumPy (numpy.percentile, method "linear"), of
// R's quantile() and of Excel's PERCENTILE.INC. q = 0 is the minimum, q = 1 the maximum and
// q = 0.5 the median (the mean of the two middle samples when n is even). 0 when there are no
// samples (a bench that must tell "none" apart checks for it first).
inline double Percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const double pos = q * double(v.size() - 1);
  const size_t lo = size_t(std::floor(pos)), hi = size_t(std::ceil(pos));
  return v[lo] + (pos - double(lo)) * (v[hi] - v[lo]);
}

}  // namespace adit::bench
