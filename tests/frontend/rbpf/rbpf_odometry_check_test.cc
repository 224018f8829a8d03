// The RBPF mapper's odometry check (RbpfOptions::doubt_odometry) on simulated scans with known
// ground truth: odometry that reports reverse motion as forward (as fr079's does) and odometry
// that loses most of a turn in place. With the check and the motion model's outlier mixture
// (odometry_outlier_probability; override_needs_weight false: not the defaults, README) the filter
// follows the scans; without it
// (the filter before the check: the plain Gaussian motion model, matching only from the
// odometry's prediction) it follows the odometry and its map folds.
#include <cmath>
#include <vector>

#include <gtest/gtest.h>

#include "core/laser_scan.h"
#include "core/pose2.h"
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

// The filter before the odometry check.
RbpfOptions Unchecked(RbpfOptions options) {
  options.doubt_odometry = false;
  options.match_odometry = false;
  options.odometry_outlier_probability = 0;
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

// The check with the outlier mixture follows the scans where the odometry reports reverse as forward.
TEST(RbpfOdometryCheckTest, FollowsTheScansWhenTheOdometryReportsReverseAsForward) {
  const SimulatedLog log = ReverseReportedAsForward();
  ASSERT_GT(log.truth.back().between(log.scans.back().odom_pose).translation().norm(), 4.0);

  RbpfOptions options;
  options.particles = 6;
  options.odometry_outlier_probability = 0.05;  // the check as it maps fr079 seed 1 (not the default)
  options.override_needs_weight = false;
  options.match_odometry = false;  // the per-particle check alone
  auto checked = RunRbpf(log.scans, options);
  auto unchecked = RunRbpf(log.scans, Unchecked(options));
  ASSERT_TRUE(checked.ok() && unchecked.ok());
  EXPECT_LT(FinalError(*checked, log), 0.15) << FinalError(*checked, log);
  EXPECT_GT(checked->odometry_doubted, 0);
  EXPECT_GT(FinalError(*unchecked, log), 0.5) << FinalError(*unchecked, log);
  EXPECT_EQ(unchecked->odometry_doubted, 0);
}

// The rotation sweep finds the turn the odometry lost.
TEST(RbpfOdometryCheckTest, FindsTheRotationTheOdometryLostInATurnInPlace) {
  const SimulatedLog log = TurnReportedAsLess();
  ASSERT_GT(std::abs(core::NormalizeAngle(log.truth.back().theta() - log.scans.back().odom_pose.theta())), 40 * kDeg);

  RbpfOptions options;
  options.particles = 6;
  options.odometry_outlier_probability = 0.05;  // the check as it maps fr079 seed 1 (not the default)
  options.override_needs_weight = false;
  options.match_odometry = false;  // the per-particle check alone
  auto checked = RunRbpf(log.scans, options);
  auto unchecked = RunRbpf(log.scans, Unchecked(options));
  ASSERT_TRUE(checked.ok() && unchecked.ok());
  const auto heading_error = [&](const RbpfRunResult& r) {
    return std::abs(core::NormalizeAngle(r.trajectory.back().pose.theta() - log.truth.back().theta()));
  };
  EXPECT_LT(heading_error(*checked), 2 * kDeg) << heading_error(*checked) / kDeg;
  EXPECT_LT(FinalError(*checked, log), 0.15) << FinalError(*checked, log);
  EXPECT_GT(heading_error(*unchecked), 10 * kDeg) << heading_error(*unchecked) / kDeg;
}

// The once-per-scan check (match_odometry, the default) under the shipped Gaussian motion model
// (no outlier mixture, override_needs_weight): the same reverse-as-forward corridor and the lost
// turn; without it (the per-particle check alone) the filter follows the odometry.
TEST(RbpfOdometryCheckTest, TheOncePerScanMatchFollowsTheScansWhereTheOdometryLostItsSignOrATurn) {
  const SimulatedLog reversed = ReverseReportedAsForward();
  const SimulatedLog turned = TurnReportedAsLess();
  RbpfOptions matched;
  matched.particles = 6;
  RbpfOptions options = matched;
  options.match_odometry = false;
  for (const SimulatedLog* log : {&reversed, &turned}) {
    auto with = RunRbpf(log->scans, matched);
    auto without = RunRbpf(log->scans, options);
    ASSERT_TRUE(with.ok() && without.ok());
    EXPECT_GT(with->odometry_replaced, 0);
    EXPECT_EQ(without->odometry_replaced, 0);
    EXPECT_LT(FinalError(*with, *log), 0.15) << FinalError(*with, *log);
    EXPECT_GT(FinalError(*without, *log), 0.5) << FinalError(*without, *log);
    const double heading = std::abs(core::NormalizeAngle(with->trajectory.back().pose.theta() - log->truth.back().theta()));
    EXPECT_LT(heading, 2 * kDeg) << heading / kDeg;
  }
}

}  // namespace
}  // namespace adit::frontend
