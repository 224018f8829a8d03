// GoalAssigner (server/exploration_service_goals.h) on frontiers found on hand-built grids:
// different robots get different frontiers, the discount around goals already given, the
// withdrawal after a join and of covered goals, blacklisting, and lease expiry on an injected
// clock.
#include "server/exploration_service_goals.h"

#include <gtest/gtest.h>

#include "frontend/exploration/exploration_grid.h"
#include "frontend/exploration/frontiers.h"

namespace adit::server {
namespace {

using exploration::CellState;
using exploration::ExplorationGrid;

// A 20 x 10 m room at 0.1 m, known and free, walled, with three openings into unknown space in
// its walls: west (x = 0, y 4..6), east (x = 20, y 4..6) and north-east (x 16..18, y = 10).
ExplorationGrid Room() {
  core::GridGeometry g;
  g.resolution_m = 0.1;
  g.width = 220;
  g.height = 120;
  g.origin_m = Eigen::Vector2d(-1, -1);
  std::vector<CellState> cells(size_t(g.width) * g.height, CellState::kUnknown);
  for (int iy = 0; iy < g.height; ++iy) {
    for (int ix = 0; ix < g.width; ++ix) {
      const double x = -1 + 0.1 * (ix + 0.5), y = -1 + 0.1 * (iy + 0.5);
      if (x < 0 || x > 20 || y < 0 || y > 10) continue;
      const bool wall = x < 0.1 || x > 19.9 || y < 0.1 || y > 9.9;
      const bool opening = (wall && (x < 0.1 || x > 19.9) && y > 4 && y < 6) ||
                           (wall && y > 9.9 && x > 16 && x < 18);
      cells[size_t(iy) * g.width + ix] =
          wall && !opening ? CellState::kOccupied : CellState::kFree;
    }
  }
  return ExplorationGrid(g, std::move(cells));
}

std::vector<GoalCandidate> CandidatesFrom(const ExplorationGrid& grid, const Eigen::Vector2d& robot) {
  const exploration::FrontierSearch search = FindFrontiers(grid, robot, {});
  std::vector<GoalCandidate> out;
  uint64_t id = 1;
  for (const exploration::Frontier& f : search.frontiers) {
    if (f.reachable) out.push_back({id++, f.goal_m, f.facing_rad, f.gain_m2, f.path_cost_m});
  }
  return out;
}

struct Fixture {
  explicit Fixture(GoalAssignerOptions options = {})
      : assigner(options, [this] { return now_s; }) {}
  // The robot asks: its best frontier is assigned (the caller's C-space rescoring left out).
  std::optional<ScoredCandidate> Ask(int32_t robot, int32_t component,
                                     const std::vector<GoalCandidate>& candidates) {
    assigner.Withdraw(robot, component);
    if (std::optional<HeldGoal> kept = assigner.Keep(robot, candidates)) {
      return ScoredCandidate{kept->candidate, 1, kept->utility};
    }
    const std::vector<ScoredCandidate> ranked = assigner.Rank(robot, component, candidates);
    if (ranked.empty()) return std::nullopt;
    assigner.Assign(robot, component, ranked.front());
    return ranked.front();
  }
  double now_s = 0;
  GoalAssigner assigner;
};

TEST(GoalAssigner, TwoRobotsOfOneComponentGetDifferentFrontiers) {
  const ExplorationGrid room = Room();
  const Eigen::Vector2d robot(10, 5);  // both in the middle of the room
  const std::vector<GoalCandidate> candidates = CandidatesFrom(room, robot);
  ASSERT_EQ(candidates.size(), 3u);
  Fixture f;
  const auto a = f.Ask(0, 0, candidates);
  const auto b = f.Ask(1, 0, candidates);
  ASSERT_TRUE(a && b);
  EXPECT_GT((a->candidate.goal_m - b->candidate.goal_m).norm(), 5.0);
  // Without coordination both would take the same (the best) frontier.
  EXPECT_EQ(a->candidate.id, candidates.front().id);
  // A third robot takes the third frontier, a fourth finds none left.
  const auto c = f.Ask(2, 0, candidates);
  ASSERT_TRUE(c);
  EXPECT_NE(c->candidate.id, a->candidate.id);
  EXPECT_NE(c->candidate.id, b->candidate.id);
  EXPECT_FALSE(f.Ask(3, 0, candidates));
  // Robots of another component (another map frame) do not see these goals.
  const auto other = f.Ask(4, 4, candidates);
  ASSERT_TRUE(other);
  EXPECT_EQ(other->candidate.id, a->candidate.id);
}

TEST(GoalAssigner, DiscountsTheGainAroundGoalsAlreadyGiven) {
  GoalAssignerOptions options;
  options.discount_radius_m = 6.0;
  options.beta_m2_per_m = 0;
  Fixture f(options);
  const std::vector<GoalCandidate> candidates = {
      {1, {0, 0}, 0, 10, 1}, {2, {3, 0}, 0, 9, 1}, {3, {20, 0}, 0, 8, 1}};
  f.assigner.Assign(0, 0, {candidates[0], 1, 10});
  const std::vector<ScoredCandidate> ranked = f.assigner.Rank(1, 0, candidates);
  ASSERT_EQ(ranked.size(), 2u);  // the held goal itself is not offered
  // 3 m from the held goal: P = 1 − 3/6, half the gain kept; 20 m away: all of it.
  EXPECT_EQ(ranked[0].candidate.id, 3u);
  EXPECT_DOUBLE_EQ(ranked[0].discount, 1.0);
  EXPECT_EQ(ranked[1].candidate.id, 2u);
  EXPECT_DOUBLE_EQ(ranked[1].discount, 0.5);
  EXPECT_DOUBLE_EQ(ranked[1].utility, 4.5);
  // The route cost counts: beta × cost comes off the utility.
  EXPECT_DOUBLE_EQ(f.assigner.Rescore(ranked[1], 2.0).utility, 4.5);
  GoalAssignerOptions costly = options;
  costly.beta_m2_per_m = 2.0;
  Fixture g(costly);
  EXPECT_DOUBLE_EQ(g.assigner.Rescore(ranked[1], 2.0).utility, 0.5);
}

TEST(GoalAssigner, AJoinWithdrawsTheGoalsOfTheJoinedRobotAndCoveredOnes) {
  Fixture f;
  const std::vector<GoalCandidate> candidates = {{1, {0, 0}, 0, 10, 1}, {2, {1.5, 0}, 0, 9, 1}};
  // Apart, each robot's best is frontier 1 of its own map.
  ASSERT_EQ(f.Ask(0, 0, candidates)->candidate.id, 1u);
  f.now_s = 1;
  ASSERT_EQ(f.Ask(1, 1, candidates)->candidate.id, 1u);
  // Robot 1 joins component 0: its goal was in its old frame, withdrawn at its next request,
  // and the goal it gets on the joint map is not robot 0's.
  f.now_s = 2;
  const std::string why = f.assigner.Withdraw(1, 0);
  EXPECT_NE(why.find("component changed from 1 to 0"), std::string::npos) << why;
  EXPECT_FALSE(f.assigner.HeldBy(1));
  const auto b = f.Ask(1, 0, candidates);
  ASSERT_TRUE(b);
  EXPECT_EQ(b->candidate.id, 2u);
  // Robot 0 keeps its goal (given earlier); a goal within cover_m of an earlier one is
  // withdrawn: give robot 2 one 1 m from robot 0's, as if it had been given before the join.
  EXPECT_EQ(f.assigner.Withdraw(0, 0), "");
  f.assigner.Assign(2, 0, {{7, {1.0, 0.5}, 0, 5, 1}, 1, 4});
  const std::string covered = f.assigner.Withdraw(2, 0);
  EXPECT_NE(covered.find("robot 0's goal"), std::string::npos) << covered;
}

TEST(GoalAssigner, ANotReachedGoalIsNeverGivenToThatRobotAgain) {
  Fixture f;
  const std::vector<GoalCandidate> candidates = {{1, {0, 0}, 0, 10, 1}, {2, {10, 0}, 0, 5, 1}};
  ASSERT_EQ(f.Ask(0, 0, candidates)->candidate.id, 1u);
  f.assigner.Blacklist(0, {0.2, 0});  // within same_goal_m of the goal: the same goal
  EXPECT_FALSE(f.assigner.HeldBy(0));
  EXPECT_EQ(f.Ask(0, 0, candidates)->candidate.id, 2u);
  // Another robot may still take it.
  EXPECT_EQ(f.Ask(1, 0, candidates)->candidate.id, 1u);
}

TEST(GoalAssigner, GoalsOfRobotsThatStopAskingAreFreedAfterTheLease) {
  GoalAssignerOptions options;
  options.goal_lease_s = 30;
  Fixture f(options);
  const std::vector<GoalCandidate> candidates = {{1, {0, 0}, 0, 10, 1}, {2, {10, 0}, 0, 5, 1}};
  ASSERT_EQ(f.Ask(0, 0, candidates)->candidate.id, 1u);
  // Robot 0 loses its link: its goal stays held through the lease...
  f.now_s = 30;
  EXPECT_TRUE(f.assigner.Expire().empty());
  EXPECT_EQ(f.Ask(1, 0, candidates)->candidate.id, 2u);
  // ... and is freed after it; robot 1 keeps asking (its lease renewed) and keeps its goal.
  f.now_s = 45;
  f.Ask(1, 0, candidates);
  f.now_s = 30.5 + 30;
  EXPECT_EQ(f.assigner.Expire(), std::vector<int32_t>{0});
  EXPECT_FALSE(f.assigner.HeldBy(0));
  EXPECT_TRUE(f.assigner.HeldBy(1));
  EXPECT_EQ(f.Ask(2, 0, candidates)->candidate.id, 1u);
}

TEST(GoalAssigner, OptionsNameTheBadField) {
  GoalAssignerOptions bad;
  bad.goal_lease_s = 0;
  EXPECT_NE(bad.Validate().message().find("goal_lease_s"), std::string::npos);
  bad = {};
  bad.discount_radius_m = -1;
  EXPECT_NE(bad.Validate().message().find("discount_radius_m"), std::string::npos);
}

}  // namespace
}  // namespace adit::server
