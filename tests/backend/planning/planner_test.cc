#include "backend/planning/planner.h"

#include <chrono>
#include <cmath>
#include <random>

#include <gtest/gtest.h>

#include "planning_test_util.h"

namespace adit::backend::planning {
namespace {

using testing::Border;
using testing::Fill;
using testing::FreeGrid;

struct World {
  explicit World(const CostGrid& g, const FootprintOptions& fp = {}, const PlannerOptions& po = {})
      : grid(std::make_shared<CostGrid>(g)), cspace(fp, 64), planner(&cspace, po) {
    cspace.Update(grid, 1);
  }
  PlanResult Plan(double x, double y, double th, double gx, double gy,
                  std::optional<double> gth = std::nullopt) {
    auto r = planner.Plan({core::Pose2(x, y, th), Eigen::Vector2d(gx, gy), gth});
    EXPECT_TRUE(r.ok()) << r.status();
    return r.ok() ? *r : PlanResult{};
  }
  std::shared_ptr<CostGrid> grid;
  CSpace cspace;
  Planner planner;
};

// Every pose of the path and the motion between them fits the C-space.
void ExpectPathFree(World& w, const PlanResult& r) {
  for (const PathPose& p : r.path) {
    ASSERT_LT(w.cspace.CostAt(p.x_m, p.y_m, p.theta_rad), CSpace::kLethal) << p.x_m << "," << p.y_m;
  }
  EXPECT_GE(PathClearance(*w.grid, w.cspace.footprint(), r.path), 0.15);
}

CostGrid Maze() {
  CostGrid g = FreeGrid(6, 6);
  Border(&g);
  Fill(&g, 1.9, 0, 2.1, 4.4);   // wall from the bottom, opening at the top
  Fill(&g, 3.9, 1.6, 4.1, 6);   // wall from the top, opening at the bottom
  return g;
}

TEST(Planner, FindsAPathThroughAMazeKeepingClearance) {
  World w(Maze());
  const PlanResult r = w.Plan(1.0, 1.0, M_PI / 2, 5.0, 5.0);
  ASSERT_TRUE(r.found) << r.reason;
  ASSERT_GE(r.path.size(), 2u);
  EXPECT_NEAR(r.path.front().x_m, 1.0, 1e-9);
  EXPECT_LE(std::hypot(r.path.back().x_m - 5.0, r.path.back().y_m - 5.0), 0.2 + 1e-9);
  // The route has to go over the first wall and under the second.
  double max_y_at_first_wall = 0, min_y_at_second_wall = 6;
  for (const PathPose& p : r.path) {
    if (std::abs(p.x_m - 2.0) < 0.1) max_y_at_first_wall = std::max(max_y_at_first_wall, p.y_m);
    if (std::abs(p.x_m - 4.0) < 0.1) min_y_at_second_wall = std::min(min_y_at_second_wall, p.y_m);
  }
  EXPECT_GT(max_y_at_first_wall, 4.4);
  EXPECT_LT(min_y_at_second_wall, 1.6);
  ExpectPathFree(w, r);
  EXPECT_NEAR(r.length_m, PathLength(r.path), 1e-9);
  // Through the openings (1,1) -> (2,4.75) -> (4,1.25) -> (5,5) is 11.8 m; clearance adds some.
  EXPECT_LT(r.length_m, 1.2 * 11.8);
}

TEST(Planner, ClosedCorridorIsUnnavigableWithTheReason) {
  CostGrid g = FreeGrid(6, 2);
  Border(&g);
  Fill(&g, 0, 0, 6, 0.5);
  Fill(&g, 0, 1.5, 6, 2);
  Fill(&g, 2.9, 0, 3.1, 2);  // the corridor is closed
  World w(g);
  const PlanResult r = w.Plan(1.0, 1.0, 0.0, 5.0, 1.0);
  EXPECT_FALSE(r.found);
  EXPECT_NE(r.reason.find("unnavigable"), std::string::npos) << r.reason;
  EXPECT_NE(r.reason.find("no corridor wide enough"), std::string::npos) << r.reason;
  EXPECT_EQ(r.goal_radius_m, w.planner.options().max_goal_radius_m);  // it grew first
}

TEST(Planner, CeilingBeamMakesACorridorUnnavigableThatLooksFreeIn2D) {
  // A corridor 1.2 m wide, 6 m long: floor points, walls as tall columns of points, and a ceiling
  // beam 0.6 m above the floor across the middle (Groundhog Fig. 13).
  std::vector<Eigen::Vector3d> points;
  for (double y = 0.0125; y < 2; y += 0.025) {
    for (double x = 0.0125; x < 6; x += 0.025) {
      const bool wall = y < 0.4 || y > 1.6 || x < 0.1 || x > 5.9;
      points.emplace_back(x, y, 0.0);
      if (wall) points.emplace_back(x, y, 1.5);
      if (wall) points.emplace_back(x, y, 0.5);
      if (!wall) points.emplace_back(x, y, 2.5);                  // high ceiling: ignored
      if (!wall && std::abs(x - 3.0) < 0.1) points.emplace_back(x, y, 0.6);  // the beam
    }
  }
  auto terrain = TerrainFromPoints(points);
  ASSERT_TRUE(terrain.ok());
  World w(*terrain);
  const PlanResult r = w.Plan(1.0, 1.0, 0.0, 5.0, 1.0);
  EXPECT_FALSE(r.found);
  EXPECT_NE(r.reason.find("unnavigable"), std::string::npos) << r.reason;
  // Without the beam the same corridor is navigable.
  std::vector<Eigen::Vector3d> no_beam;
  for (const Eigen::Vector3d& p : points) {
    if (p.z() != 0.6) no_beam.push_back(p);
  }
  auto open = TerrainFromPoints(no_beam);
  ASSERT_TRUE(open.ok());
  World w2(*open);
  const PlanResult r2 = w2.Plan(1.0, 1.0, 0.0, 5.0, 1.0);
  EXPECT_TRUE(r2.found) << r2.reason;
}

TEST(Planner, GoalRegionGrowsWhenTheGoalIsInAnObstacle) {
  CostGrid g = FreeGrid(6, 6);
  Border(&g);
  Fill(&g, 2.5, 2.5, 3.5, 3.5);
  World w(g);
  const PlanResult r = w.Plan(1.0, 1.0, 0.0, 3.0, 3.0);
  ASSERT_TRUE(r.found) << r.reason;
  EXPECT_GT(r.goal_radius_m, w.planner.options().goal_radius_m);
  const double end = std::hypot(r.path.back().x_m - 3.0, r.path.back().y_m - 3.0);
  EXPECT_LE(end, r.goal_radius_m + 1e-9);
  EXPECT_GT(end, 0.5);
  ExpectPathFree(w, r);
}

// A corridor 0.8 m wide and closed ahead: too narrow to turn (the footprint's circle with
// clearance is 0.87 m), so the robot gets to a goal behind it by reversing.
CostGrid DeadEnd() {
  CostGrid g = FreeGrid(5, 2);
  Border(&g);
  Fill(&g, 0, 0, 5, 0.6);
  Fill(&g, 0, 1.4, 5, 2);
  Fill(&g, 4.0, 0, 5, 2);
  return g;
}

TEST(Planner, ReversesWhereTurningIsImpossible) {
  World w(DeadEnd());
  const PlanResult r = w.Plan(3.5, 1.0, 0.0, 0.8, 1.0);
  ASSERT_TRUE(r.found) << r.reason;
  int reverse = 0;
  for (const PathPose& p : r.path) reverse += p.reverse;
  EXPECT_GT(reverse, int(r.path.size()) / 2);
  for (const PathPose& p : r.path) EXPECT_LT(std::abs(std::remainder(p.theta_rad, M_PI)), 0.5);
  ExpectPathFree(w, r);

  PlannerOptions forward_only;
  forward_only.allow_reverse = false;
  World w2(DeadEnd(), {}, forward_only);
  const PlanResult r2 = w2.Plan(3.5, 1.0, 0.0, 0.8, 1.0);
  EXPECT_FALSE(r2.found);
  EXPECT_NE(r2.reason.find("too narrow to pass or to turn"), std::string::npos) << r2.reason;
}

TEST(Planner, StartInCollisionIsReported) {
  World w(Maze());
  const PlanResult r = w.Plan(2.0, 1.0, 0.0, 5.0, 5.0);
  EXPECT_FALSE(r.found);
  EXPECT_NE(r.reason.find("start pose"), std::string::npos) << r.reason;
}

TEST(Planner, ReplanToTheSameGoalFromThePathReusesIt) {
  World w(Maze());
  const PlanResult first = w.Plan(1.0, 1.0, M_PI / 2, 5.0, 5.0);
  ASSERT_TRUE(first.found);
  EXPECT_FALSE(first.reused);
  const PathPose& mid = first.path[first.path.size() / 2];
  const PlanResult again = w.Plan(mid.x_m, mid.y_m, mid.theta_rad, 5.0, 5.0);
  ASSERT_TRUE(again.found);
  EXPECT_TRUE(again.reused);
  EXPECT_LT(again.length_m, first.length_m);
  // A changed map (new version) searches again.
  w.cspace.Update(w.grid, 2);
  const PlanResult after_update = w.Plan(mid.x_m, mid.y_m, mid.theta_rad, 5.0, 5.0);
  ASSERT_TRUE(after_update.found);
  EXPECT_FALSE(after_update.reused);
}

// From beside the previous path (off it by 0.1 m) the search joins the path instead of searching
// to the goal: far fewer expansions, the same clearance, a cost within the weighted A* bound of
// a fresh search from there.
TEST(Planner, ReplanBesideThePathSplicesIntoItKeepingClearance) {
  World w(Maze());
  const PlanResult first = w.Plan(1.0, 1.0, M_PI / 2, 5.0, 5.0);
  ASSERT_TRUE(first.found);
  EXPECT_FALSE(first.spliced);
  int spliced = 0;
  for (size_t i = 5; i + 10 < first.path.size(); i += 7) {
    const PathPose& p = first.path[i];
    const double side = (i % 2 == 0) ? 0.1 : -0.1;
    const double x = p.x_m - side * std::sin(p.theta_rad), y = p.y_m + side * std::cos(p.theta_rad);
    if (w.cspace.CostAt(x, y, p.theta_rad) == CSpace::kLethal) continue;
    World fresh(Maze());
    const PlanResult alone = fresh.Plan(x, y, p.theta_rad, 5.0, 5.0);
    ASSERT_TRUE(alone.found);
    const PlanResult r = w.Plan(x, y, p.theta_rad, 5.0, 5.0);
    ASSERT_TRUE(r.found) << r.reason;
    ExpectPathFree(w, r);
    EXPECT_NEAR(r.path.front().x_m, x, 1e-9);
    EXPECT_LE(std::hypot(r.path.back().x_m - 5.0, r.path.back().y_m - 5.0), 0.2 + 1e-9);
    EXPECT_LE(r.cost, w.planner.options().heuristic_weight * alone.cost / 0.97 + 1e-6)
        << "pose " << i;
    EXPECT_NEAR(r.length_m, PathLength(r.path), 1e-9);
    if (r.spliced) {
      ++spliced;
      EXPECT_LT(r.expansions, alone.expansions) << "pose " << i;
    }
  }
  EXPECT_GE(spliced, 3);
}

// A start the previous path does not help (the far side of a wall) still finds its goal.
TEST(Planner, SplicingNeverLosesAReachableGoal) {
  World w(Maze());
  ASSERT_TRUE(w.Plan(1.0, 1.0, M_PI / 2, 5.0, 5.0).found);
  const PlanResult r = w.Plan(3.0, 1.0, 0.0, 5.0, 5.0);  // between the walls
  ASSERT_TRUE(r.found) << r.reason;
  ExpectPathFree(w, r);
  EXPECT_LE(std::hypot(r.path.back().x_m - 5.0, r.path.back().y_m - 5.0), 0.2 + 1e-9);
}

TEST(Planner, GoalHeadingIsHonoured) {
  CostGrid g = FreeGrid(6, 6);
  Border(&g);
  World w(g);
  const PlanResult r = w.Plan(1.0, 3.0, 0.0, 4.0, 3.0, M_PI / 2);
  ASSERT_TRUE(r.found) << r.reason;
  EXPECT_LE(std::abs(std::remainder(r.path.back().theta_rad - M_PI / 2, 2 * M_PI)),
            w.planner.options().goal_heading_tolerance_rad + 1e-9);
}

TEST(Planner, RejectsNonFiniteRequests) {
  World w(Maze());
  auto r = w.planner.Plan({core::Pose2(NAN, 1, 0), Eigen::Vector2d(5, 5), std::nullopt});
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(r.status().message().find("start"), std::string::npos);
  r = w.planner.Plan({core::Pose2(1, 1, 0), Eigen::Vector2d(5, INFINITY), std::nullopt});
  EXPECT_NE(r.status().message().find("goal"), std::string::npos);
}

TEST(GoAheadGoal, FollowsTheLineFitOfRecentPoses) {
  std::mt19937 rng(7);
  std::normal_distribution<double> noise(0, 0.03);
  const double heading = 0.5;
  std::vector<Eigen::Vector2d> poses;
  for (int i = 0; i < 20; ++i) {
    const double s = 0.1 * i;
    poses.emplace_back(2 + s * std::cos(heading) + noise(rng), 1 + s * std::sin(heading) + noise(rng));
  }
  auto goal = GoAheadGoal(poses, 3.0);
  ASSERT_TRUE(goal.ok());
  EXPECT_NEAR(goal->theta(), heading, 0.05);
  const Eigen::Vector2d expected(2 + 4.9 * std::cos(heading), 1 + 4.9 * std::sin(heading));
  EXPECT_LT((Eigen::Vector2d(goal->x(), goal->y()) - expected).norm(), 0.15);
  // Reversed order: the goal is the other way.
  std::reverse(poses.begin(), poses.end());
  auto back = GoAheadGoal(poses, 3.0);
  ASSERT_TRUE(back.ok());
  EXPECT_NEAR(std::abs(std::remainder(back->theta() - heading, 2 * M_PI)), M_PI, 0.05);
  EXPECT_FALSE(GoAheadGoal({{1, 1}, {1, 1}}, 3.0).ok());
}

// A long corridor too narrow to turn around in, for a robot that can neither reverse nor turn
// in place: a goal heading back the way it came is 2-D reachable but never reached, so the
// search would explore the whole corridor at every goal radius (seconds).
struct NoUTurn {
  NoUTurn(double max_plan_s)
      : world(Corridor(), FootprintOptions{}, Options(max_plan_s)) {}
  static CostGrid Corridor() {
    CostGrid g = FreeGrid(100, 2.4);
    Border(&g, 0.2);
    return g;
  }
  static PlannerOptions Options(double max_plan_s) {
    PlannerOptions o;
    o.allow_reverse = false;
    o.turn_in_place = false;
    o.max_expansions = 100'000'000;
    o.max_plan_s = max_plan_s;
    return o;
  }
  PlanRequest Request() const {
    return {core::Pose2(2.0, 1.2, 0.0), Eigen::Vector2d(60.0, 1.2), M_PI};
  }
  World world;
};

TEST(Planner, StopsAtItsTimeBudgetWithTheReason) {
  NoUTurn w(/*max_plan_s=*/0.2);
  const auto t0 = std::chrono::steady_clock::now();
  const absl::StatusOr<PlanResult> r = w.world.planner.Plan(w.Request());
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_FALSE(r->found);
  EXPECT_NE(r->reason.find("out of time"), std::string::npos) << r->reason;
  EXPECT_NE(r->reason.find("max_plan_s"), std::string::npos) << r->reason;
  EXPECT_LT(seconds, 0.2 + 0.3);
}

TEST(Planner, ACancelledPlanStopsWithinAFewPolls) {
  NoUTurn w(/*max_plan_s=*/600);
  int polls = 0;
  PlanControl control;
  control.cancelled = [&polls] { return ++polls > 3; };
  const auto t0 = std::chrono::steady_clock::now();
  const absl::StatusOr<PlanResult> r = w.world.planner.Plan(w.Request(), control);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_EQ(r.status().code(), absl::StatusCode::kCancelled) << r.status();
  EXPECT_NE(r.status().message().find("cancelled"), std::string::npos);
  EXPECT_EQ(polls, 4);  // stopped at the first poll that saw it
  EXPECT_LT(seconds, 0.5);
}

// A 6 x 3 m room; its bottom wall's top cell centres lie at y = 0.075 (cells up to y = 0.1).
CostGrid Room() {
  CostGrid g = FreeGrid(6, 3);
  Border(&g);
  return g;
}
constexpr double kWallTop = 0.075;  // the highest wall cell centre of the bottom wall

TEST(Planner, PlansFromAStartInsideTheClearanceMargin) {
  // Parallel to the wall, the footprint's side 0.08 m from it: clear of the wall, not of the
  // 0.15 m clearance (the "parked 0.3 m from a wall").
  const double y = kWallTop + 0.175 + 0.08;
  World w(Room());
  ASSERT_EQ(w.cspace.CostAt(1.0, y, 0.0), CSpace::kLethal);
  const PlanResult r = w.Plan(1.0, y, 0.0, 5.0, 2.0);
  ASSERT_TRUE(r.found) << r.reason;
  EXPECT_TRUE(r.start_in_margin);
  EXPECT_FALSE(r.goal_in_margin);
  EXPECT_EQ(r.escape_m, 0);
  EXPECT_NEAR(r.path.front().y_m, y, 1e-9);
  // It never touches the wall, and leaves the margin within margin_escape_m of the start.
  EXPECT_GE(PathClearance(*w.grid, w.cspace.footprint(), r.path), 0.025);
  for (const PathPose& p : r.path) {
    if (std::hypot(p.x_m - 1.0, p.y_m - y) > 0.5) {
      EXPECT_LT(w.cspace.CostAt(p.x_m, p.y_m, p.theta_rad), CSpace::kLethal) << p.x_m << "," << p.y_m;
    }
  }
  // The margin is a cost rising towards the wall.
  EXPECT_LT(w.cspace.MarginCost(1.0, y + 0.05, 0.0), w.cspace.MarginCost(1.0, y, 0.0));
  EXPECT_LT(w.cspace.MarginCost(1.0, y, 0.0), w.cspace.MarginCost(1.0, y - 0.05, 0.0));
  // Without the margin as a cost, the start is refused (the behaviour before).
  PlannerOptions strict;
  strict.margin_escape_m = 0;
  World w0(Room(), FootprintOptions{}, strict);
  const PlanResult r0 = w0.Plan(1.0, y, 0.0, 5.0, 2.0);
  EXPECT_FALSE(r0.found);
  EXPECT_NE(r0.reason.find("in collision"), std::string::npos) << r0.reason;
}

TEST(Planner, AStartOverlappingAWallEscapesStraightFirst) {
  // Facing away from the wall, its back 0.02 m into the wall's top cells.
  const double y = kWallTop + 0.225 - 0.02;
  World w(Room());
  ASSERT_TRUE(ContactAt(*w.grid, w.cspace.footprint(), 1.0, y, M_PI / 2).Overlaps(0.05));
  const PlanResult r = w.Plan(1.0, y, M_PI / 2, 5.0, 2.0);
  ASSERT_TRUE(r.found) << r.reason;
  EXPECT_GT(r.escape_m, 0);
  EXPECT_LE(r.escape_m, 0.05 + 1e-9);
  ASSERT_GE(r.path.size(), 3u);
  EXPECT_NEAR(r.path[1].y_m - r.path[0].y_m, r.escape_m, 1e-9);  // forward, along the heading
  EXPECT_FALSE(r.path[1].reverse);
  EXPECT_FALSE(ContactAt(*w.grid, w.cspace.footprint(), r.path[1].x_m, r.path[1].y_m,
                         r.path[1].theta_rad).Overlaps(0.05));
  EXPECT_NEAR(r.length_m, PathLength(r.path), 1e-9);
}

TEST(Planner, AnOverlappingStartWithNoStraightEscapeNamesTheCell) {
  // Parallel to the wall and into it: driving along the heading never clears it.
  const double y = kWallTop + 0.175 - 0.02;
  World w(Room());
  const PlanResult r = w.Plan(1.0, y, 0.0, 5.0, 2.0);
  EXPECT_FALSE(r.found);
  EXPECT_NE(r.reason.find("overlaps the occupied cell ("), std::string::npos) << r.reason;
  EXPECT_NE(r.reason.find("max_escape_m"), std::string::npos) << r.reason;
  // Facing away from the wall but deeper into it than max_escape_m.
  const PlanResult deep = w.Plan(1.0, kWallTop + 0.225 - 0.2, M_PI / 2, 5.0, 2.0);
  EXPECT_FALSE(deep.found);
  EXPECT_NE(deep.reason.find("overlaps the occupied cell ("), std::string::npos) << deep.reason;
}

TEST(Planner, ReachesAGoalInsideTheMarginOfANarrowDeadEnd) {
  // A dead-end corridor 0.5 m wide (the footprint is 0.35 m: 0.075 m each side, < clearance).
  CostGrid g = FreeGrid(6, 3);
  Border(&g);
  Fill(&g, 3.0, 0, 6, 1.25);
  Fill(&g, 3.0, 1.75, 6, 3);
  // The goal is 1 m into the corridor: the route may run inside the margin that far.
  PlannerOptions options;
  options.margin_escape_m = 1.5;
  World w(g, FootprintOptions{}, options);
  const PlanResult r = w.Plan(1.0, 1.5, 0.0, 4.0, 1.5, 0.0);
  ASSERT_TRUE(r.found) << r.reason;
  EXPECT_TRUE(r.goal_in_margin);
  EXPECT_LE(std::hypot(r.path.back().x_m - 4.0, r.path.back().y_m - 1.5), 0.2 + 1e-9);
  EXPECT_GE(PathClearance(*w.grid, w.cspace.footprint(), r.path), 0.025);
}

TEST(Planner, RefusesAnglesBeyondTheRange) {
  World w(Maze());
  absl::StatusOr<PlanResult> r =
      w.planner.Plan({core::Pose2(1.0, 1.0, 0.0), Eigen::Vector2d(5.0, 5.0), 1e300});
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(r.status().message().find("goal_theta"), std::string::npos) << r.status();
  PlannerOptions bad;
  bad.max_plan_s = 0;
  EXPECT_NE(bad.Validate().message().find("max_plan_s"), std::string::npos);
}

}  // namespace
}  // namespace adit::backend::planning
