// exploration::FrontierExplorer over a sequence of decisions on drawn grids, one test per failure
// mode that users report of open frontier explorers: oscillating between two frontiers
// (hysteresis), blacklisting without a reason and never retrying, "done" with reachable frontiers
// left, hanging at a reached goal whose frontier stays, and not returning home when asked.
#include "frontend/exploration/frontier_explorer.h"

#include <gtest/gtest.h>

#include "tests/frontend/exploration/grid_art.h"

namespace adit::exploration {
namespace {

using testing::Block;
using testing::Fill;
using testing::GridFromArt;

ExplorerOptions Options() {
  ExplorerOptions o;
  o.frontiers.robot_radius_m = 0.15;
  o.frontiers.goal_tolerance_m = 0.3;
  o.frontiers.sensor_range_m = 1.0;
  o.frontiers.min_cells = 3;
  o.no_progress_s = 10;
  return o;
}

// A corridor 1 m wide and 6 m long in solid rock (16 cells of it on every side, so the gain
// windows stay inside the raster), ending in small unknown pockets (2 × 10 cells) at both ends.
// Free x in [2.0, 8.0) m, y in [1.7, 2.7) m.
constexpr int kPad = 16;
constexpr double kMidY = 2.2;
std::vector<std::string> Corridor(bool right_open = true) {
  std::vector<std::string> art = Block(12 + 2 * kPad, 70 + 2 * kPad, '#');
  Fill(&art, kPad + 1, kPad + 10, kPad + 4, kPad + 63, '.');
  Fill(&art, kPad + 1, kPad + 10, kPad + 2, kPad + 3, '?');
  if (right_open) Fill(&art, kPad + 1, kPad + 10, kPad + 64, kPad + 65, '?');
  return art;
}

TEST(FrontierExplorerTest, KeepsItsGoalForAMarginalGainAndSwitchesForALargeOne) {
  ExplorerOptions o = Options();
  o.frontiers.sensor_range_m = 3.0;  // the hall's gain: what a laser at its entrance would see
  FrontierExplorer explorer(o);
  // The robot a little left of the middle: the left end is nearer and wins.
  ExplorerDecision d = explorer.Decide(GridFromArt(Corridor()), {4.9, kMidY}, 0);
  ASSERT_TRUE(d.goal);
  EXPECT_LT(d.goal->position_m.x(), 2.5);
  EXPECT_TRUE(d.switched);
  // Step right, past the middle: the right end is now marginally better; the goal stays.
  d = explorer.Decide(GridFromArt(Corridor()), {5.3, kMidY}, 1);
  ASSERT_TRUE(d.goal);
  EXPECT_LT(d.goal->position_m.x(), 2.5);
  EXPECT_FALSE(d.switched);
  // Open a big unknown hall at the right end: far more gain there; the explorer switches.
  std::vector<std::string> art = Corridor();
  Fill(&art, 0, int(art.size()) - 1, kPad + 64, int(art[0].size()) - 1, '?');
  d = explorer.Decide(GridFromArt(art), {5.3, kMidY}, 2);
  ASSERT_TRUE(d.goal);
  EXPECT_GT(d.goal->position_m.x(), 7.5);
  EXPECT_TRUE(d.switched);
  EXPECT_EQ(explorer.goal_switches(), 2);
}

TEST(FrontierExplorerTest, DrivingToAGoalDoesNotOscillate) {
  FrontierExplorer explorer(Options());
  int switches_back = 0;
  Eigen::Vector2d robot(5.05, kMidY);
  std::optional<Eigen::Vector2d> last;
  for (int step = 0; step < 40; ++step) {
    const ExplorerDecision d = explorer.Decide(GridFromArt(Corridor()), robot, step * 0.5);
    ASSERT_TRUE(d.goal);
    if (last && (d.goal->position_m - *last).norm() > 1.0) ++switches_back;
    last = d.goal->position_m;
    robot += 0.1 * (d.goal->position_m - robot).normalized();  // drive towards it
    if ((robot - d.goal->position_m).norm() < 0.6) break;
  }
  EXPECT_EQ(switches_back, 0);
}

TEST(FrontierExplorerTest, BlacklistsWithAReasonAndRetriesWhenTheMapAroundChanges) {
  ExplorerOptions o = Options();
  o.retry_changed_m2 = 0.1;
  FrontierExplorer explorer(o);
  ExplorationGrid grid = GridFromArt(Corridor());
  ExplorerDecision d = explorer.Decide(grid, {4.0, kMidY}, 0);
  ASSERT_TRUE(d.goal);
  const Eigen::Vector2d first = d.goal->position_m;
  explorer.ReportUnreachable(grid, 1);  // the planner could not route there
  ASSERT_EQ(explorer.blacklist().size(), 1u);
  EXPECT_EQ(explorer.blacklist().front().reason, "unreachable");
  d = explorer.Decide(grid, {4.0, kMidY}, 2);
  ASSERT_TRUE(d.goal);
  EXPECT_GT((d.goal->position_m - first).norm(), 3.0);  // the other end
  explorer.ReportUnreachable(grid, 3);
  // Both ends blacklisted by the planner: done, and the reason says so.
  d = explorer.Decide(grid, {4.0, kMidY}, 4);
  EXPECT_FALSE(d.goal);
  EXPECT_EQ(d.stop, StopReason::kUnreachable);
  // The left pocket becomes known, with new unknown just beyond it: the map around the first
  // goal changed, so it is tried again.
  std::vector<std::string> art = Corridor();
  Fill(&art, kPad + 1, kPad + 10, kPad + 2, kPad + 3, '.');
  Fill(&art, kPad + 1, kPad + 10, kPad, kPad + 1, '?');
  d = explorer.Decide(GridFromArt(art), {4.0, kMidY}, 5);
  ASSERT_TRUE(d.goal);
  EXPECT_LT(d.goal->position_m.x(), 2.0);
  EXPECT_EQ(explorer.blacklist().front().retries, 1);
}

TEST(FrontierExplorerTest, NoProgressIsRetriedBeforeTheRunEnds) {
  ExplorerOptions o = Options();
  o.max_retries = 1;
  FrontierExplorer explorer(o);
  // One frontier only: the left end (the right end closed).
  const ExplorationGrid grid = GridFromArt(Corridor(/*right_open=*/false));
  const Eigen::Vector2d stuck(6.0, kMidY);  // the robot never moves
  ASSERT_TRUE(explorer.Decide(grid, stuck, 0).goal);
  // After no_progress_s without progress: blacklisted (no_progress), released once (retry), then
  // blacklisted again and the run ends: never "done" while the retry was owed.
  int decisions_with_goal = 0;
  ExplorerDecision d;
  for (double t = 1; t < 100; t += 1) {
    d = explorer.Decide(grid, stuck, t);
    if (!d.goal) break;
    ++decisions_with_goal;
  }
  EXPECT_FALSE(d.goal);
  EXPECT_EQ(d.stop, StopReason::kNoFrontiers);
  ASSERT_EQ(explorer.blacklist().size(), 1u);
  EXPECT_EQ(explorer.blacklist().front().reason, "no_progress");
  EXPECT_EQ(explorer.blacklist().front().retries, 1);
  EXPECT_GT(decisions_with_goal, 15);  // about two no-progress periods of 10 s
}

TEST(FrontierExplorerTest, AReachedGoalWhoseFrontierStaysIsLeftNotHungOn) {
  FrontierExplorer explorer(Options());
  const ExplorationGrid grid = GridFromArt(Corridor(/*right_open=*/false));
  ExplorerDecision d = explorer.Decide(grid, {5.0, kMidY}, 0);
  ASSERT_TRUE(d.goal);
  const Eigen::Vector2d goal = d.goal->position_m;
  d = explorer.Decide(grid, goal, 1);  // standing on it; the map does not change
  EXPECT_TRUE(d.goal);                 // turning to look: not yet given up
  EXPECT_TRUE(explorer.blacklist().empty());
  d = explorer.Decide(grid, goal, 1 + Options().reached_dwell_s);
  EXPECT_FALSE(d.goal);
  ASSERT_EQ(explorer.blacklist().size(), 1u);
  EXPECT_EQ(explorer.blacklist().front().reason, "reached");
  EXPECT_EQ(d.stop, StopReason::kNoFrontiers);
  // While it stands there and turns, the map around the goal changes (here 2 m² of rock below it
  // becomes free): not a reason to send it back to the same spot (that was corridor_loop's hang,
  // the same goal re-chosen every 8 s for minutes).
  std::vector<std::string> art = Corridor(/*right_open=*/false);
  Fill(&art, kPad + 11, kPad + 15, kPad - 6, kPad + 14, '.');
  const ExplorationGrid changed = GridFromArt(art);
  d = explorer.Decide(changed, goal, 2 + Options().reached_dwell_s);
  EXPECT_FALSE(d.goal);
  // Once it has gone away (farther than the sensor range), the changed map makes it worth a retry.
  d = explorer.Decide(changed, goal + Eigen::Vector2d(2.0, 0), 3 + Options().reached_dwell_s);
  ASSERT_TRUE(d.goal);
  EXPECT_LT((d.goal->position_m - goal).norm(), 1.0);
  EXPECT_EQ(explorer.blacklist().front().retries, 1);
}

TEST(FrontierExplorerTest, ReturnsHomeWhenAskedAndStopsThere) {
  FrontierExplorer explorer(Options());
  const ExplorationGrid grid = GridFromArt(Corridor());
  ASSERT_TRUE(explorer.Decide(grid, {5.0, kMidY}, 0).goal);
  explorer.ReturnHome({7.0, kMidY});
  ExplorerDecision d = explorer.Decide(grid, {5.0, kMidY}, 1);
  ASSERT_TRUE(d.goal);
  EXPECT_TRUE(d.goal->home);
  EXPECT_NEAR(d.goal->position_m.x(), 7.0, 1e-12);
  d = explorer.Decide(grid, {6.8, kMidY}, 2);
  EXPECT_FALSE(d.goal);
  EXPECT_EQ(d.stop, StopReason::kReturnedHome);
  EXPECT_STREQ(ToString(d.stop), "returned_home");
}

TEST(FrontierExplorerTest, AClosedMapEndsWithNoFrontiers) {
  FrontierExplorer explorer(Options());
  std::vector<std::string> art = Block(12, 12, '#');
  Fill(&art, 1, 10, 1, 10, '.');
  const ExplorerDecision d = explorer.Decide(GridFromArt(art), {0.5, 0.5}, 0);
  EXPECT_FALSE(d.goal);
  EXPECT_EQ(d.stop, StopReason::kNoFrontiers);
}

}  // namespace
}  // namespace adit::exploration
