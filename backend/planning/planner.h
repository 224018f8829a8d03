// Route planning in the C-space (Groundhog §6): hybrid A* over (x, y, θ) with forward and
// reverse arcs, a 2-D distance-field heuristic cached per goal, a goal region that grows when no
// path below the cost threshold reaches it, an explicit "unnavigable" answer with its reason,
// path smoothing that keeps the footprint clear, and the "go ahead" goal from recent poses.
//
// Search: states are continuous poses; the closed set is the lattice (state_cell_m cells × the
// C-space heading bins). A motion is an arc of step_m with a heading change of −m..m bins
// (m from min_turning_radius_m), driven forward or in reverse, and (turn_in_place) a turn in
// place by one bin; every motion is checked at
// half-cell intervals against the C-space (cost < cost_threshold). Cost of a motion: its length ×
// (1 + cost_weight × C-space cost), × reverse_factor in reverse, + switch_penalty_m at a cusp.
// Heuristic: Dijkstra from the goal region over the 2-D cells where some heading fits,
// 16-connected (neighbours and knight moves), edge length × (1 + cost_weight × the cell's lowest
// cost over headings), computed lazily (the search settles only the cells it asks for) and cached
// per (C-space version, goal, radius). A 16-connected distance exceeds the Euclidean one by at
// most 2.75 %, so the field scaled by 1/1.0275 is admissible (up to the cell size). The search is
// weighted A*: f = g + heuristic_weight × h, so the path cost is at most heuristic_weight × the
// optimum. Measured on intel (bench/plan_bench, 20 pairs): weight 1 expands ~10x more states
// (median 350 ms) for paths 0.3 % shorter than weight 1.1 (median ~37 ms).
// Goal region: the cells within goal_radius_m of the goal (and, with a goal heading, poses within
// goal_heading_tolerance_rad); when no path reaches it the radius grows by goal_growth up to
// max_goal_radius_m; then the answer is "unnavigable" with the reason.
// Starts and goals in the clearance margin: a start whose footprint clears the occupied cells
// but not by clearance_m (the C-space calls it lethal) is planned from: within margin_escape_m
// of it the search may enter such poses at their CSpace::MarginCost (rising towards the
// obstacle, heuristic: the straight distance), so the route leaves the margin the cheapest way;
// likewise within margin_escape_m of a goal with no pose outside the margin in its region (the
// distance field is then seeded around it). A start that overlaps an occupied cell first gets a
// straight escape (PlanResult::escape_m) or a reason naming the cell.
// Replanning to the same goal on an unchanged C-space from a pose on the previous path returns
// the rest of that path (checked again) without searching. From anywhere else the search may
// also end by joining the previous path (a splice): a state within step_m of a previous path
// pose, heading within one bin of it and the joining segment along the heading (within two
// bins, forward or reverse) and clear of the C-space threshold, becomes a terminal state of
// cost g + the join + the rest of the previous path's search cost; it wins when it is popped
// like any goal state, so a spliced path keeps the weighted A* bound (its cost is at most
// heuristic_weight × the optimum) and every path check; a goal reachable only otherwise is
// still found by the same search. The joint is smoothed with the new part of the path.
// Bounds: a Plan() stops after max_expansions expansions per goal radius or max_plan_s seconds in
// all (the search and the lazy distance field), whichever comes first, and when the caller's
// `cancelled` (PlanControl) turns true; both are polled every few hundred expansions and at each
// goal radius, so a stop is noticed within milliseconds. Out of time: not found, with a reason
// naming max_plan_s; cancelled: CANCELLED.
// Thread-safety: none; one Plan() at a time (the server holds a mutex around it).
#pragma once

#include <cstdint>
#include <cstddef>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "absl/status/statusor.h"
#include "backend/planning/cspace.h"
#include "core/pose2.h"

