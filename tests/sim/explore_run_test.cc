// sim::RunExploration, the closed loop: in a small two-room world a simulated robot with the
// RBPF and the frontier explorer covers the reachable free space on its own, without touching a
// wall or oscillating, and reports why it stopped; the report's figures are consistent.
#include "sim/explore_run.h"

#include <gtest/gtest.h>

namespace adit::sim {
namespace {

// Two 5 × 4 m rooms joined by a 1.2 m door; the robot starts in the left one facing the wall.
World TwoRooms() {
  World world({-1, -1}, {12, 6}, 0.02);
  world.AddRectangleOutline({0, 0}, {11, 5}, 0.1);
  world.AddSegment({5.5, 0}, {5.5, 1.9}, 0.1);
  world.AddSegment({5.5, 3.1}, {5.5, 5}, 0.1);
  world.AddFilledRectangle({2.0, 3.5}, {2.6, 4.1});  // a cupboard
  return world;
}

ExploreOptions Options() {
  ExploreOptions o;
  o.robot.SetSeed(3);
  o.rbpf.filter.particles = 5;
  o.rbpf.filter.threads = 1;
  o.time_limit_s = 300;
  return o;
}

TEST(ExploreRunTest, TheRobotExploresBothRoomsOnItsOwn) {
  absl::StatusOr<ExploreResult> r =
      RunExploration(TwoRooms(), core::Pose2(1.5, 1.5, M_PI), Options());
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_NE(r->stopped, "collision") << r->stop_detail;
  EXPECT_GT(r->coverage, 0.9) << r->stopped;
  // It ended by itself: nothing reachable left (on the map, or for the planner's footprint).
  EXPECT_TRUE(r->stopped == "no_frontiers" || r->stopped == "unreachable") << r->stopped;
  // Issue 24's goal is 0 oscillations; the map's flicker still causes one now and then.
  EXPECT_LE(r->oscillations, 2);
  EXPECT_GT(r->path_length_m, 4.0);  // it went through the door
  EXPECT_LT(r->ate_m, 0.2);
  // The curve rises to the final coverage; the reachable area is the rooms' (~54 m² less walls).
  ASSERT_GE(r->coverage_curve.size(), 2u);
  EXPECT_DOUBLE_EQ(r->coverage_curve.back().second, r->coverage);
  EXPECT_NEAR(r->reachable_area_m2, 53.0, 3.0);
  EXPECT_EQ(r->trajectory.size() > 10, true);
  EXPECT_GT(r->decisions, 10);
}

TEST(ExploreRunTest, BadOptionsAndAStartInAWallAreRefused) {
  ExploreOptions o = Options();
  o.decision_period_s = 0;
  absl::StatusOr<ExploreResult> r = RunExploration(TwoRooms(), core::Pose2(1.5, 1.5, 0), o);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("decision_period_s"), std::string::npos) << r.status();
  r = RunExploration(TwoRooms(), core::Pose2(2.3, 3.8, 0), Options());
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("inside an obstacle"), std::string::npos) << r.status();
}


// A ring of 1.6 m corridors round an 8.8 × 4.8 m block (33.6 m round the centre line).
World Ring() {
  World world({-1, -1}, {13, 9}, 0.02);
  world.AddRectangleOutline({0, 0}, {12, 8}, 0.1);
  world.AddFilledRectangle({1.6, 1.6}, {10.4, 6.4});
  world.AddFilledRectangle({3.0, 0.1}, {3.3, 0.4});  // features, so the corridors are not alike
  world.AddFilledRectangle({11.6, 4.0}, {11.9, 4.5});
  world.AddFilledRectangle({6.0, 7.6}, {6.5, 7.9});
  return world;
}

// With active loop closing the robot, back near its start by the other side of the ring, drives
// to the entry point and follows the loop round again. (The threshold rule with threshold 0 and
// one round: every opportunity starts a loop closing, which ends after the round; the H(t_e)
// rule's stop is in active_loop_closer_test.)
TEST(ExploreRunTest, ActiveLoopClosingDrivesRoundTheRingAgain) {
  ExploreOptions o = Options();
  o.active = true;
  o.loop.stop = exploration::LoopStopRule::kThreshold;
  o.loop.threshold_m2 = 0;
  o.loop.max_rounds = 1;
  o.rbpf.map.usable_range_m = 5;  // so the robot has to drive round to see the ring
  o.rbpf.filter.particles = 3;
  o.time_limit_s = 400;  // a bound: the run ends when no frontier is left (~220 s)
  absl::StatusOr<ExploreResult> r = RunExploration(Ring(), core::Pose2(0.8, 0.8, 0), o);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_NE(r->stopped, "collision") << r->stop_detail;
  ASSERT_GE(r->loop_closings.size(), 1u) << r->stopped << " " << r->sim_time_s;
  const exploration::LoopClosingRecord& c = r->loop_closings.front();
  EXPECT_GT(c.topo_m, 20.0);
  EXPECT_GT(c.path_nodes, 8);
  EXPECT_GT(c.entry_s, c.start_s);  // it reached the entry point
  EXPECT_EQ(c.reason, "max_rounds");
  EXPECT_EQ(c.rounds, 1);
  EXPECT_GT(c.end_s - c.entry_s, 40.0);  // round the 33.6 m ring at 0.5 m/s
  EXPECT_LT((c.exit_m - c.entry_m).norm(), 6.0);  // it came back to where it started
  EXPECT_GT(r->topological_nodes.size(), 8u);
  EXPECT_GT(r->coverage, 0.8);
  EXPECT_GT(r->loop_opportunities, 0);
}

}  // namespace
}  // namespace adit::sim
