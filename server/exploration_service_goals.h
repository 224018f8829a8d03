// Goal assignment for a fleet (docs/design.md "Goal assignment for a fleet"): which frontier
// each robot of a connected component explores next, after Burgard, Moors, Stachniss and
// Schneider, "Coordinated multi-robot exploration" (T-RO 2005), with the route's C-space cost
// instead of a grid distance.
//
// A decision for robot r of component c (Rank, then Assign):
// - the frontiers' gain is discounted around the goals held by the other robots of c: a frontier
//   at distance d of such a goal keeps the fraction 1 − P(d) of its gain, P(d) = max(0, 1 −
//   d / discount_radius_m) (the chance that the other robot, at its goal, sees what this one
//   would see; over several goals the fractions multiply);
// - utility = discounted gain − beta_m2_per_m × path cost; Rank orders the frontiers r may take
//   (not blacklisted for r, not within same_goal_m of another robot's goal) by utility on the
//   grid path cost, and the caller replaces the cost of the best route_candidates by the
//   planner's C-space route cost before choosing (Rescore);
// - a robot that asks again keeps its goal (Keep) while a frontier is still within same_goal_m
//   of it, unless it was withdrawn: its component changed (a join: the goal was in the old map
//   frame) or another robot of c holds a goal within cover_m of it that was given earlier;
// - a goal the robot did not reach is blacklisted for that robot only (Blacklist);
// - a robot that has not asked for goal_lease_s loses its goal (Expire, at every decision), so
//   robots that lost their link keep their goal until then.
// Time is injected (seconds, monotonic): tests drive it without sleeping.
// Thread-safety: none; the service holds one mutex around a decision.
#pragma once

#include <cstdint>
#include <functional>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "absl/status/status.h"

namespace adit::server {

struct GoalAssignerOptions {
  double beta_m2_per_m = 1.0;      // m² of gain one metre of route cost is worth, [0, 1e3]
  double discount_radius_m = 4.0;  // P(d) reaches 0 here (the sensor's range), (0, 100] m
  double same_goal_m = 1.0;        // two frontier goals this close are one goal, (0, 20] m
  double cover_m = 2.0;            // another robot's goal this close withdraws one, [0, 100] m
  double goal_lease_s = 60.0;      // a goal is freed when its robot has not asked this long
  int route_candidates = 3;        // frontiers planned in the C-space per decision, [1, 50]
  absl::Status Validate() const;
};

// A frontier of a component's map as the assigner sees it.
struct GoalCandidate {
  uint64_t id = 0;
  Eigen::Vector2d goal_m = Eigen::Vector2d::Zero();
  double heading_rad = 0;
  double gain_m2 = 0;
  double path_cost_m = 0;  // grid path cost from the robot; replaced by the C-space route's
};

struct ScoredCandidate {
  GoalCandidate candidate;
  double discount = 1;  // the fraction of the gain kept, in [0, 1]
  double utility = 0;   // discount × gain − beta × path cost
};

struct HeldGoal {
  int32_t robot = -1;
  int32_t component = -1;  // when it was given (its map frame)
  GoalCandidate candidate;
  double utility = 0;
  double given_s = 0;      // when it was given
  double last_asked_s = 0; // the robot's last request
};

class GoalAssigner {
 public:
  GoalAssigner(const GoalAssignerOptions& options, std::function<double()> now_s);

  // Frees the goals of robots that have not asked for goal_lease_s; returns their robots.
  std::vector<int32_t> Expire();
  // Robot `robot` of component `component` asks: its lease is renewed. Returns why its held goal
  // is withdrawn ("" when it is not, or it holds none); a withdrawn goal is dropped.
  std::string Withdraw(int32_t robot, int32_t component);
  // The robot's held goal when a frontier of `candidates` is still within same_goal_m of it.
  std::optional<HeldGoal> Keep(int32_t robot, const std::vector<GoalCandidate>& candidates);
  // The frontiers the robot may take, best first (see the file comment).
  std::vector<ScoredCandidate> Rank(int32_t robot, int32_t component,
                                    const std::vector<GoalCandidate>& candidates) const;
  // The same score with a new path cost (the C-space route's).
  ScoredCandidate Rescore(const ScoredCandidate& scored, double path_cost) const;
  void Assign(int32_t robot, int32_t component, const ScoredCandidate& chosen);
  // The robot gave up on `goal_m` (not reached, or no route): never given to it again; a held
  // goal there is dropped.
  void Blacklist(int32_t robot, const Eigen::Vector2d& goal_m);
  void Release(int32_t robot) { held_.erase(robot); }

  const std::map<int32_t, HeldGoal>& held() const { return held_; }
  std::optional<HeldGoal> HeldBy(int32_t robot) const;
  const GoalAssignerOptions& options() const { return options_; }

 private:
  bool IsBlacklisted(int32_t robot, const Eigen::Vector2d& goal_m) const;

  GoalAssignerOptions options_;
  std::function<double()> now_s_;
  std::map<int32_t, HeldGoal> held_;  // by robot
  std::map<int32_t, std::vector<Eigen::Vector2d>> blacklist_;  // by robot
};

}  // namespace adit::server
