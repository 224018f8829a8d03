// libFuzzer target: relations files (core/relations), see fuzz/fuzz_targets.h. The input is the
// bytes of a .relations file (plain or gzip). Checks: every relation read is finite; evaluating
// the relations against a trajectory made from their own timestamps (every pose the first
// relation's delta applied k times, so errors are non-zero) counts every relation once as
// evaluated or missing, puts each in one time-gap bin, and gives finite statistics when every
// value read is within 1e6 (m, s; beyond that squares of errors may overflow, which is
// arithmetic, not a reader bug).
// Thread-safety: reentrant.
#include <algorithm>
#include <cmath>
#include <numbers>
#include <string>
#include <vector>

#include "core/relations.h"
#include "absl/strings/match.h"
#include "fuzz/fuzz_targets.h"

namespace adit::fuzz {
namespace {

bool Finite(const core::RelationsGapStats& s) {
  return std::isfinite(s.trans_mean_m) && std::isfinite(s.trans_std_m) &&
         std::isfinite(s.rot_mean_deg) && std::isfinite(s.rot_std_deg) &&
         std::isfinite(s.trans_max_m) && std::isfinite(s.rot_max_deg);
}

}  // namespace

int FuzzRelations(const uint8_t* data, size_t size) {
  const std::string bytes(reinterpret_cast<const char*>(data), size);
  absl::StatusOr<std::vector<core::Relation>> relations =
      core::ReadRelationsBytes("fuzz.relations", bytes);
  if (!relations.ok()) {
    const absl::StatusCode code = relations.status().code();
    ADIT_FUZZ_CHECK(code == absl::StatusCode::kInvalidArgument || code == absl::StatusCode::kDataLoss,
                    "unexpected error code: " + relations.status().ToString());
    ADIT_FUZZ_CHECK(absl::StartsWith(relations.status().message(), "fuzz.relations:"),
                    "an error that does not name the file: " + relations.status().ToString());
    return 0;
  }
  bool moderate = true;
  std::vector<core::TimedPose2> trajectory;
  const core::Pose2 step = relations->empty() ? core::Pose2(0.1, 0, 0.01) : relations->front().delta;
  core::Pose2 pose;
  for (const core::Relation& r : *relations) {
    ADIT_FUZZ_CHECK(std::isfinite(r.t1_s) && std::isfinite(r.t2_s) && std::isfinite(r.delta.x()) &&
                        std::isfinite(r.delta.y()) && std::isfinite(r.delta.theta()),
                    "a relation read is not finite");
    ADIT_FUZZ_CHECK(r.delta.theta() >= -std::numbers::pi && r.delta.theta() <= std::numbers::pi, "relation angle in [-pi, pi]");
    const int bin = core::RelationGapBin(r);
    ADIT_FUZZ_CHECK(bin >= 0 && bin < core::kRelationGapBins, "gap bin out of range");
    moderate = moderate && std::max({std::abs(r.t1_s), std::abs(r.t2_s), std::abs(r.delta.x()),
                                     std::abs(r.delta.y())}) <= 1e6;
    for (double t : {r.t1_s, r.t2_s}) {
      pose = pose * step;
      trajectory.push_back({t, pose});
    }
  }
  const core::RelationsResult result = core::EvaluateRelations(trajectory, *relations);
  ADIT_FUZZ_CHECK(result.pairs + result.missing == int64_t(relations->size()),
                  "relations neither evaluated nor missing");
  ADIT_FUZZ_CHECK(result.missing == 0, "a relation's own timestamps are missing");
  int64_t binned = 0;
  for (const core::RelationsGapStats& bin : result.by_gap) binned += bin.pairs;
  ADIT_FUZZ_CHECK(binned == result.pairs, "the gap bins do not sum to the pairs");
  if (moderate) {
    core::RelationsGapStats all;
    all.trans_mean_m = result.trans_mean_m;
    all.trans_std_m = result.trans_std_m;
    all.rot_mean_deg = result.rot_mean_deg;
    all.rot_std_deg = result.rot_std_deg;
    all.trans_max_m = result.trans_max_m;
    all.rot_max_deg = result.rot_max_deg;
    ADIT_FUZZ_CHECK(Finite(all) && std::isfinite(result.trans2_mean_m2) &&
                        std::isfinite(result.trans2_std_m2),
                    "statistics not finite for moderate relations");
    for (const core::RelationsGapStats& bin : result.by_gap) {
      ADIT_FUZZ_CHECK(Finite(bin), "bin statistics not finite for moderate relations");
    }
    ADIT_FUZZ_CHECK(result.rot_max_deg <= 180.0 + 1e-9, "rotational error above 180 deg");
  }
  return 0;
}

}  // namespace adit::fuzz

#ifndef ADIT_FUZZ_REPLAY
extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  return adit::fuzz::FuzzRelations(data, size);
}
#endif