namespace adit::backend::planning {

// Largest |angle| a request may hold (rad): beyond it the angle modulo 2π means nothing.
inline constexpr double kMaxAngleRad = 1e6;

struct PlannerOptions {
  double step_m = 0.15;
  double state_cell_m = 0.1;            // closed-set lattice (rounded to whole grid cells)
  double min_turning_radius_m = 0.4;
  bool allow_reverse = true;
  // Skid-steer / differential drive: turning in place by one bin is a motion too (its footprint
  // checked at the new heading; the kernels cover each bin's whole width). False for car-like
  // robots (Groundhog), which must use arcs and reverse.
  bool turn_in_place = true;
  double rotate_cost_m = 0.05;          // cost of one bin turned in place (metres of driving)
  double reverse_factor = 1.5;
  double switch_penalty_m = 1.0;
  double cost_weight = 2.0;
  double cost_threshold = 1.0;          // C-space cost in [0, 1]; poses at or above are not entered
  double heuristic_weight = 1.1;       // weighted A* (1 = optimal search)
  double goal_radius_m = 0.2;
  double goal_heading_tolerance_rad = 0.25;
  double goal_growth = 2.0;
  double max_goal_radius_m = 2.0;
  int64_t max_expansions = 2'000'000;
  double max_plan_s = 3.0;  // time budget of one Plan() (s), in (0, 3600]
  int smoothing_iterations = 60;
  // A start or goal inside the clearance margin (the footprint clear of occupied cells, not of
  // clearance_m): the route may run inside the margin within this distance of it, at the
  // margin's cost (CSpace::MarginCost), [0, 5] m. 0: such starts are refused, and goals are
  // only reached from outside the margin.
  double margin_escape_m = 0.5;
  // A start whose footprint overlaps an occupied cell (not its centre) first drives straight,
  // forward or in reverse, at most this far to the nearest pose out of the overlap, [0, 1] m.
  double max_escape_m = 0.15;
  absl::Status Validate() const;
};

struct PathPose {
  double x_m = 0, y_m = 0, theta_rad = 0;
  bool reverse = false;  // the motion that reaches this pose is driven in reverse
};

struct PlanResult {
  bool found = false;
  std::string reason;              // why not, when !found
  std::vector<PathPose> path;      // start first
  double length_m = 0;
  double cost = 0;                 // the search's path cost (metres, weighted)
  double goal_radius_m = 0;        // the goal region that was reached
  int64_t expansions = 0;
  bool reused = false;             // the rest of the previous path, no search
  bool spliced = false;            // a search that joined the previous path
  bool start_in_margin = false;    // the route starts inside the clearance margin
  bool goal_in_margin = false;     // it ends inside it (no pose near the goal is outside it)
  double escape_m = 0;             // the straight escape of a start overlapping an occupied cell
  double seconds = 0;
};

struct PlanRequest {
  core::Pose2 start;
  Eigen::Vector2d goal_m = Eigen::Vector2d::Zero();
  std::optional<double> goal_theta_rad;
};

// How the caller stops a Plan(): `cancelled` (may be empty) is polled between expansions.
struct PlanControl {
  std::function<bool()> cancelled;
};

class Planner {
 public:
  // The C-space is borrowed; it may be Update()d between plans (the caches follow its version).
  Planner(CSpace* cspace, const PlannerOptions& options);

  // InvalidArgument for non-finite values; Cancelled when control.cancelled turned true;
  // otherwise a result (found, unnavigable, or out of time).
  absl::StatusOr<PlanResult> Plan(const PlanRequest& request, const PlanControl& control = {});

  const PlannerOptions& options() const { return options_; }
  // Bytes held between plans: the cached distance field and the previous path (not the C-space).
  int64_t CachedBytes() const;

 private:
  struct Field;
  class Stopper;  // one Plan()'s time budget and cancellation
  class Search;   // one Plan() that searches
  Field* FieldFor(const Eigen::Vector2d& goal_m, double radius_m, Stopper* stopper);
  bool SegmentFree(const PathPose& a, const PathPose& b);
  // Poses at and after movable_end stay where they are (as do the ends and cusps).
  void Smooth(std::vector<PathPose>* path, size_t movable_end = SIZE_MAX);
  std::optional<PlanResult> Reuse(const PlanRequest& request);
  // A start whose footprint overlaps an occupied cell: the nearest pose along its heading
  // (forward or in reverse, within margin_escape_m) where it does not, and the signed distance.
  std::optional<std::pair<core::Pose2, double>> Escape(const core::Pose2& start) const;

  CSpace* cspace_;
  PlannerOptions options_;
  std::shared_ptr<Field> field_;   // the last goal's distance field
  struct Previous {
    uint64_t version = 0;
    Eigen::Vector2d goal_m;
    std::optional<double> goal_theta_rad;
    PlanResult result;
    std::vector<double> g;  // the search's cost to reach each path pose (the last = result.cost)
  };
  std::optional<Previous> previous_;
};

// Path length (sum of the segment lengths).
double PathLength(const std::vector<PathPose>& path);

// Smallest distance (m) from the robot rectangle at any path pose (and at interpolated poses
// every half cell) to the centre of an occupied or unknown cell (cost >= 1) of `grid`.
double PathClearance(const CostGrid& grid, const FootprintOptions& footprint,
                     const std::vector<PathPose>& path);

// "Go ahead": the goal `distance_m` ahead along the direction of the recent positions (oldest
// first), from a total-least-squares line fit oriented by the motion (Groundhog §6). The heading
// of the result is that direction. InvalidArgument when fewer than 2 distinct positions.
absl::StatusOr<core::Pose2> GoAheadGoal(const std::vector<Eigen::Vector2d>& recent_positions_m,
                                        double distance_m);

}  // namespace adit::backend::planning
