// The closed exploration loop in the simulator (issue 24, docs/design.md "Exploration"): map →
// decide → plan → drive → sense → map. A simulated robot (RobotSimulator: laser, odometry, the
// waypoint follower) maps with the RBPF (frontend/rbpf: every scan after linear_update_m /
// angular_update_rad of odometry, online); every decision_period_s the frontier explorer
// (frontend/exploration) decides on the best particle's map from the best particle's pose; a new
// goal is planned with the planner of PlanRoute (backend/planning: C-space of the footprint,
// hybrid A*, growing goal region) on the same map, and the path, expressed relative to the
// robot's own pose estimate, is handed to the follower (which drives on the truth: a robot
// follows its plan with its own localisation), with a safety stop 0.25 m short of obstacles
// (RobotSimulatorOptions::stop_distance_m; a stop makes the loop plan again). A planner refusal
// blacklists the goal
// (`unreachable`). The run ends when the explorer has nothing left (`no_frontiers`,
// `unreachable`), at time_limit_s (`time_limit`), or when the robot touches a wall
// (`collision`, an error of the loop, reported, not thrown).
// With `active` (seed 001's active loop closing, frontend/exploration/active_loop_closer.h) every
// particle keeps a topological map and every decision first asks the loop closer: while it
// closes a loop, the robot is planned to its waypoints (the entry point, then the loop's nodes)
// and the frontier explorer waits; when it stops, frontier exploration resumes with a new goal.
// Coverage: the share of the world's free cells reachable from the start (4-connected on the
// map's lattice) that the best particle's map knows as free, sampled every coverage_sample_s.
// Thread-safety: a blocking call; the progress callback runs on the calling thread.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "backend/planning/cspace.h"
#include "backend/planning/planner.h"
#include "core/occupancy_grid.h"
#include "core/pose2.h"
#include "frontend/exploration/active_loop_closer.h"
#include "frontend/exploration/frontier_explorer.h"
#include "frontend/rbpf/rbpf_options.h"
#include "sim/robot_simulator.h"
#include "sim/world.h"

namespace adit::sim {

struct ExploreOptions {
  RobotSimulatorOptions robot;
  frontend::RbpfOptions rbpf;  // motion input: the odometry (the loop is online)
  exploration::ExplorerOptions explorer;
  bool active = false;  // active loop closing (seed 001) on top of the frontier explorer
  exploration::LoopClosingOptions loop;
  backend::planning::FootprintOptions footprint;
  // Bounded by expansions (max_expansions) only, not by wall-clock time, so that a simulated
  // run with one seed gives the same result whatever the machine's load.
  backend::planning::PlannerOptions planner = [] {
    backend::planning::PlannerOptions p;
    p.max_plan_s = 3600;
    return p;
  }();
  int heading_bins = 32;
  double decision_period_s = 1.0;   // (0, 60] s of simulated time
  double replan_period_s = 5.0;     // the route to an unchanged goal is planned anew
  double time_limit_s = 1800.0;     // simulated seconds, (0, 1e6]
  double coverage_sample_s = 10.0;  // (0, 1e4]
  absl::Status Validate() const;
};

struct ExploreResult {
  std::string stopped;      // no_frontiers | unreachable | time_limit | collision
  std::string stop_detail;  // e.g. the collision's message
  double coverage = 0;
  std::vector<std::pair<double, double>> coverage_curve;  // (sim s, coverage)
  double path_length_m = 0;                               // true distance driven
  double sim_time_s = 0, wall_s = 0;
  int64_t decisions = 0, goals = 0, plans = 0, plans_failed = 0, goal_switches = 0;
  int64_t safety_stops = 0;       // control periods the base's safety stop cut
  int64_t retreats = 0;           // steps out of the clearance margin to plan
  std::string last_plan_failure;  // the planner's reason, the last time it failed
  int64_t oscillations = 0;       // a goal switched back to within 10 s
  std::vector<exploration::BlacklistEntry> blacklisted;
  std::vector<double> decision_seconds;      // wall time of each decision (frontiers + choice)
  double reachable_area_m2 = 0;              // of the world, from the start
  SimulationResult measurements;             // the log with its truth
  std::vector<core::TimedPose2> trajectory;  // the best particle's laser poses at the end
  core::OccupancyGrid map;                   // the best particle's map at the end
  double ate_m = 0;                          // RMSE against the truth, after rigid alignment
  int64_t resamplings = 0;
  // Seed 001 §V-C's figure: the mean over pairs of trajectory poses (up to 400 evenly spaced, all
  // pairs) of | |p_i − p_j| estimated − |p_i − p_j| true | (m); independent of the alignment.
  double relative_error_m = 0;
  std::vector<exploration::LoopClosingRecord> loop_closings;
  int64_t loop_opportunities = 0;  // decisions that found one (ActiveLoopCloser::opportunities)
  std::vector<std::pair<double, double>> uncertainty_curve;  // (sim s, H(t) m²) per coverage sample
  std::vector<Eigen::Vector2d> topological_nodes;             // the best particle's, at the end
};

// The mean relative-distance error above, of `estimate` against `truth` matched by timestamp
// (within 1 ms); 0 with fewer than 2 matches.
double RelativeDistanceError(const std::vector<core::TimedPose2>& estimate,
                             const std::vector<core::TimedPose2>& truth, size_t max_poses = 400);

// `progress(sim_s, coverage)` after every coverage sample.
absl::StatusOr<ExploreResult> RunExploration(
    const World& world, const core::Pose2& start, const ExploreOptions& options,
    const std::function<void(double, double)>& progress = {});

}  // namespace adit::sim
