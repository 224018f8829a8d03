// The revisit scoring of bench/revisit_bench (testing/revisit_score.h) on a synthetic graph: one
// robot driving twice around a 40 m × 20 m rectangle (120 m per lap), one submap per 5 m.
#include "testing/revisit_score.h"

#include <cmath>
#include <memory>
#include <vector>

#include <gtest/gtest.h>

namespace adit::bench {
namespace {

using backend::Constraint;
using backend::ConstraintStatus;
using backend::ConstraintType;

// The pose at arc length s (m) along the rectangle's perimeter (120 m, counter-clockwise).
core::Pose2 OnRectangle(double s) {
  s = std::fmod(s, 120.0);
  if (s < 40) return {s, 0, 0};
  if (s < 60) return {40, s - 40, M_PI / 2};
  if (s < 100) return {40 - (s - 60), 20, M_PI};
  return {0, 20 - (s - 100), -M_PI / 2};
}

struct Synthetic {
  backend::MapSnapshot snapshot;
  std::vector<core::TimedPose2> truth;  // one scan per metre, time = arc length
};

// 48 submaps of 5 scans (1 m apart; submap k owns the scans at 5k .. 5k+4 m); the estimate is
// the truth.
Synthetic TwoLaps() {
  Synthetic s;
  for (int k = 0; k < 48; ++k) {
    auto submap = std::make_shared<core::Submap>();
    submap->id = core::SubmapId{0, k};
    const core::Pose2 origin = OnRectangle(5.0 * k);
    for (int i = 0; i < 5; ++i) {
      const double t = 5.0 * k + i;
      s.truth.push_back({t, OnRectangle(t)});
      submap->scan_poses.push_back({t, origin.between(OnRectangle(t))});
    }
    s.snapshot.submaps[submap->id] = submap;
    s.snapshot.submap_poses[submap->id] = origin;
  }
  return s;
}

Constraint Closure(const Synthetic& s, int from, int to, ConstraintStatus status,
                   const core::Pose2& error = {}) {
  Constraint c;
  c.from = core::SubmapId{0, from};
  c.to = core::SubmapId{0, to};
  c.from_to = s.snapshot.submap_poses.at(c.from).between(s.snapshot.submap_poses.at(c.to)) * error;
  c.type = ConstraintType::kLoopClosure;
  c.status = status;
  return c;
}

TEST(RevisitScoreTest, TheSecondLapRevisitsTheFirstAfterAHundredMetres) {
  const Synthetic s = TwoLaps();
  const std::vector<RevisitPair> pairs = RevisitsFromTruth(s.snapshot, s.truth);
  ASSERT_FALSE(pairs.empty());
  for (const RevisitPair& p : pairs) {
    // Submap k of the second lap (k >= 24) lies on submap k - 24 of the first; the path between
    // them (~115 m) passes the bound, nothing within the first lap does.
    EXPECT_GE(p.later.index, 24);
    EXPECT_LE(std::abs(p.later.index - 24 - p.earlier.index), 1) << p.later.index << " " << p.earlier.index;
  }
  const RevisitScore none = ScoreRevisits(s.snapshot, pairs, s.truth);
  EXPECT_EQ(none.closed, 0);
  EXPECT_EQ(none.events, 1);  // one pass through the known place
  EXPECT_EQ(none.events_closed, 0);
  EXPECT_EQ(none.wrong_loop_closures, 0);
}

TEST(RevisitScoreTest, AClosureToANeighbourClosesTheRevisitAndAnOffOneIsWrong) {
  Synthetic s = TwoLaps();
  const std::vector<RevisitPair> pairs = RevisitsFromTruth(s.snapshot, s.truth);
  s.snapshot.constraints.push_back(Closure(s, 11, 36, ConstraintStatus::kActive));  // 36 ~ 12
  s.snapshot.constraints.push_back(Closure(s, 20, 44, ConstraintStatus::kRejected));
  s.snapshot.constraints.push_back(
      Closure(s, 2, 27, ConstraintStatus::kActive, core::Pose2(0.0, 1.5, 0.0)));  // 1.5 m off
  const RevisitScore score = ScoreRevisits(s.snapshot, pairs, s.truth);
  // 35, 36, 37 (later neighbours of 36) and 26, 27, 28 (of 27) are closed.
  EXPECT_EQ(score.closed, 6);
  EXPECT_EQ(score.events, 1);
  EXPECT_EQ(score.events_closed, 1);
  EXPECT_EQ(score.loop_closures, 2);
  EXPECT_EQ(score.rejected_loop_closures, 1);
  EXPECT_EQ(score.wrong_loop_closures, 1);
  EXPECT_LT(score.closed_fraction(), 0.5);
}

TEST(RevisitScoreTest, RelationsNameTheRevisitsAlongTheEstimatedPath) {
  const Synthetic s = TwoLaps();
  // A revisit relation (the same place, 120 m apart), one between near scans, one far apart in
  // space: only the first is a revisit.
  const std::vector<core::Relation> relations = {
      {62.0, 182.0, core::Pose2()}, {62.0, 64.0, OnRectangle(62).between(OnRectangle(64))},
      {10.0, 150.0, OnRectangle(10).between(OnRectangle(150))}};
  const std::vector<RevisitPair> pairs = RevisitsFromRelations(s.snapshot, relations, s.truth);
  ASSERT_EQ(pairs.size(), 1u);
  EXPECT_EQ(pairs[0].earlier.index, 12);
  EXPECT_EQ(pairs[0].later.index, 36);
}

}  // namespace
}  // namespace adit::bench
