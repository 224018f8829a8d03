// Tests of the scan matching primitives (core/matching): probability grid, inserter,
// branch-and-bound correlative matcher (against brute force; concurrent searches of one matcher
// with their own scratch equal to serial ones), Ceres refinement and covariance.
#include <cmath>
#include <random>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

#include "core/carmen_reader.h"
#include "core/covariance.h"
#include "core/matching/ceres_scan_matcher.h"
#include "core/matching/correlative_scan_matcher.h"
#include "core/matching/point_cloud_filter.h"
#include "core/matching/probability_grid.h"
#include "core/matching/probability_grid_inserter.h"
#include "sim/laser_model.h"
#include "sim/world.h"
#include "testing/source_dir.h"

namespace adit::core {
namespace {

constexpr double kDeg = M_PI / 180.0;

std::vector<LaserScan> IntelHead() {
  auto log = ReadCarmenLog(std::string(ADIT_SOURCE_DIR) + "/data/test/intel_head.clf.gz");
  EXPECT_TRUE(log.ok()) << log.status();
  return log.ok() ? log->scans : std::vector<LaserScan>{};
}

ProbabilityGrid GridFromScan(const PointCloud2& points, int times = 3) {
  ProbabilityGrid grid(0.05);
  ProbabilityGridInserter inserter;
  for (int i = 0; i < times; ++i) inserter.Insert(Pose2(), points, {}, &grid);
  return grid;
}

TEST(ProbabilityGridTest, InsertMarksHitsOccupiedAndRaysFree) {
  ProbabilityGrid grid(0.05);
  ProbabilityGridInserter inserter;
  PointCloud2 points = {Point2(2.0f, 0.0f), Point2(0.0f, 3.0f)};
  for (int i = 0; i < 5; ++i) inserter.Insert(Pose2(), points, {}, &grid);
  const Eigen::Array2i hit = grid.CellOf({2.0, 0.0});
  const Eigen::Array2i free = grid.CellOf({1.0, 0.0});
  const Eigen::Array2i unknown = grid.CellOf({1.0, 1.0});
  EXPECT_GT(grid.Probability(hit.x(), hit.y()), 0.6);
  EXPECT_LT(grid.Probability(free.x(), free.y()), 0.47);
  EXPECT_FALSE(grid.IsKnown(unknown.x(), unknown.y()));
  // Byte round trip keeps probabilities to within the byte quantisation.
  auto back = ProbabilityGrid::FromBytes(grid.geometry(), grid.ToBytes());
  ASSERT_TRUE(back.ok());
  EXPECT_NEAR(back->Probability(hit.x(), hit.y()), grid.Probability(hit.x(), hit.y()), 0.004);
  EXPECT_FALSE(back->IsKnown(unknown.x(), unknown.y()));
  EXPECT_FALSE(ProbabilityGrid::FromBytes(grid.geometry(), {1, 2, 3}).ok());
}

TEST(ProbabilityGridTest, FromOccupancyGridKeepsProbabilities) {
  OccupancyGrid occ;
  occ.InsertScan(Pose2(), {Point2(1.5f, 0.2f)});
  const ProbabilityGrid grid = ProbabilityGrid::FromOccupancyGrid(occ);
  const Eigen::Array2i c = occ.CellOf({1.5, 0.2});
  EXPECT_NEAR(grid.Probability(c.x(), c.y()), occ.Probability(c.x(), c.y()), 1e-3);
}

TEST(VoxelFilterTest, KeepsOnePointPerVoxelInOrder) {
  PointCloud2 in = {Point2(0.01f, 0.01f), Point2(0.02f, 0.02f), Point2(1.0f, 1.0f),
                    Point2(0.03f, 0.04f)};
  const PointCloud2 out = VoxelFiltered(in, 0.1);
  ASSERT_EQ(out.size(), 2u);
  EXPECT_EQ(out[0], in[0]);
  EXPECT_EQ(out[1], in[2]);
  AdaptiveVoxelFilterOptions options;
  options.min_num_points = 3;
  options.max_length_m = 0.5;
  PointCloud2 adaptive;
  AdaptiveVoxelFilter(in, options, &adaptive);
  EXPECT_GE(adaptive.size(), 3u);
}

TEST(CorrelativeScanMatcherTest, RecoversKnownOffsetOnRealScan) {
  const std::vector<LaserScan> scans = IntelHead();
  ASSERT_GT(scans.size(), 200u);
  for (size_t index : {50u, 120u, 200u}) {
    const PointCloud2 points = ScanToPoints(scans[index], 0.1, 30.0);
    const ProbabilityGrid grid = GridFromScan(points);
    FastCorrelativeScanMatcher matcher(grid, 5);
    // The truth is the identity; start from a guess off by (0.15 m, 0.1 m, 4°).
    const Pose2 guess(0.15, 0.10, 4.0 * kDeg);
    CorrelativeSearchWindow window;
    window.linear_window_m = 0.3;
    window.angular_window_rad = 10.0 * kDeg;
    CorrelativeMatch coarse;
    ASSERT_TRUE(matcher.Match(guess, points, window, 0.3, &coarse));
    EXPECT_NEAR(coarse.pose.x(), 0.0, 0.051) << index;
    EXPECT_NEAR(coarse.pose.y(), 0.0, 0.051) << index;
    EXPECT_NEAR(coarse.pose.theta(), 0.0, 1.0 * kDeg) << index;
    CeresScanMatcher refiner;
    ScanMatchResult fine;
    ASSERT_TRUE(refiner.Match(grid, points, coarse.pose, coarse.pose.translation(),
                              coarse.pose.theta(), &fine));
    EXPECT_NEAR(fine.pose.x(), 0.0, 0.01) << index;
    EXPECT_NEAR(fine.pose.y(), 0.0, 0.01) << index;
    EXPECT_NEAR(fine.pose.theta(), 0.0, 0.3 * kDeg) << index;
    double guess_score = 0;
    Eigen::Matrix3d unused;
    refiner.Evaluate(grid, points, guess, &guess_score, &unused);
    EXPECT_GT(fine.score, guess_score + 0.1);
    EXPECT_TRUE(IsSymmetricPositiveDefinite(fine.covariance));
  }
}

TEST(CorrelativeScanMatcherTest, BranchAndBoundMatchesBruteForce) {
  const std::vector<LaserScan> scans = IntelHead();
  ASSERT_GT(scans.size(), 150u);
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> offset(-0.2, 0.2), angle(-5 * kDeg, 5 * kDeg);
  for (int trial = 0; trial < 6; ++trial) {
    // Grid from one scan, matching a later scan: a realistic, non-trivial score landscape.
    const size_t index = 30 + size_t(trial) * 20;
    const ProbabilityGrid grid = GridFromScan(ScanToPoints(scans[index], 0.1, 30.0), 2);
    const PointCloud2 points =
        VoxelFiltered(ScanToPoints(scans[index + 3], 0.1, 30.0), 0.1);
    const Pose2 guess(offset(rng), offset(rng), angle(rng));
    CorrelativeSearchWindow window;
    window.linear_window_m = 0.35;
    window.angular_window_rad = 6 * kDeg;
    window.angular_step_rad = 1 * kDeg;
    for (int depth : {1, 3, 5}) {
      FastCorrelativeScanMatcher matcher(grid, depth);
      CorrelativeMatch bb, brute;
      ASSERT_TRUE(matcher.Match(guess, points, window, 0.1, &bb));
      ASSERT_TRUE(matcher.MatchBruteForce(guess, points, window, 0.1, &brute));
      EXPECT_DOUBLE_EQ(bb.score, brute.score) << "trial " << trial << " depth " << depth;
      // Equal scores; the poses agree unless the maximum is tied.
      EXPECT_NEAR(matcher.ScorePose(bb.pose, points), brute.score, 1e-9);
      if (depth == 5) {
        EXPECT_LT(bb.evaluated, brute.evaluated);
      }
    }
  }
}

TEST(CorrelativeScanMatcherTest, WorkBoundStopsTheSearchWithoutAMatch) {
  const std::vector<LaserScan> scans = IntelHead();
  ASSERT_GT(scans.size(), 100u);
  const PointCloud2 points = ScanToPoints(scans[80], 0.1, 30.0);
  const ProbabilityGrid grid = GridFromScan(points);
  FastCorrelativeScanMatcher matcher(grid, 5);
  CorrelativeSearchWindow window;
  window.linear_window_m = 1.0;
  window.angular_window_rad = 20 * kDeg;
  window.angular_step_rad = 1 * kDeg;
  const Pose2 guess(0.3, -0.2, 5 * kDeg);
  CorrelativeMatch unbounded;
  ASSERT_TRUE(matcher.Match(guess, points, window, 0.3, &unbounded));
  EXPECT_FALSE(unbounded.budget_exhausted);
  // Enough work: the same answer; too little: no match, flagged.
  window.max_evaluated = unbounded.evaluated + 1000;
  CorrelativeMatch enough;
  ASSERT_TRUE(matcher.Match(guess, points, window, 0.3, &enough));
  EXPECT_FALSE(enough.budget_exhausted);
  EXPECT_DOUBLE_EQ(enough.score, unbounded.score);
  window.max_evaluated = unbounded.evaluated / 10;
  CorrelativeMatch starved;
  EXPECT_FALSE(matcher.Match(guess, points, window, 0.3, &starved));
  EXPECT_TRUE(starved.budget_exhausted);
  EXPECT_LT(starved.evaluated, unbounded.evaluated);
  // The next unbounded search is not affected by the previous one's stop.
  window.max_evaluated = 0;
  CorrelativeMatch again;
  ASSERT_TRUE(matcher.Match(guess, points, window, 0.3, &again));
  EXPECT_DOUBLE_EQ(again.score, unbounded.score);
}

TEST(CorrelativeScanMatcherTest, ConcurrentSearchesWithOwnScratchEqualSerialOnes) {
  const std::vector<LaserScan> scans = IntelHead();
  ASSERT_GT(scans.size(), 160u);
  const ProbabilityGrid grid = GridFromScan(ScanToPoints(scans[100], 0.1, 30.0), 2);
  const FastCorrelativeScanMatcher matcher(grid, 5);
  CorrelativeSearchWindow window;
  window.linear_window_m = 0.4;
  window.angular_window_rad = 8 * kDeg;
  window.angular_step_rad = 0.5 * kDeg;
  window.max_evaluated = 700;  // some searches stop: the flag must stay per search
  std::vector<PointCloud2> clouds;
  std::vector<Pose2> guesses;
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> offset(-0.2, 0.2), angle(-4 * kDeg, 4 * kDeg);
  for (size_t k = 0; k < 8; ++k) {
    clouds.push_back(VoxelFiltered(ScanToPoints(scans[96 + k], 0.1, 30.0), 0.1));
    guesses.emplace_back(offset(rng), offset(rng), angle(rng));
  }
  std::vector<CorrelativeMatch> serial(clouds.size());
  std::vector<bool> serial_found(clouds.size());
  FastCorrelativeScanMatcher::Scratch scratch;
  for (size_t k = 0; k < clouds.size(); ++k) {
    serial_found[k] = matcher.Match(guesses[k], clouds[k], window, 0.2, &serial[k], &scratch);
  }
  std::vector<CorrelativeMatch> parallel(clouds.size());
  std::vector<char> parallel_found(clouds.size());
  std::vector<std::thread> threads;
  for (size_t t = 0; t < 3; ++t) {
    threads.emplace_back([&, t] {
      FastCorrelativeScanMatcher::Scratch own;
      for (size_t k = t; k < clouds.size(); k += 3) {
        parallel_found[k] = matcher.Match(guesses[k], clouds[k], window, 0.2, &parallel[k], &own);
      }
    });
  }
  for (std::thread& t : threads) t.join();
  int found = 0, exhausted = 0;
  for (size_t k = 0; k < clouds.size(); ++k) {
    found += serial_found[k];
    exhausted += serial[k].budget_exhausted;
    EXPECT_EQ(bool(parallel_found[k]), serial_found[k]) << k;
    EXPECT_EQ(parallel[k].budget_exhausted, serial[k].budget_exhausted) << k;
    EXPECT_EQ(parallel[k].evaluated, serial[k].evaluated) << k;
    EXPECT_EQ(parallel[k].score, serial[k].score) << k;
    EXPECT_EQ(parallel[k].pose.vector(), serial[k].pose.vector()) << k;
  }
  EXPECT_GT(found, 0);
  EXPECT_GT(exhausted, 0);
}

TEST(CeresScanMatcherTest, CovarianceIsLargerAlongCorridorAxis) {
  const sim::World world = sim::MakeCorridorWorld(40.0, 2.0);
  sim::LaserModelOptions laser_options;
  laser_options.max_range_m = 8.0;  // the corridor's ends stay out of range
  sim::LaserModel laser(laser_options);
  ProbabilityGrid grid(0.05);
  ProbabilityGridInserter inserter;
  for (int i = 0; i < 20; ++i) {
    const Pose2 truth(-2.0 + 0.2 * i, 0.1, 0.0);
    const LaserScan scan = laser.Scan(world, truth, truth, i);
    inserter.Insert(truth, ScanToPoints(scan, 0.1, 7.9), {}, &grid);
  }
  const Pose2 truth(0.0, 0.1, 0.02);
  const LaserScan scan = laser.Scan(world, truth, truth, 100);
  const PointCloud2 points = ScanToPoints(scan, 0.1, 7.9);
  CeresScanMatcher matcher;
  ScanMatchResult result;
  ASSERT_TRUE(matcher.Match(grid, points, Pose2(0.03, 0.13, 0.03), {0.03, 0.13}, 0.03, &result));
  EXPECT_TRUE(IsSymmetricPositiveDefinite(result.covariance));
  EXPECT_NEAR(result.pose.y(), 0.1, 0.02);
  EXPECT_NEAR(result.pose.theta(), 0.02, 0.5 * kDeg);
  const double along = result.covariance(0, 0), across = result.covariance(1, 1);
  EXPECT_GT(along, 10.0 * across) << result.covariance;
  // Sane scale: a well-constrained direction is known to centimetres, not metres or microns.
  EXPECT_LT(std::sqrt(across), 0.05);
  EXPECT_GE(std::sqrt(across), 0.004);
  EXPECT_LE(std::sqrt(along), 1.0 + 1e-9);
}

TEST(CeresScanMatcherTest, ClampedCovarianceIsAlwaysSpd) {
  Eigen::Matrix3d bad;
  bad << 1, 2, 0, 2, 1, 0, 0, 0, -1;  // indefinite
  EXPECT_TRUE(IsSymmetricPositiveDefinite(ClampCovariance(bad, 0.01, 1.0, 0.001, 0.3)));
  const Eigen::Matrix3d tiny = Eigen::Matrix3d::Identity() * 1e-12;
  const Eigen::Matrix3d c = ClampCovariance(tiny, 0.01, 1.0, 0.001, 0.3);
  EXPECT_NEAR(c(0, 0), 1e-4, 1e-9);
  EXPECT_NEAR(c(2, 2), 1e-6, 1e-12);
}

}  // namespace
}  // namespace adit::core
