// Seed 001's active loop closing, piece by piece: the topological map's node rule (distance c
// and visibility) and edges, loop opportunities on drawn maps (a shortcut through a door, none
// through a wall), H(t) on known particle clouds, the two stop rules deciding differently, and
// the loop closer's state machine from the opportunity to the stop.
#include "frontend/exploration/active_loop_closer.h"

#include <cmath>

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "core/tiled_occupancy_grid.h"
#include "tests/frontend/exploration/grid_art.h"

namespace adit::exploration {
namespace {

using testing::Block;
using testing::Fill;
using testing::GridFromArt;

// Line of sight on a drawn grid: no occupied cell on the segment.
TopologicalMap::Visibility SeeOn(const ExplorationGrid& grid) {
  return [&grid](const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
    const int n = std::max(1, int(std::ceil((b - a).norm() / (0.5 * grid.resolution_m()))));
    for (int k = 0; k <= n; ++k) {
      const Eigen::Array2i c = grid.CellOf(a + (b - a) * (double(k) / n));
      if (grid.At(c.x(), c.y()) == CellState::kOccupied) return false;
    }
    return true;
  };
}

// A 24 × 4 m hall (0.1 m cells) split lengthwise by a wall at y = 2 from x = 0 to 21: a U from
// the bottom-left, round the right end, back along the top. `door`: a 1 m gap in the wall at
// x = 3.0..4.1, so the U's ends are also joined there.
ExplorationGrid Hall(bool door) {
  std::vector<std::string> art = Block(42, 242, '.');
  Fill(&art, 0, 0, 0, 241, '#'), Fill(&art, 41, 41, 0, 241, '#');
  Fill(&art, 0, 41, 0, 0, '#'), Fill(&art, 0, 41, 241, 241, '#');
  Fill(&art, 20, 21, 0, 211, '#');  // rows 20-21: y ≈ 2.0-2.2
  if (door) Fill(&art, 20, 21, 30, 40, '.');
  return GridFromArt(art);
}

// The U's centre line from (1, 1) to the right end and back to (x_end, 3.2), every 0.25 m.
std::vector<Eigen::Vector2d> UPath(double x_end) {
  std::vector<Eigen::Vector2d> path;
  for (double x = 1.0; x <= 22.6; x += 0.25) path.emplace_back(x, 1.0);
  for (double y = 1.25; y <= 3.2; y += 0.25) path.emplace_back(22.6, y);
  for (double x = 22.6; x >= x_end; x -= 0.25) path.emplace_back(x, 3.2);
  return path;
}

TopologicalMap Drive(const ExplorationGrid& grid, const std::vector<Eigen::Vector2d>& path) {
  TopologicalMap topo(2.5);
  for (size_t i = 0; i < path.size(); ++i) topo.Update(path[i], int64_t(i), SeeOn(grid));
  return topo;
}

TEST(TopologicalMapTest, ANodeEveryCMetresAndWhenNoNodeIsVisible) {
  // An open room: nodes only by distance, every ~2.5 m along a straight drive, chained.
  const ExplorationGrid room = GridFromArt(Block(40, 200, '.'));
  TopologicalMap topo(2.5);
  int added = 0;
  for (double x = 0.5; x <= 11.0; x += 0.1) added += topo.Update({x, 2.0}, 0, SeeOn(room));
  ASSERT_EQ(added, 5);  // at 0.5, 3.1, 5.7, 8.3 and 10.9: ~2.6 m apart (the first step > c)
  EXPECT_EQ(topo.edges(), 4);
  for (size_t i = 1; i < topo.nodes().size(); ++i) {
    EXPECT_GT((topo.nodes()[i].position_m - topo.nodes()[i - 1].position_m).norm(), 2.5);
    EXPECT_LT((topo.nodes()[i].position_m - topo.nodes()[i - 1].position_m).norm(), 2.7);
  }
  // Visibility: 1 m past a wall the last node is near but hidden, and no other node is visible.
  std::vector<std::string> art = Block(40, 200, '.');
  Fill(&art, 0, 39, 100, 101, '#');  // a wall at x = 10.0-10.2 ...
  Fill(&art, 30, 34, 100, 101, '.');  // ... with a gap at y ≈ 0.5-0.9 (rows 30-34)
  const ExplorationGrid wall = GridFromArt(art);
  TopologicalMap hidden(2.5);
  hidden.Update({9.3, 0.7}, 0, SeeOn(wall));
  EXPECT_FALSE(hidden.Update({9.8, 0.7}, 1, SeeOn(wall)));   // near and visible: no node
  EXPECT_FALSE(hidden.Update({10.6, 0.7}, 2, SeeOn(wall)));  // through the gap: still visible
  EXPECT_TRUE(hidden.Update({10.6, 2.5}, 3, SeeOn(wall)));   // 2.0 m away, behind the wall
  ASSERT_EQ(hidden.nodes().size(), 2u);
  EXPECT_EQ(hidden.ShortestPath(1, 0), (std::vector<int>{1, 0}));
  EXPECT_EQ(hidden.nodes()[0].last_visit_step, 2);  // the robot was at node 0 until step 2
}

TEST(TopologicalMapTest, ReturningToAnOldNodeJoinsItToTheCurrentOne) {
  const ExplorationGrid room = GridFromArt(Block(100, 100, '.'));
  TopologicalMap topo(2.5);
  // A 6 × 6 m square round the room, back to the start.
  std::vector<Eigen::Vector2d> path;
  for (double t = 0; t <= 6; t += 0.1) path.emplace_back(2 + t, 2);
  for (double t = 0; t <= 6; t += 0.1) path.emplace_back(8, 2 + t);
  for (double t = 0; t <= 6; t += 0.1) path.emplace_back(8 - t, 8);
  for (double t = 0; t <= 6; t += 0.1) path.emplace_back(2, 8 - t);
  for (const auto& p : path) topo.Update(p, 0, SeeOn(room));
  EXPECT_EQ(topo.current(), 0);  // back at the first node
  EXPECT_GE(topo.edges(), int64_t(topo.nodes().size()));  // a ring (chords at corners allowed)
  EXPECT_LT(topo.Distances(int(topo.nodes().size()) - 1)[0], 5.0);  // joined, not 20 m round
}

TEST(LoopOpportunityTest, AShortcutThroughADoorIsOneAWallIsNot) {
  // At (6, 3.2) on the U's top leg, the bottom leg's nodes at x = 3.75 and 6.5 are 3.1 and 2.3 m
  // away in a straight line: through the door the first is < 6 m along the grid and ~36 m in the
  // topological map, an opportunity, and the entry point.
  const LoopClosingOptions options;
  const ExplorationGrid with_door = Hall(true), without = Hall(false);
  const std::vector<Eigen::Vector2d> path = UPath(6.0);
  const TopologicalMap topo = Drive(with_door, path);
  const auto o = FindLoopOpportunity(topo, with_door, path.back(), options);
  ASSERT_TRUE(o.has_value());
  EXPECT_LT(o->grid_m, 6.0);
  EXPECT_GT(o->topo_m, 30.0);
  EXPECT_LT(o->entry_m.y(), 2.0);  // on the bottom leg
  EXPECT_NEAR(o->entry_m.x(), 3.75, 1e-9);
  // The wall: the same nodes are close in a straight line but ~45 m away on the grid too.
  EXPECT_FALSE(FindLoopOpportunity(Drive(without, path), without, path.back(), options));
  // Half-way along the top leg: nothing within 6 m that is far in the graph.
  const std::vector<Eigen::Vector2d> half = UPath(12.0);
  EXPECT_FALSE(FindLoopOpportunity(Drive(with_door, half), with_door, half.back(), options));
}

std::vector<core::Pose2> Cloud(double sx, double sy, double angle) {
  std::vector<core::Pose2> poses;
  const Eigen::Rotation2Dd r(angle);
  for (int i = -5; i <= 5; ++i) {
    for (int j = -2; j <= 2; ++j) {
      const Eigen::Vector2d p = r * Eigen::Vector2d(sx * i / 5.0, sy * j / 2.0) +
                                Eigen::Vector2d(10, -3);
      poses.emplace_back(p.x(), p.y(), 0.1 * i);
    }
  }
  return poses;
}

TEST(UncertaintyTest, TheAreaOfThePcaBoxOfTheWeightedCloud) {
  // An 11 × 5 grid of positions spanning 2 × 0.4 m: H = 0.8 m², whatever the box's orientation.
  const std::vector<double> equal(55, 0.0);
  EXPECT_NEAR(PoseCloudUncertainty(Cloud(1.0, 0.2, 0.0), equal), 0.8, 1e-9);
  EXPECT_NEAR(PoseCloudUncertainty(Cloud(1.0, 0.2, 0.7), equal), 0.8, 1e-9);  // the PCA box
  // Particles with negligible weight (< 0.01 / N) do not widen the box: keep the middle column.
  std::vector<double> log_w(55, -50.0);
  for (int j = 0; j < 5; ++j) log_w[size_t(5 * 5 + j)] = 0;  // i = 0: x = 0, y in ±0.2
  EXPECT_NEAR(PoseCloudUncertainty(Cloud(1.0, 0.2, 0.0), log_w), 0.4 * 1e-3, 1e-9);
  // A collapsed cloud: the 1 mm floor on both sides.
  EXPECT_NEAR(PoseCloudUncertainty(std::vector<core::Pose2>(4, core::Pose2(1, 2, 3)), {}), 1e-6,
              1e-12);
}

TEST(StopRuleTest, ThresholdAndEntryUncertaintyDecideDifferently) {
  // H(t) = 0.5 between H(t_e) = 0.8 and the threshold 0.1: the te rule stops (so the particles an
  // outer loop needs survive), the threshold rule keeps going round.
  EXPECT_FALSE(ContinueLoopClosing(LoopStopRule::kEntryUncertainty, 0.5, 0.8, 0.1));
  EXPECT_TRUE(ContinueLoopClosing(LoopStopRule::kThreshold, 0.5, 0.8, 0.1));
  // Above both: both go on; at or below the threshold: both stop.
  EXPECT_TRUE(ContinueLoopClosing(LoopStopRule::kEntryUncertainty, 0.9, 0.8, 0.1));
  EXPECT_FALSE(ContinueLoopClosing(LoopStopRule::kThreshold, 0.1, 0.8, 0.1));
  EXPECT_FALSE(ContinueLoopClosing(LoopStopRule::kEntryUncertainty, 0.05, 0.01, 0.1));
}

// The loop closer on the door hall: one particle drives the U with a growing cloud of 5 poses
// around it; at the U's end it starts a loop closing to the entry point; from there H falls.
void DriveCloser(ActiveLoopCloser* closer, const ExplorationGrid& grid,
                 const std::vector<Eigen::Vector2d>& path, double spread_per_step) {
  for (size_t i = 0; i < path.size(); ++i) {
    const double s = spread_per_step * double(i);
    std::vector<core::Pose2> poses;
    poses.emplace_back(path[i].x(), path[i].y(), 0);  // the leader, on the path
    for (int k = 1; k < 5; ++k) {
      poses.emplace_back(path[i].x() + s * std::cos(1.3 * k), path[i].y() + s * std::sin(1.3 * k),
                         0);
    }
    // Every particle's topological map sees the drawn grid; particle 0 leads.
    const auto see = SeeOn(grid);
    closer->OnFilterStep(poses, {0, -1, -1, -1, -1}, {},
                         [&see](int, const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
                           return see(a, b);
                         },
                         double(i));
  }
}

TEST(ActiveLoopCloserTest, ClosesTheLoopAndStopsByItsRule) {
  const ExplorationGrid grid = Hall(true);
  const std::vector<Eigen::Vector2d> path = UPath(6.0);
  for (LoopStopRule rule : {LoopStopRule::kEntryUncertainty, LoopStopRule::kThreshold}) {
    LoopClosingOptions options;
    options.stop = rule;
    options.threshold_m2 = 1e-4;
    options.uncertainty_window = 1;  // the paper's instantaneous H(t)
    ActiveLoopCloser closer(options);
    DriveCloser(&closer, grid, path, 0.002);
    // H grew along the U (spread 0.002 m per step): above the threshold at the end.
    ASSERT_GT(closer.uncertainty(), options.threshold_m2);
    EXPECT_GT(closer.maps()[0].nodes().size(), 10u);
    const auto first = closer.Decide(0, grid, path.back(), 100.0);
    ASSERT_TRUE(first.has_value()) << ToString(rule);
    EXPECT_TRUE(closer.closing());
    EXPECT_NEAR(first->x(), 3.75, 1e-9);
    EXPECT_LT(first->y(), 2.0);  // the entry point, through the door
    // At the entry point, with H(t) below H(t_e) but above the threshold: te stops, threshold
    // drives on to the next node of the loop.
    // (H(t_e) ≈ 0.007 m²: the spread 0.042 m when the robot left that node; now 4e-4 m².)
    std::vector<core::Pose2> mid;
    for (int k = 0; k < 5; ++k) {
      mid.emplace_back(first->x() + 0.01 * std::cos(1.3 * k), first->y() + 0.01 * std::sin(1.3 * k),
                       0);
    }
    closer.OnFilterStep(mid, {0, -1, -1, -1, -1}, {},
                        [](int, const Eigen::Vector2d&, const Eigen::Vector2d&) { return true; },
                        101.0);
    const auto next = closer.Decide(0, grid, *first, 101.0);
    if (rule == LoopStopRule::kEntryUncertainty) {
      EXPECT_FALSE(next.has_value());
      ASSERT_EQ(closer.records().size(), 1u);
      const LoopClosingRecord& r = closer.records()[0];
      EXPECT_EQ(r.reason, "uncertainty");
      EXPECT_LT(r.h_end, r.h_entry_last);
      EXPECT_GT(r.h_end, options.threshold_m2);
      EXPECT_GT(r.topo_m, 20.0);
      EXPECT_DOUBLE_EQ(r.start_s, 100.0);
      EXPECT_DOUBLE_EQ(r.entry_s, 101.0);
    } else {
      ASSERT_TRUE(next.has_value());
      EXPECT_GT((*next - *first).norm(), 2.0);  // on along the loop
      EXPECT_TRUE(closer.records().empty());
      // The run ends while it still follows the loop: the closing is reported all the same.
      closer.Finish(*first, 102.0);
      ASSERT_EQ(closer.records().size(), 1u);
      EXPECT_EQ(closer.records()[0].reason, "run_end");
      EXPECT_DOUBLE_EQ(closer.records()[0].end_s, 102.0);
      EXPECT_FALSE(closer.closing());
    }
  }
}

TEST(LineOfSightTest, OccupiedCellsOfAParticleMapBlockUnknownOnesDoNot) {
  core::TiledOccupancyGrid map;
  const Eigen::Array2i wall = map.CellOf({1.0, 0.0});
  for (int y = -20; y <= 20; ++y) map.Update(wall.x(), wall.y() + y, 3.0f);
  EXPECT_FALSE(LineOfSight(map, {0, 0}, {2, 0}));
  EXPECT_TRUE(LineOfSight(map, {0, 2}, {2, 2}));  // past the wall's end, through unknown
  EXPECT_TRUE(LineOfSight(map, {0, 0}, {0.9, 0}));
}

TEST(LoopClosingOptionsTest, BadValuesNameTheField) {
  LoopClosingOptions o;
  o.loop_topo_m = 5;
  EXPECT_NE(o.Validate().message().find("loop_topo_m"), std::string::npos);
  o = {};
  o.threshold_m2 = -1;
  EXPECT_NE(o.Validate().message().find("threshold_m2"), std::string::npos);
  EXPECT_TRUE(LoopClosingOptions().Validate().ok());
}

}  // namespace
}  // namespace adit::exploration
