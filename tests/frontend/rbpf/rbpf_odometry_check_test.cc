// The RBPF mapper's odometry checks on simulated scans with known ground truth: the motion input
// checked by the front-end (motion_source "checked", the default; motion_input.h), the
// per-particle check (doubt_odometry). The settings: odometry that reports reverse motion as
// forward (as fr079's does) and odometry that loses most of a turn in place. With the checked
// motion input the filter follows the scans; without it (the filter before the checks, matching
// only from the odometry's prediction) it follows the odometry and its map folds.
#include <cmath>
#include <vector>

#include <gtest/gtest.h>

#include "core/laser_scan.h"
#include "core/pose2.h"
#include "frontend/rbpf/motion_input.h"
#include "frontend/rbpf/rbpf_options.h"
#include "frontend/rbpf/rbpf_run.h"
#include "sim/laser_model.h"
#include "sim/odometry_model.h"
#include "sim/world.h"

namespace adit::frontend {
namespace {

constexpr double kDeg = M_PI / 180.0;

struct SimulatedLog {
  std::vector<core::LaserScan> scans;
  std::vector<core::Pose2> truth;
};

// Scans of the loop world along `truth` (5 Hz); odometry = truth increments with seeded drift,
// from scan `unsigned_from` on with the sign of the translation lost, and the rotations of the
// scans in [turn_from, turn_to) multiplied by `turn_scale`.
SimulatedLog Simulate(const std::vector<core::Pose2>& truth, int unsigned_from, int turn_from = -1,
                      int turn_to = -1, double turn_scale = 1) {
  const sim::World world = sim::MakeLoopWorld();
  sim::LaserModelOptions lo;
  lo.max_range_m = 20.0;
  lo.seed = 3;
  sim::LaserModel laser(lo);
  sim::AxisDriftOptions od;
  od.scale_x = 1.02;
  od.sigma_x_per_m = 0.01;
  od.sigma_y_per_m = 0.01;
  od.sigma_theta_rad = 0.003;
  od.seed = 4;
  sim::AxisDriftOdometry drift(od);
  SimulatedLog log;
  core::Pose2 odom = truth.front();
  for (size_t i = 0; i < truth.size(); ++i) {
    if (i > 0) {
      core::Pose2 noisy = drift.NoisyIncrement(truth[i - 1].between(truth[i]));
      if (unsigned_from >= 0 && int(i) >= unsigned_from) noisy = core::Pose2(std::abs(noisy.x()), noisy.y(), noisy.theta());
      if (int(i) >= turn_from && int(i) < turn_to) noisy = core::Pose2(noisy.x(), noisy.y(), turn_scale * noisy.theta());
      odom = odom * noisy;
    }
    core::LaserScan scan = laser.Scan(world, truth[i], odom, 100.0 + 0.2 * double(i));
    scan.odom_pose = odom;
    scan.laser_pose = odom;
    log.scans.push_back(scan);
    log.truth.push_back(truth[i]);
  }
  return log;
}

// The filter before the odometry checks.
RbpfOptions Unchecked(RbpfOptions options) {
  options.motion_input.source = MotionSource::kOdometry;
  options.odometry_check.enabled = false;
  return options;
}

double FinalError(const RbpfRunResult& run, const SimulatedLog& log) {
  return log.truth.back().between(run.trajectory.back().pose).translation().norm();
}

// Along the loop world's bottom corridor toward its end wall 5 m forward, then 2.5 m in reverse
// while the odometry says forward (the setting of the front-end's test of the same name).
SimulatedLog ReverseReportedAsForward() {
  std::vector<core::Pose2> path(10, core::Pose2(2.5, -5.5, 0.0));
  for (int k = 1; k <= 50; ++k) path.emplace_back(2.5 + 0.1 * k, -5.5, 0.0);
  const int reverse_from = int(path.size());
  for (int k = 1; k <= 25; ++k) path.emplace_back(7.5 - 0.1 * k, -5.5, 0.0);
  return Simulate(path, reverse_from);
}

// Up the bottom corridor, a 90° turn in place at its corner that the odometry reports as 36°,
// then up the right corridor.
SimulatedLog TurnReportedAsLess() {
  std::vector<core::Pose2> path(10, core::Pose2(4.5, -5.5, 0.0));
  for (int k = 1; k <= 40; ++k) path.emplace_back(4.5 + 0.1 * k, -5.5, 0.0);
  const int turn_from = int(path.size());
  for (int k = 1; k <= 15; ++k) path.emplace_back(8.5, -5.5, 6.0 * k * kDeg);
  const int turn_to = int(path.size());
  for (int k = 1; k <= 40; ++k) path.emplace_back(8.5, -5.5 + 0.1 * k, 90 * kDeg);
  return Simulate(path, -1, turn_from, turn_to, 0.4);
}

// On the reverse-as-forward corridor and the lost turn: the filter with `with` follows the scans
// (final pose within 0.15 m and 2°, `replaced` > 0), with `without` it follows the odometry.
void ExpectFollowsTheScans(const RbpfOptions& with_options, const RbpfOptions& without_options,
                           int64_t RbpfRunResult::*replaced) {
  const SimulatedLog reversed = ReverseReportedAsForward();
  const SimulatedLog turned = TurnReportedAsLess();
  for (const SimulatedLog* log : {&reversed, &turned}) {
    auto with = RunRbpf(log->scans, with_options);
    auto without = RunRbpf(log->scans, without_options);
    ASSERT_TRUE(with.ok() && without.ok());
    EXPECT_GT((*with).*replaced, 0);
    EXPECT_EQ((*without).*replaced, 0);
    EXPECT_LT(FinalError(*with, *log), 0.15) << FinalError(*with, *log);
    EXPECT_GT(FinalError(*without, *log), 0.5) << FinalError(*without, *log);
    const double heading = std::abs(core::NormalizeAngle(with->trajectory.back().pose.theta() - log->truth.back().theta()));
    EXPECT_LT(heading, 2 * kDeg) << heading / kDeg;
  }
}

// The motion input checked by the front-end: the steps where the odometry reports reversing as
// forward, or loses most of a turn, take the front-end's motion, and the chain of poses follows
// the truth; the others keep the odometry's increments exactly.
TEST(RbpfMotionInputTest, CheckedMotionTakesTheFrontEndsStepsWhereTheOdometryIsWrong) {
  const SimulatedLog reversed = ReverseReportedAsForward();
  const SimulatedLog turned = TurnReportedAsLess();
  const RbpfOptions options;  // motion_source "checked"
  for (const SimulatedLog* log : {&reversed, &turned}) {
    auto in = ComputeMotionInput(log->scans, options, FrontendOptions{});
    ASSERT_TRUE(in.ok()) << in.status();
    ASSERT_EQ(in->odom_poses.size(), log->scans.size());
    EXPECT_GT(in->steps_replaced, 0);
    EXPECT_LT(in->steps_replaced, in->steps);
    EXPECT_EQ(in->front_end_rejected_scans, 0);
    // Against the truth, relative to the first pose: the chain ends near it, the odometry far.
    const auto end_error = [&](const core::Pose2& first, const core::Pose2& last) {
      return (log->truth.front().between(log->truth.back())).between(first.between(last)).translation().norm();
    };
    const double checked = end_error(in->odom_poses.front(), in->odom_poses.back());
    const double odometry = end_error(log->scans.front().odom_pose, log->scans.back().odom_pose);
    EXPECT_LT(checked, 0.15) << checked;
    EXPECT_GT(odometry, 0.5) << odometry;
    // A step kept from the odometry has the odometry's increments to the bit.
    int kept = 0;
    size_t from = 0;
    for (size_t i = 1; i < log->scans.size(); ++i) {
      if (!in->processed[i]) continue;
      const core::Pose2 a = in->odom_poses[from].between(in->odom_poses[i]);
      const core::Pose2 b = log->scans[from].odom_pose.between(log->scans[i].odom_pose);
      if ((a.translation() - b.translation()).norm() < 1e-9 && std::abs(a.theta() - b.theta()) < 1e-9) ++kept;
      from = i;
    }
    EXPECT_EQ(kept + in->steps_replaced, in->steps);
  }
}

// With the log's odometry nothing is replaced and the input is the odometry; "front_end" chooses
// the processed scans by the front-end's motion, so it follows the truth in the reversing
// corridor where the odometry never stops moving forward.
TEST(RbpfMotionInputTest, OdometryAndFrontEndSources) {
  const SimulatedLog log = ReverseReportedAsForward();
  RbpfOptions options;
  options.motion_input.source = MotionSource::kOdometry;
  auto odometry = ComputeMotionInput(log.scans, options, FrontendOptions{});
  ASSERT_TRUE(odometry.ok());
  EXPECT_EQ(odometry->steps_replaced, 0);
  EXPECT_EQ(odometry->seconds_front_end, 0);
  for (size_t i = 0; i < log.scans.size(); ++i) {
    EXPECT_EQ(odometry->odom_poses[i].x(), log.scans[i].odom_pose.x());
  }
  options.motion_input.source = MotionSource::kFrontEnd;
  auto front_end = ComputeMotionInput(log.scans, options, FrontendOptions{});
  ASSERT_TRUE(front_end.ok());
  const core::Pose2 moved = front_end->odom_poses.front().between(front_end->odom_poses.back());
  const core::Pose2 truth = log.truth.front().between(log.truth.back());
  EXPECT_LT((moved.translation() - truth.translation()).norm(), 0.15);
  EXPECT_EQ(front_end->processed, SelectProcessedScans(front_end->odom_poses, options));
}

// The filter with the default motion input maps both corridors; on the odometry alone (all its
// checks off) it folds.
TEST(RbpfMotionInputTest, TheFilterOnTheCheckedMotionFollowsTheScans) {
  RbpfOptions options;
  options.filter.particles = 6;
  ExpectFollowsTheScans(options, Unchecked(options), &RbpfRunResult::motion_steps_replaced);
}

}  // namespace
}  // namespace adit::frontend
