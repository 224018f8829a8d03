// LocalSlam on simulated scans with known ground truth: submap completion after ~5 m of travel
// or the scan count, every scan in exactly one submap's scan_poses, the sequential constraint,
// accuracy under noisy odometry with slips, and a laser mount offset taken from the scans.
#include <cmath>
#include <memory>
#include <random>
#include <vector>

#include <gtest/gtest.h>

#include "core/covariance.h"
#include "frontend/frontend_options.h"
#include "frontend/local_slam.h"
#include "sim/laser_model.h"
#include "sim/loop_world_path.h"
#include "sim/odometry_model.h"
#include "sim/world.h"

namespace adit::frontend {
namespace {

constexpr double kDeg = M_PI / 180.0;

// Truth poses around the loop world's corridor centre line, `step_m` per scan on straight
// parts, turning in place at the corners in 6° steps, after 10 standing scans.
std::vector<core::Pose2> LoopPath(double step_m) {
  sim::LoopWorldPathOptions path;
  path.step_m = step_m;
  return sim::LoopWorldPath(path);
}

struct SimulatedLog {
  std::vector<core::LaserScan> scans;
  std::vector<core::Pose2> truth;  // laser poses
};

// Odometry = truth deltas with seeded noise; `slip_at` adds one large error there.
// `unsigned_odometry_from`: from that scan on the odometry reports reverse motion as forward
// motion (as fr079's does).
SimulatedLog Simulate(const std::vector<core::Pose2>& base_truth, uint64_t seed,
                      const core::Pose2& base_from_laser = core::Pose2(), int slip_at = -1,
                      int unsigned_odometry_from = -1) {
  const sim::World world = sim::MakeLoopWorld();
  sim::LaserModelOptions lo;
  lo.max_range_m = 20.0;
  lo.seed = seed;
  sim::LaserModel laser(lo);
  sim::AxisDriftOptions od;
  od.scale_x = 1.03;
  od.sigma_x_per_m = 0.01;
  od.sigma_y_per_m = 0.01;
  od.scale_theta = 1.02;
  od.sigma_theta_rad = 0.004;
  od.bias_theta_rad = 0.002;
  od.seed = seed + 1;
  sim::AxisDriftOdometry drift(od);
  SimulatedLog log;
  core::Pose2 odom = base_truth.front();
  for (size_t i = 0; i < base_truth.size(); ++i) {
    if (i > 0) {
      core::Pose2 noisy = drift.NoisyIncrement(base_truth[i - 1].between(base_truth[i]));
      if (int(i) == slip_at) noisy = noisy * core::Pose2(0.15, -0.1, 12 * kDeg);
      if (unsigned_odometry_from >= 0 && int(i) >= unsigned_odometry_from) {
        noisy = core::Pose2(std::abs(noisy.x()), noisy.y(), noisy.theta());
      }
      odom = odom * noisy;
    }
    const core::Pose2 laser_truth = base_truth[i] * base_from_laser;
    core::LaserScan scan = laser.Scan(world, laser_truth, odom, 100.0 + 0.2 * double(i));
    scan.odom_pose = odom;
    scan.base_from_laser = base_from_laser;
    scan.laser_pose = odom * base_from_laser;
    log.scans.push_back(scan);
    log.truth.push_back(laser_truth);
  }
  return log;
}

struct SlamRun {
  std::vector<std::shared_ptr<const core::Submap>> submaps;
  std::unique_ptr<LocalSlam> slam;
};

SlamRun RunLocalSlam(const SimulatedLog& log, const FrontendOptions& options) {
  SlamRun run;
  auto slam = LocalSlam::Create(options, 0, [&run](std::shared_ptr<const core::Submap> s) {
    run.submaps.push_back(std::move(s));
  });
  EXPECT_TRUE(slam.ok()) << slam.status();
  run.slam = std::move(*slam);
  for (const auto& scan : log.scans) EXPECT_TRUE(run.slam->AddScan(scan).ok());
  run.slam->Finish();
  return run;
}

// Local frame = odometry frame of the first scan, which starts at the truth: poses comparable.
double MaxRelativeError(const std::vector<core::TimedPose2>& est, const std::vector<core::Pose2>& truth,
                        int gap, double* max_rot) {
  double worst = 0;
  *max_rot = 0;
  for (size_t i = 0; i + size_t(gap) < est.size(); ++i) {
    const core::Pose2 e = est[i].pose.between(est[i + size_t(gap)].pose);
    const core::Pose2 t = truth[i].between(truth[i + size_t(gap)]);
    const core::Pose2 err = t.between(e);
    worst = std::max(worst, err.translation().norm());
    *max_rot = std::max(*max_rot, std::abs(err.theta()));
  }
  return worst;
}

TEST(LocalSlamTest, EveryScanBelongsToExactlyOneSubmap) {
  const SimulatedLog log = Simulate(LoopPath(0.1), 3);
  const SlamRun run = RunLocalSlam(log, FrontendOptions{});
  ASSERT_GE(run.submaps.size(), 10u);
  std::vector<double> times;
  for (size_t k = 0; k < run.submaps.size(); ++k) {
    const core::Submap& s = *run.submaps[k];
    EXPECT_EQ(s.id.index, int64_t(k));  // dense, in order, handed over as finished
    EXPECT_FALSE(s.grid_cells.empty());
    EXPECT_EQ(s.grid_cells.size(), size_t(s.grid_geometry.width) * size_t(s.grid_geometry.height));
    EXPECT_FALSE(s.points.empty());
    EXPECT_TRUE(core::IsSymmetricPositiveDefinite(s.covariance)) << s.covariance;
    for (const auto& p : s.scan_poses) times.push_back(p.time_s);
    if (k > 0) {
      const core::Pose2 expected = run.submaps[k - 1]->local_pose.between(s.local_pose);
      EXPECT_NEAR(expected.x(), s.previous_from_this.x(), 1e-9);
      EXPECT_NEAR(expected.y(), s.previous_from_this.y(), 1e-9);
    }
  }
  ASSERT_EQ(times.size(), log.scans.size());
  for (size_t i = 0; i < times.size(); ++i) EXPECT_EQ(times[i], log.scans[i].time_s);
  // Scan poses recomposed with the submap poses are the local trajectory.
  const auto& local = run.slam->local_trajectory();
  size_t i = 0;
  for (const auto& s : run.submaps) {
    for (const auto& p : s->scan_poses) {
      const core::Pose2 recomposed = s->local_pose * p.pose;
      EXPECT_NEAR(recomposed.x(), local[i].pose.x(), 1e-9);
      EXPECT_NEAR(recomposed.theta(), local[i].pose.theta(), 1e-9);
      ++i;
    }
  }
}

TEST(LocalSlamTest, LogEndingRightAfterASubmapFinishedSendsNoEmptySubmap) {
  const SimulatedLog full = Simulate(LoopPath(0.1), 7);
  // Find the scan whose insertion finished the second submap, then end the log there.
  size_t cut = 0;
  {
    size_t finished = 0;
    auto slam = LocalSlam::Create(FrontendOptions{}, 0, [&finished](std::shared_ptr<const core::Submap>) {
      ++finished;
    });
    ASSERT_TRUE(slam.ok());
    for (size_t i = 0; i < full.scans.size() && cut == 0; ++i) {
      ASSERT_TRUE((*slam)->AddScan(full.scans[i]).ok());
      if (finished == 2) cut = i + 1;
    }
  }
  ASSERT_GT(cut, 0u);
  SimulatedLog head;
  head.scans.assign(full.scans.begin(), full.scans.begin() + long(cut));
  head.truth.assign(full.truth.begin(), full.truth.begin() + long(cut));
  const SlamRun run = RunLocalSlam(head, FrontendOptions{});
  ASSERT_EQ(run.submaps.size(), 2u);
  size_t owned = 0;
  for (const auto& s : run.submaps) {
    EXPECT_FALSE(s->scan_poses.empty());
    owned += s->scan_poses.size();
  }
  EXPECT_EQ(owned, cut);  // every scan still in exactly one submap
}

TEST(LocalSlamTest, SubmapsFinishAfterAboutFiveMetresOfTravel) {
  FrontendOptions options;
  options.submaps.insertions = 1000;  // travel decides
  const SimulatedLog log = Simulate(LoopPath(0.1), 4);
  const SlamRun run = RunLocalSlam(log, options);
  // A new submap starts every half of the travel: origins about 2.5 m apart along the path.
  int near_half = 0;
  for (size_t k = 1; k + 1 < run.submaps.size(); ++k) {
    const double d = run.submaps[k]->previous_from_this.translation().norm();
    EXPECT_LE(d, options.submaps.travel_m / 2 + 0.2) << k;
    if (d >= options.submaps.travel_m / 2 - 0.3) ++near_half;
  }
  EXPECT_GE(near_half, int(run.submaps.size()) / 2);
  // 56 m of path: about 22 submaps.
  EXPECT_NEAR(double(run.submaps.size()), 56.0 / 2.5, 3.0);
}

TEST(LocalSlamTest, SubmapsFinishAfterScanCountWhenRotatingInPlace) {
  FrontendOptions options;
  options.submaps.insertions = 20;
  std::vector<core::Pose2> spin;
  for (int i = 0; i < 120; ++i) spin.emplace_back(-8.5, -5.5, i * 3 * kDeg);
  const SimulatedLog log = Simulate(spin, 5);
  const SlamRun run = RunLocalSlam(log, options);
  // Every scan is inserted (3° > the motion filter); submap k >= 1 is matched against for the
  // second half of its 20 insertions.
  ASSERT_GE(run.submaps.size(), 5u);
  EXPECT_EQ(run.submaps[0]->scan_poses.size(), 20u);
  for (size_t k = 1; k + 1 < run.submaps.size(); ++k) {
    EXPECT_EQ(run.submaps[k]->scan_poses.size(), 10u) << k;
  }
}

TEST(LocalSlamTest, TracksNoisyOdometryWithSlipsAccurately) {
  const SimulatedLog log = Simulate(LoopPath(0.1), 6, core::Pose2(), 150);
  const SlamRun run = RunLocalSlam(log, FrontendOptions{});
  const auto& local = run.slam->local_trajectory();
  ASSERT_EQ(local.size(), log.truth.size());
  double max_rot = 0;
  // Consecutive scans and 2 s apart: centimetre-level, despite the 12° slip.
  const double e1 = MaxRelativeError(local, log.truth, 1, &max_rot);
  EXPECT_LT(e1, 0.03);
  EXPECT_LT(max_rot, 1.2 * kDeg);
  const double e10 = MaxRelativeError(local, log.truth, 10, &max_rot);
  EXPECT_LT(e10, 0.05);
  EXPECT_LT(max_rot, 2.0 * kDeg);  // worst pair straddles the slip (1.66° with this seed)
  // Accumulated drift over the 56 m loop stays small (odometry alone drifts metres).
  const core::Pose2 err = log.truth.back().between(local.back().pose);
  EXPECT_LT(err.translation().norm(), 0.5);
  const core::Pose2 odom_err = log.truth.back().between(log.scans.back().laser_pose);
  EXPECT_GT(odom_err.translation().norm(), 1.0);
}

// Along the loop world's bottom corridor toward its end wall (in view, so the scans fix the
// position along the corridor) 5 m forward, then 2.5 m in reverse while the odometry says
// forward: the matches disagree with the odometry, the scans' constant-velocity
// hypothesis wins on score, and the trajectory follows the truth. Without the check (gate 0)
// the prediction runs the wrong way and the window cannot follow.
TEST(LocalSlamTest, FollowsTheScansWhenTheOdometryReportsReverseAsForward) {
  std::vector<core::Pose2> path(10, core::Pose2(2.5, -5.5, 0.0));
  for (int k = 1; k <= 50; ++k) path.emplace_back(2.5 + 0.1 * k, -5.5, 0.0);
  const int reverse_from = int(path.size());
  for (int k = 1; k <= 25; ++k) path.emplace_back(7.5 - 0.1 * k, -5.5, 0.0);
  const SimulatedLog log = Simulate(path, 11, core::Pose2(), -1, reverse_from);
  const core::Pose2 odom_err = log.truth.back().between(log.scans.back().laser_pose);
  ASSERT_GT(odom_err.translation().norm(), 4.0);  // the odometry is 5 m off at the end

  const SlamRun run = RunLocalSlam(log, FrontendOptions{});
  const auto& local = run.slam->local_trajectory();
  ASSERT_EQ(local.size(), log.truth.size());
  double max_rot = 0;
  EXPECT_LT(MaxRelativeError(local, log.truth, 1, &max_rot), 0.05);
  EXPECT_LT(log.truth.back().between(local.back().pose).translation().norm(), 0.15);
  EXPECT_GT(run.slam->stats().matches_overriding_odometry, 20);
  EXPECT_EQ(run.slam->stats().matches_replaced_by_odometry, 0);

  FrontendOptions unchecked;
  unchecked.odometry_check.gate_chi2 = 0;
  const SlamRun blind = RunLocalSlam(log, unchecked);
  EXPECT_GT(log.truth.back().between(blind.slam->local_trajectory().back().pose).translation().norm(),
            0.5);
}

// A laser with an 80 m no-return value that reports spurious far readings inside stretches of
// no-returns (as the hospital log does, there at 40-66 m; here at 25-38 m, inside max_range_m,
// in a world whose walls are all nearer than 20 m): the lone far readings never reach a
// submap and the trajectory is unharmed; with the rule off they do reach the submaps.
TEST(LocalSlamTest, DropsLoneFarReturnsAmongNoReturns) {
  SimulatedLog log = Simulate(LoopPath(0.1), 12);
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<float> spurious(25.0f, 38.0f);
  int injected = 0;
  for (core::LaserScan& scan : log.scans) {
    scan.max_range_m = 80.0;
    // Beams 60..69 see no return (a glass door), one of them a spurious far reading.
    for (size_t b = 60; b < 70; ++b) scan.ranges_m[b] = 80.0f;
    scan.ranges_m[64 + size_t(scan.sequence % 3)] = spurious(rng);
    ++injected;
  }
  // Farthest point of the submaps begun after the rule's warm-up (10 000 ranges: ~60 scans).
  auto farthest = [](const SlamRun& run) {
    double m = 0;
    for (const auto& s : run.submaps) {
      if (s->first_scan_time_s < 100.0 + 0.2 * 100) continue;
      for (const core::Point2& p : s->points) m = std::max(m, double(p.norm()));
    }
    return m;
  };
  const SlamRun run = RunLocalSlam(log, FrontendOptions{});
  EXPECT_GT(run.slam->stats().lone_far_returns, injected - 100);
  EXPECT_LE(run.slam->stats().lone_far_returns, injected);
  EXPECT_LT(farthest(run), 24.0);
  double max_rot = 0;
  EXPECT_LT(MaxRelativeError(run.slam->local_trajectory(), log.truth, 5, &max_rot), 0.08);

  FrontendOptions keep;
  keep.range_filter.drop_lone_far_returns = false;
  const SlamRun kept = RunLocalSlam(log, keep);
  EXPECT_EQ(kept.slam->stats().lone_far_returns, 0);
  EXPECT_GT(farthest(kept), 25.0);
}

TEST(LocalSlamTest, UsesTheLaserMountOffsetFromTheScan) {
  const core::Pose2 base_from_laser(0.25, 0.0, 0.0);
  const SimulatedLog log = Simulate(LoopPath(0.1), 7, base_from_laser);
  const SlamRun run = RunLocalSlam(log, FrontendOptions{});
  const auto& local = run.slam->local_trajectory();
  double max_rot = 0;
  EXPECT_LT(MaxRelativeError(local, log.truth, 5, &max_rot), 0.05);
  EXPECT_LT(max_rot, 1.5 * kDeg);
}

TEST(LocalSlamTest, RejectsUnusableScans) {
  auto slam = LocalSlam::Create(FrontendOptions{}, 0, [](std::shared_ptr<const core::Submap>) {});
  ASSERT_TRUE(slam.ok());
  core::LaserScan empty;
  EXPECT_EQ((*slam)->AddScan(empty).code(), absl::StatusCode::kInvalidArgument);
  core::LaserScan nan_pose;
  nan_pose.ranges_m = {1.0f, 2.0f};
  nan_pose.angle_increment_rad = 0.01;
  nan_pose.laser_pose = core::Pose2(std::nan(""), 0, 0);
  EXPECT_EQ((*slam)->AddScan(nan_pose).code(), absl::StatusCode::kInvalidArgument);
  FrontendOptions bad;
  bad.submaps.resolution_m = 0;
  EXPECT_FALSE(LocalSlam::Create(bad, 0, [](std::shared_ptr<const core::Submap>) {}).ok());
}

}  // namespace
}  // namespace adit::frontend
