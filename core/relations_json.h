// JSON views of the relations metric (core/relations.h), shared by `adit eval relations` and the
// benchmarks so both print the same keys: the whole-set statistics and `by_gap` (one object per
// time-gap bin, keyed by kRelationGapBinNames), and the rule "no worse than a baseline (e.g. raw
// odometry) in any time-gap bin".
// Header-only (nlohmann/json); thread-safety: pure functions.
#pragma once

#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "core/relations.h"

namespace adit::core {

inline nlohmann::json RelationsGapStatsToJson(const RelationsGapStats& b) {
  return {{"pairs", b.pairs},
          {"trans_mean_m", b.trans_mean_m},
          {"trans_std_m", b.trans_std_m},
          {"rot_mean_deg", b.rot_mean_deg},
          {"rot_std_deg", b.rot_std_deg},
          {"trans_max_m", b.trans_max_m},
          {"rot_max_deg", b.rot_max_deg}};
}

inline nlohmann::json RelationsByGapToJson(const RelationsResult& r) {
  nlohmann::json by_gap = nlohmann::json::object();
  for (int i = 0; i < kRelationGapBins; ++i) {
    by_gap[std::string(kRelationGapBinNames[size_t(i)])] = RelationsGapStatsToJson(r.by_gap[size_t(i)]);
  }
  return by_gap;
}

// Every metric key: pairs, missing, the means, standard deviations and maxima, and by_gap.
inline nlohmann::json RelationsResultToJson(const RelationsResult& r) {
  return {{"pairs", r.pairs},
          {"missing", r.missing},
          {"trans_mean_m", r.trans_mean_m},
          {"trans_std_m", r.trans_std_m},
          {"rot_mean_deg", r.rot_mean_deg},
          {"rot_std_deg", r.rot_std_deg},
          {"trans2_mean_m2", r.trans2_mean_m2},
          {"trans2_std_m2", r.trans2_std_m2},
          {"rot2_mean_deg2", r.rot2_mean_deg2},
          {"rot2_std_deg2", r.rot2_std_deg2},
          {"trans_max_m", r.trans_max_m},
          {"rot_max_deg", r.rot_max_deg},
          {"by_gap", RelationsByGapToJson(r)}};
}

// The bins where `result`'s mean translational or rotational error exceeds `baseline`'s;
// bins without pairs in either are not compared.
inline std::vector<std::string> WorseThanBaselineBins(const RelationsResult& result,
                                                      const RelationsResult& baseline) {
  std::vector<std::string> worse;
  for (int i = 0; i < kRelationGapBins; ++i) {
    const RelationsGapStats& a = result.by_gap[size_t(i)];
    const RelationsGapStats& b = baseline.by_gap[size_t(i)];
    if (a.pairs == 0 || b.pairs == 0) continue;
    if (a.trans_mean_m > b.trans_mean_m || a.rot_mean_deg > b.rot_mean_deg) {
      worse.push_back(std::string(kRelationGapBinNames[size_t(i)]));
    }
  }
  return worse;
}

}  // namespace adit::core
