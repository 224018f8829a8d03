// core::EvaluateAte / AlignRigid2D: the alignment recovers a known rigid motion exactly, an error
// no rigid motion removes gives its known RMSE, the RPE measures a known relative error and
// ignores the alignment, poses are matched by nearest timestamp within the tolerance.
#include "core/ate.h"

#include <cmath>
#include <vector>

#include <gtest/gtest.h>

namespace adit::core {
namespace {

// 100 poses round a circle of radius `radius_m`, 0.1 s apart, heading along the circle.
std::vector<TimedPose2> Circle(double radius_m, double t0 = 50.0) {
  std::vector<TimedPose2> out;
  for (int i = 0; i < 100; ++i) {
    const double a = 2 * M_PI * i / 100;
    out.push_back({t0 + 0.1 * i, Pose2(radius_m * std::cos(a), radius_m * std::sin(a), a + M_PI / 2)});
  }
  return out;
}

TEST(AteTest, AlignmentRecoversARigidMotionAndLeavesNoError) {
  const std::vector<TimedPose2> truth = Circle(5.0);
  const Pose2 moved(-3.0, 7.0, 2.5);
  std::vector<TimedPose2> estimate = truth;
  for (TimedPose2& p : estimate) p.pose = moved * p.pose;
  absl::StatusOr<AteResult> r = EvaluateAte(estimate, truth);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(r->matched, 100);
  EXPECT_NEAR(r->rmse_m, 0, 1e-9);
  EXPECT_NEAR(r->max_m, 0, 1e-9);
  EXPECT_NEAR(r->rpe_trans_m, 0, 1e-9);
  EXPECT_NEAR(r->rpe_rot_deg, 0, 1e-9);
  const Pose2 back = r->truth_from_estimate * moved;
  EXPECT_NEAR(back.translation().norm(), 0, 1e-9);
  EXPECT_NEAR(back.theta(), 0, 1e-12);
}

TEST(AteTest, ScaleErrorGivesItsKnownRmseBecauseTheAlignmentIsRigid) {
  // The estimate's circle is 10 cm larger: no rotation or translation brings it closer, every
  // position is 10 cm off.
  absl::StatusOr<AteResult> r = EvaluateAte(Circle(5.1), Circle(5.0));
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_NEAR(r->rmse_m, 0.1, 1e-9);
  EXPECT_NEAR(r->mean_m, 0.1, 1e-9);
  EXPECT_NEAR(r->median_m, 0.1, 1e-9);
}

TEST(AteTest, RelativeErrorOfOneStepIsMeasuredByTheRpe) {
  std::vector<TimedPose2> truth, estimate;
  for (int i = 0; i < 50; ++i) {
    truth.push_back({double(i), Pose2(i * 1.0, 0, 0)});
    // From pose 25 on the estimate is 0.2 m further and turned 2°: one bad step.
    estimate.push_back({double(i), i < 25 ? Pose2(i * 1.0, 0, 0) : Pose2(i * 1.0 + 0.2, 0, 2 * M_PI / 180)});
  }
  AteOptions options;
  options.rpe_delta_s = 0;  // consecutive poses: 49 pairs, one of them wrong
  absl::StatusOr<AteResult> r = EvaluateAte(estimate, truth, options);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(r->rpe_pairs, 49);
  EXPECT_NEAR(r->rpe_rot_deg, std::sqrt(4.0 / 49), 1e-9);
  // The bad pair is 0.2 m off; the 24 later pairs, turned by 2°, see the truth's 1 m step along a
  // heading 2° off: an error of 2 sin 1° each.
  const double later = 2 * std::sin(M_PI / 180);
  EXPECT_NEAR(r->rpe_trans_m, std::sqrt((0.04 + 24 * later * later) / 49), 1e-9);
}

TEST(AteTest, PosesMatchByNearestTimestampWithinTheTolerance) {
  std::vector<TimedPose2> truth = Circle(5.0, 0.0);
  std::vector<TimedPose2> estimate = Circle(5.0, 0.0004);  // 0.4 ms later: matched
  estimate.push_back({100.0, Pose2()});                      // no truth near: unmatched
  absl::StatusOr<AteResult> r = EvaluateAte(estimate, truth);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(r->matched, 100);
  EXPECT_EQ(r->unmatched, 1);
  EXPECT_NEAR(r->rmse_m, 0, 1e-9);

  const absl::StatusOr<AteResult> none = EvaluateAte(Circle(5.0, 1000.0), truth);
  ASSERT_FALSE(none.ok());
  EXPECT_NE(none.status().message().find("timestamps"), std::string::npos);
}

}  // namespace
}  // namespace adit::core
