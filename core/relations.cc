#include "core/relations.h"

#include <algorithm>
#include <array>
#include <charconv>
#include <cmath>
#include <numbers>
#include <sstream>

#include "absl/strings/str_cat.h"
#include "core/line_reader.h"
#include "core/text_fields.h"

namespace adit::core {
namespace {



// Two-pass mean / population standard deviation (exact enough for squared errors too).
struct Accumulator {
  std::vector<double> values;
  double max = 0;
  void Add(double v) {
    values.push_back(v);
    max = std::max(max, v);
  }
  int64_t n() const { return int64_t(values.size()); }
  double Mean() const {
    if (values.empty()) return 0.0;
    double sum = 0;
    for (double v : values) sum += v;
    return sum / double(values.size());
  }
  double Std() const {
    if (values.empty()) return 0.0;
    const double m = Mean();
    double sum = 0;
    for (double v : values) sum += (v - m) * (v - m);
    return std::sqrt(sum / double(values.size()));
  }
};

// The errors of a set of relations (the whole set, or one time-gap bin).
struct ErrorAccumulator {
  Accumulator trans, trans2, rot, rot2;
  void Add(double trans_m, double rot_deg) {
    trans.Add(trans_m);
    trans2.Add(trans_m * trans_m);
    rot.Add(rot_deg);
    rot2.Add(rot_deg * rot_deg);
  }
  // The statistics of the absolute errors, into RelationsResult or RelationsGapStats.
  template <typename Stats>
  void FillAbsolute(Stats* out) const {
    out->pairs = trans.n();
    out->trans_mean_m = trans.Mean();
    out->trans_std_m = trans.Std();
    out->rot_mean_deg = rot.Mean();
    out->rot_std_deg = rot.Std();
    out->trans_max_m = trans.max;
    out->rot_max_deg = rot.max;
  }
};

}  // namespace

int RelationGapBin(const Relation& relation) {
  const double gap_s = std::round(std::abs(relation.t2_s - relation.t1_s) * 1e6) / 1e6;
  int bin = 0;
  while (bin < int(kRelationGapEdgesS.size()) && gap_s >= kRelationGapEdgesS[bin]) ++bin;
  return bin;
}

namespace {

// The fields of a relation line and their ranges (core/text_fields.h).
struct RelationField {
  const char* name;
  FieldRange range;
};
constexpr RelationField kFields[8] = {
    {"t1", kTimeRange},       {"t2", kTimeRange},        {"x", kPositionRange},
    {"y", kPositionRange},    {"z", kPositionRange},     {"roll", kHeadingRange},
    {"pitch", kHeadingRange}, {"yaw", kHeadingRange}};

absl::StatusOr<std::vector<Relation>> ReadAllRelations(std::unique_ptr<LineReader>* reader) {
  std::vector<Relation> relations;
  std::string_view line;
  while ((*reader)->Next(&line)) {
    const auto tok = SplitFields(line);
    if (tok.empty() || tok[0].front() == '#') continue;
    if (tok.size() != 8) {
      return (*reader)->Error(absl::StrCat("relation: expected 8 numbers, got ", tok.size()));
    }
    double v[8];
    for (int i = 0; i < 8; ++i) {
      if (ParseFiniteDouble(tok[i], &v[i]) && InFieldRange(v[i], kFields[i].range)) continue;
      const absl::Status s = ParseFieldInRange(
          tok[i], absl::StrCat("relation: field ", i + 1, " (", kFields[i].name, ")"),
          kFields[i].range, &v[i]);
      return (*reader)->Error(std::string(s.message()));
    }
    relations.push_back(Relation{v[0], v[1], Pose2(v[2], v[3], v[7])});
  }
  if (!(*reader)->status().ok()) return (*reader)->status();
  return relations;
}

}  // namespace

absl::StatusOr<std::vector<Relation>> ReadRelations(const std::string& path) {
  auto reader = LineReader::Open(path);
  if (!reader.ok()) return reader.status();
  return ReadAllRelations(&*reader);
}

absl::StatusOr<std::vector<Relation>> ReadRelationsBytes(std::string name, std::string bytes) {
  std::unique_ptr<LineReader> reader = LineReader::FromBytes(std::move(name), std::move(bytes));
  return ReadAllRelations(&reader);
}

RelationsResult EvaluateRelations(const std::vector<TimedPose2>& trajectory,
                                  const std::vector<Relation>& relations,
                                  const RelationsOptions& options) {
  // Index sorted by time (the trajectory itself is left as it is).
  std::vector<size_t> order(trajectory.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::stable_sort(order.begin(), order.end(), [&](size_t a, size_t b) {
    return trajectory[a].time_s < trajectory[b].time_s;
  });
  auto find = [&](double t) -> const Pose2* {
    auto it = std::lower_bound(order.begin(), order.end(), t, [&](size_t i, double value) {
      return trajectory[i].time_s < value;
    });
    const Pose2* best = nullptr;
    double best_dt = options.time_tolerance_s;
    for (auto c : {it, it == order.begin() ? order.end() : it - 1}) {
      if (c == order.end()) continue;
      const double dt = std::abs(trajectory[*c].time_s - t);
      if (dt <= best_dt) {
        best_dt = dt;
        best = &trajectory[*c].pose;
      }
    }
    return best;
  };

  ErrorAccumulator all;
  std::array<ErrorAccumulator, kRelationGapBins> by_gap;
  RelationsResult result;
  constexpr double kRadToDeg = 180.0 / std::numbers::pi;
  for (const Relation& r : relations) {
    const Pose2* p1 = find(r.t1_s);
    const Pose2* p2 = find(r.t2_s);
    if (p1 == nullptr || p2 == nullptr) {
      ++result.missing;
      continue;
    }
    const Pose2 delta = p1->inverse() * *p2;
    const Pose2 error = r.delta.inverse() * delta;
    const double t = error.translation().norm();
    const double a = std::abs(NormalizeAngle(error.theta())) * kRadToDeg;
    all.Add(t, a);
    by_gap[RelationGapBin(r)].Add(t, a);
  }
  all.FillAbsolute(&result);
  result.trans2_mean_m2 = all.trans2.Mean();
  result.trans2_std_m2 = all.trans2.Std();
  result.rot2_mean_deg2 = all.rot2.Mean();
  result.rot2_std_deg2 = all.rot2.Std();
  for (int i = 0; i < kRelationGapBins; ++i) by_gap[i].FillAbsolute(&result.by_gap[i]);
  return result;
}

}  // namespace adit::core
