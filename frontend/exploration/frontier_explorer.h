// The frontier explorer's decisions over time (docs/design.md "Exploration"): which frontier to
// drive to, when to change its mind, what to give up on and why, and when exploring is done.
// It answers the failure modes users report of open frontier explorers (explore_lite/m-explore):
// - hysteresis: the current goal is kept while its frontier exists (and for missing_grace
//   decisions after it vanished from the map, which flickers), unless another frontier's
//   utility beats it by switch_margin (relative) and switch_margin_m2 (absolute), so the robot does
//   not oscillate between two frontiers for a marginal gain;
// - a goal is blacklisted only with a reason: `unreachable` (the caller's planner found no route:
//   ReportUnreachable), `no_progress` (its path cost did not fall by progress_m in no_progress_s),
//   `reached` (the robot stood within goal_reached_m for reached_dwell_s, time to turn to the
//   goal's heading and look, and the frontier is still there: its unknown cannot be seen from
//   there, so the explorer moves on instead of hanging);
// - a blacklisted goal is tried again when the map around it has changed (the free and the occupied
//   area within ±sensor_range_m changed by retry_changed_m2 together; a `reached` goal only once
//   the robot is farther than sensor_range_m from it), and before declaring the run done every
//   `no_progress` goal is tried again up to max_retries times, so the run does not end with
//   reachable frontiers left;
// - done only when no frontier is left to try: stop reason `no_frontiers` (none reachable on the
//   map), or `unreachable` (frontiers with a grid path remain, but the planner could not route to
//   any of them);
// - ReturnHome: the next goals are the home position until it is reached, then the run stops
//   (`returned_home`).
// Thread-safety: one caller (the exploration loop).
#pragma once

#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "absl/status/status.h"
#include "frontend/exploration/exploration_grid.h"
#include "frontend/exploration/frontiers.h"

namespace adit::exploration {

struct ExplorerOptions {
  FrontierOptions frontiers;
  double switch_margin = 0.2;     // relative utility gain needed to switch goals, [0, 10]
  double switch_margin_m2 = 2.0;  // and absolute, [0, 1e4] m²
  double goal_reached_m = 0.5;    // the robot is at its goal, (0, 10] m
  double reached_dwell_s = 5.0;   // at its goal this long (to turn and look) before `reached`
  double no_progress_s = 30.0;    // path cost must fall by progress_m within this, (0, 1e5] s
  double progress_m = 0.5;        // (0, 100] m
  double same_goal_m = 1.0;       // frontiers' goals this close are the same goal, (0, 20] m
  double retry_changed_m2 = 1.0;  // newly known area around a blacklisted goal to retry it
  int max_retries = 2;            // of a `no_progress` goal before the run may end, [0, 100]
  int missing_grace = 2;  // decisions the current goal may be missing from the frontiers, [0, 100]
  absl::Status Validate() const;
};

enum class StopReason { kNone, kNoFrontiers, kUnreachable, kReturnedHome };
// "", "no_frontiers", "unreachable", "returned_home"
const char* ToString(StopReason reason);

struct BlacklistEntry {
  Eigen::Vector2d goal_m = Eigen::Vector2d::Zero();
  std::string reason;      // unreachable | no_progress | reached
  double time_s = 0;       // when it was blacklisted
  int64_t free_cells = 0;  // free and occupied cells around it then
  int64_t occupied_cells = 0;
  int retries = 0;     // times it was tried again
  bool active = true;  // false while it is being tried again
};

struct ExplorationGoal {
  Eigen::Vector2d position_m = Eigen::Vector2d::Zero();
  double heading_rad = 0;  // face the unknown on arrival (the frontier's facing)
  bool home = false;
  Frontier frontier;   // the frontier it leads to (not set for home)
  std::string reason;  // why this goal, e.g. "frontier: gain 12.3 m², path 8.1 m"
};

struct ExplorerDecision {
  std::optional<ExplorationGoal> goal;  // none: done (stop says why)
  StopReason stop = StopReason::kNone;
  bool switched = false;  // a new goal this call
  FrontierSearch search;  // this call's frontiers
};

class FrontierExplorer {
 public:
  explicit FrontierExplorer(const ExplorerOptions& options);

  ExplorerDecision Decide(const ExplorationGrid& grid, const Eigen::Vector2d& robot_m,
                          double time_s);
  // The planner found no route to the current goal: blacklist it (`unreachable`).
  void ReportUnreachable(const ExplorationGrid& grid, double time_s);
  void ReturnHome(const Eigen::Vector2d& home_m) { home_ = home_m; }
  // The robot came to the end of its route to the current goal without being within
  // goal_reached_m (the planner's goal region ends short of a goal in the clearance margin): it
  // counts as arrived, so after reached_dwell_s the goal is given up as `reached`, not after
  // no_progress_s as `no_progress`.
  void ReportArrived(double time_s) {
    if (current_ && !arrived_s_) arrived_s_ = time_s;
  }

  // Forget the current goal (its progress and arrival timers too): the next Decide chooses
  // afresh. For a caller that drove elsewhere meanwhile (an active loop closing).
  void ClearGoal() {
    current_.reset();
    arrived_s_.reset();
    missing_ = 0;
  }

  const std::vector<BlacklistEntry>& blacklist() const { return blacklist_; }
  const std::optional<ExplorationGoal>& current() const { return current_; }
  int goal_switches() const { return switches_; }

 private:
  void Blacklist(const ExplorationGrid& grid, const Eigen::Vector2d& goal_m, const char* reason,
                 double time_s);
  bool Blacklisted(const ExplorationGrid& grid, const Eigen::Vector2d& goal_m,
                   const Eigen::Vector2d& robot_m);
  // Free and occupied cells within ±sensor_range_m of p_m.
  std::pair<int64_t, int64_t> CellsAround(const ExplorationGrid& grid,
                                          const Eigen::Vector2d& p_m) const;
  ExplorerDecision Done(FrontierSearch search);

  ExplorerOptions options_;
  std::optional<ExplorationGoal> current_;
  std::optional<Eigen::Vector2d> home_;
  double best_cost_m_ = 0;           // the current goal's lowest path cost so far
  double progress_time_s_ = 0;       // when it last fell by progress_m
  std::optional<double> arrived_s_;  // when the robot came within goal_reached_m of it
  int missing_ = 0;  // decisions in a row without the current goal among the frontiers
  std::vector<BlacklistEntry> blacklist_;
  int switches_ = 0;
};

}  // namespace adit::exploration
