#include "sim/explore_run.h"

#include <chrono>
#include <cmath>
#include <deque>
#include <memory>
#include <optional>

#include "absl/strings/str_cat.h"
#include "backend/planning/terrain.h"
#include "core/ate.h"
#include "frontend/exploration/exploration_grid.h"
#include "frontend/rbpf/rbpf_mapper.h"

namespace adit::sim {
namespace {

using exploration::CellState;
using exploration::ExplorationGrid;

// The world's free cells reachable from the start, on the lattice of the map (`resolution_m`):
// a cell is blocked when any world cell in it is occupied.
struct ReachableMask {
  core::GridGeometry geometry;
  std::vector<uint8_t> reachable;
  int64_t cells = 0;
};

ReachableMask ReachableFree(const World& world, const Eigen::Vector2d& start_m, double res) {
  ReachableMask m;
  m.geometry.resolution_m = res;
  m.geometry.origin_m = (world.min_m() / res).array().floor().matrix() * res;
  m.geometry.width = int(std::ceil((world.max_m().x() - m.geometry.origin_m.x()) / res));
  m.geometry.height = int(std::ceil((world.max_m().y() - m.geometry.origin_m.y()) / res));
  const int w = m.geometry.width, h = m.geometry.height;
  std::vector<uint8_t> blocked(size_t(w) * size_t(h), 0);
  const double step = world.resolution_m();
  const int sub = std::max(1, int(std::ceil(res / step)));
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      const Eigen::Vector2d corner = m.geometry.origin_m + res * Eigen::Vector2d(x, y);
      bool any = false;
      for (int j = 0; j < sub && !any; ++j) {
        for (int i = 0; i < sub && !any; ++i) {
          any = world.IsOccupied(corner + (res / sub) * Eigen::Vector2d(i + 0.5, j + 0.5));
        }
      }
      blocked[size_t(y) * size_t(w) + size_t(x)] = any;
    }
  }
  m.reachable.assign(blocked.size(), 0);
  const Eigen::Vector2d c = (start_m - m.geometry.origin_m) / res;
  std::deque<std::pair<int, int>> queue;
  auto push = [&](int x, int y) {
    if (x < 0 || y < 0 || x >= w || y >= h) return;
    const size_t i = size_t(y) * size_t(w) + size_t(x);
    if (blocked[i] || m.reachable[i]) return;
    m.reachable[i] = 1;
    ++m.cells;
    queue.emplace_back(x, y);
  };
  push(int(std::floor(c.x())), int(std::floor(c.y())));
  while (!queue.empty()) {
    const auto [x, y] = queue.front();
    queue.pop_front();
    push(x + 1, y), push(x - 1, y), push(x, y + 1), push(x, y - 1);
  }
  return m;
}

double Coverage(const ReachableMask& mask, const ExplorationGrid& grid) {
  if (mask.cells == 0) return 0;
  int64_t known_free = 0;
  for (int y = 0; y < mask.geometry.height; ++y) {
    for (int x = 0; x < mask.geometry.width; ++x) {
      if (!mask.reachable[size_t(y) * size_t(mask.geometry.width) + size_t(x)]) continue;
      const Eigen::Vector2d p =
          mask.geometry.origin_m + mask.geometry.resolution_m * Eigen::Vector2d(x + 0.5, y + 0.5);
      const Eigen::Array2i g = grid.CellOf(p);
      known_free += grid.At(g.x(), g.y()) == CellState::kFree;
    }
  }
  return double(known_free) / double(mask.cells);
}

// The robot's body stands on free space, whatever the laser (which does not see behind the
// robot) has seen: clear a disc of the footprint's circumscribed radius plus its clearance at
// each of `poses` in the planning cost grid, so the planner can start where the robot stands.
void ClearBody(const std::vector<core::Pose2>& poses, double radius_m,
               backend::planning::CostGrid* grid) {
  const double res = grid->geometry.resolution_m;
  const int r = int(std::ceil(radius_m / res));
  for (const core::Pose2& pose : poses) {
    const Eigen::Array2i c = grid->CellOf(pose.translation());
    for (int y = c.y() - r; y <= c.y() + r; ++y) {
      for (int x = c.x() - r; x <= c.x() + r; ++x) {
        if (!grid->Contains(x, y) || (x - c.x()) * (x - c.x()) + (y - c.y()) * (y - c.y()) > r * r)
          continue;
        const size_t i = grid->Index(x, y);
        if (grid->unknown[i]) grid->cost[i] = 0, grid->unknown[i] = 0;
      }
    }
  }
}

class ExploreLoop {
 public:
  ExploreLoop(const World& world, const ExploreOptions& options, RobotSimulator sim,
              const std::function<void(double, double)>& progress)
      : world_(world),
        options_(options),
        sim_(std::move(sim)),
        progress_(progress),
        mapper_(options.rbpf),
        explorer_(options.explorer),
        closer_(options.loop),
        cspace_(options.footprint, options.heading_bins),
        planner_(&cspace_, options.planner) {}

  absl::StatusOr<ExploreResult> Run(const core::Pose2& start);

 private:
  void ProcessNewScans(size_t first);
  core::Pose2 Estimate() const;
  void Decide();
  // Closing a loop: plan to the loop closer's waypoint. Returns false when it is not closing.
  bool DecideLoop(const core::OccupancyGrid& map, const ExplorationGrid& grid,
                  const core::Pose2& estimate, double now);
  void Plan(const core::OccupancyGrid& map, const ExplorationGrid& grid,
            const core::Pose2& estimate, const exploration::ExplorationGoal& goal,
            bool loop = false);
  bool Retreat(const ExplorationGrid& grid, const core::Pose2& estimate,
               const core::Pose2& truth_from_map);
  void CountOscillation(const Eigen::Vector2d& goal_m);
  absl::Status Finish();

  const World& world_;
  const ExploreOptions& options_;
  RobotSimulator sim_;
  std::function<void(double, double)> progress_;
  frontend::RbpfMapper mapper_;
  exploration::FrontierExplorer explorer_;
  exploration::ActiveLoopCloser closer_;
  backend::planning::CSpace cspace_;
  backend::planning::Planner planner_;
  ReachableMask mask_;
  ExploreResult result_;
  std::optional<core::Pose2> last_processed_odom_;
  double next_decision_s_ = 0, next_coverage_s_ = 0, last_plan_s_ = -1e9;
  uint64_t map_version_ = 0;
  std::vector<std::pair<double, Eigen::Vector2d>> abandoned_;  // (time, goal) of goals left
  std::optional<Eigen::Vector2d> goal_;
  int64_t safety_stops_seen_ = 0;
  bool planned_to_goal_ = false;  // the route is a plan to the current goal (not a retreat)
  std::optional<Eigen::Vector2d> loop_waypoint_;  // the loop closer's, while it closes a loop
  double uncertainty_ = 0;                        // H(t) after the last filter step
  int loop_retreats_ = 0;  // steps away after the planner refused the loop's current waypoint
};

void ExploreLoop::ProcessNewScans(size_t first) {
  const auto& scans = result_.measurements.scans;
  for (size_t i = first; i < scans.size(); ++i) {
    const core::LaserScan& scan = scans[i].scan;
    if (last_processed_odom_) {
      const core::Pose2 moved = last_processed_odom_->between(scan.odom_pose);
      if (moved.translation().norm() < options_.rbpf.processing.linear_update_m &&
          std::abs(moved.theta()) < options_.rbpf.processing.angular_update_rad) {
        continue;
      }
    }
    frontend::RbpfScan prepared = frontend::PrepareScan(scan, options_.rbpf);
    prepared.odom_pose = scan.odom_pose;
    const frontend::RbpfStep step = mapper_.Process(int64_t(i), prepared);
    last_processed_odom_ = scan.odom_pose;
    std::vector<core::Pose2> poses;
    std::vector<double> log_weights;
    for (const frontend::Particle& p : mapper_.particles()) {
      poses.push_back(p.pose);
      log_weights.push_back(p.log_weight);
    }
    if (options_.active) {
      const auto& particles = mapper_.particles();
      closer_.OnFilterStep(
          poses, log_weights, step.parents,
          [&particles](int k, const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
            return exploration::LineOfSight(particles[size_t(k)].map, a, b);
          },
          sim_.elapsed_s());
      uncertainty_ = closer_.uncertainty();
    } else {
      uncertainty_ = exploration::PoseCloudUncertainty(poses, log_weights);
    }
  }
}

// The robot's pose now, as it believes: the best particle at the last processed scan, moved by
// the odometry since.
core::Pose2 ExploreLoop::Estimate() const {
  const frontend::Particle& best = mapper_.particles()[size_t(mapper_.BestParticle())];
  return best.pose * last_processed_odom_->between(sim_.odometry());
}

void ExploreLoop::CountOscillation(const Eigen::Vector2d& goal_m) {
  const double now = sim_.elapsed_s();
  for (const auto& [t, g] : abandoned_) {
    if (now - t <= 10.0 && (g - goal_m).norm() <= options_.explorer.same_goal_m) {
      ++result_.oscillations;
      break;
    }
  }
  if (goal_) abandoned_.emplace_back(now, *goal_);
  goal_ = goal_m;
}

void ExploreLoop::Decide() {
  const auto t0 = std::chrono::steady_clock::now();
  const frontend::Particle& best = mapper_.particles()[size_t(mapper_.BestParticle())];
  const core::OccupancyGrid map = best.map.ToOccupancyGrid();
  const ExplorationGrid grid = ExplorationGrid::FromOccupancyGrid(map);
  const core::Pose2 estimate = Estimate();
  const double now = sim_.elapsed_s();
  if (now >= next_coverage_s_) {
    result_.coverage = Coverage(mask_, grid);
    result_.coverage_curve.emplace_back(now, result_.coverage);
    result_.uncertainty_curve.emplace_back(now, uncertainty_);
    if (progress_) progress_(now, result_.coverage);
    next_coverage_s_ = now + options_.coverage_sample_s;
  }
  if (options_.active && DecideLoop(map, grid, estimate, now)) return;
  const exploration::ExplorerDecision d = explorer_.Decide(grid, estimate.translation(), now);
  result_.decision_seconds.push_back(
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  ++result_.decisions;
  if (!d.goal) {
    result_.stopped = exploration::ToString(d.stop);
    return;
  }
  if (d.switched) {
    ++result_.goals;
    CountOscillation(d.goal->position_m);
  }
  if (!d.switched && planned_to_goal_ && sim_.route_done()) explorer_.ReportArrived(now);
  if (d.switched || now - last_plan_s_ >= options_.replan_period_s || sim_.route_done()) {
    Plan(map, grid, estimate, *d.goal);
  }
}

bool ExploreLoop::DecideLoop(const core::OccupancyGrid& map, const ExplorationGrid& grid,
                             const core::Pose2& estimate, double now) {
  const std::optional<Eigen::Vector2d> waypoint =
      closer_.Decide(mapper_.BestParticle(), grid, estimate.translation(), now);
  if (!waypoint) {
    if (loop_waypoint_) {
      // The loop closing ended: frontier exploration resumes, choosing a goal afresh.
      loop_waypoint_.reset();
      explorer_.ClearGoal();
      goal_.reset();
      last_plan_s_ = -1e9;
    }
    return false;
  }
  const bool changed = !loop_waypoint_ || (*loop_waypoint_ - *waypoint).norm() > 1e-9;
  loop_waypoint_ = waypoint;
  if (changed || now - last_plan_s_ >= options_.replan_period_s || sim_.route_done()) {
    exploration::ExplorationGoal goal;
    goal.position_m = *waypoint;
    goal.heading_rad = std::atan2(waypoint->y() - estimate.y(), waypoint->x() - estimate.x());
    Plan(map, grid, estimate, goal, /*loop=*/true);
  }
  return true;
}

void ExploreLoop::Plan(const core::OccupancyGrid& map, const ExplorationGrid& grid,
                       const core::Pose2& estimate, const exploration::ExplorationGoal& goal,
                       bool loop) {
  last_plan_s_ = sim_.elapsed_s();
  planned_to_goal_ = false;
  ++result_.plans;
  auto costs =
      std::make_shared<backend::planning::CostGrid>(backend::planning::CostFromOccupancy(map));
  // Where the robot is and was lately is free (its body was there), if the laser did not see it.
  std::vector<core::Pose2> body{estimate};
  const auto trajectory = mapper_.BestTrajectory();
  for (size_t i = trajectory.size() > 20 ? trajectory.size() - 20 : 0; i < trajectory.size(); ++i) {
    body.push_back(trajectory[i].second);
  }
  ClearBody(body, options_.footprint.circumscribed_radius_m() + options_.footprint.clearance_m,
            costs.get());
  cspace_.Update(std::move(costs), ++map_version_);
  backend::planning::PlanRequest request;
  request.start = estimate;
  request.goal_m = goal.position_m;
  absl::StatusOr<backend::planning::PlanResult> plan = planner_.Plan(request);
  const core::Pose2 truth_from_map = sim_.truth() * estimate.inverse();
  // The planner plans from inside its clearance margin (and escapes a start overlapping a
  // wall), but the simulated robot's safety stop would halt it there: step away first.
  const bool start_refused =
      plan.ok() && ((!plan->found && plan->reason.find("start pose") != std::string::npos) ||
                    (plan->found && (plan->start_in_margin || plan->escape_m != 0)));
  // Too close to a wall for the planner to start: step away and plan again, the goal stays.
  // On a loop closer's waypoint (the robot drove there before) any refusal gets two such steps.
  const bool failed = !plan.ok() || !plan->found;
  if ((start_refused || (loop && failed && loop_retreats_ < 2)) &&
      Retreat(grid, estimate, truth_from_map)) {
    loop_retreats_ += loop && !start_refused;
    return;
  }
  if (!plan.ok() || !plan->found) {
    ++result_.plans_failed;
    result_.last_plan_failure = plan.ok() ? plan->reason : std::string(plan.status().message());
    sim_.SetRoute({});
    if (loop) {
      loop_retreats_ = 0;
      closer_.ReportUnreachable(estimate.translation(), sim_.elapsed_s());
    } else {
      explorer_.ReportUnreachable(grid, sim_.elapsed_s());
    }
    return;
  }
  // The path in the map frame, driven from where the robot truly is: each pose relative to the
  // estimate, applied to the truth. Waypoints every ~0.5 m and the last.
  std::vector<Eigen::Vector2d> route;
  Eigen::Vector2d last = estimate.translation();
  for (size_t i = 1; i < plan->path.size(); ++i) {
    const Eigen::Vector2d p(plan->path[i].x_m, plan->path[i].y_m);
    if ((p - last).norm() < 0.5 && i + 1 < plan->path.size()) continue;
    route.push_back(truth_from_map * p);
    last = p;
  }
  planned_to_goal_ = !loop;
  loop_retreats_ = 0;
  if (loop) {
    sim_.SetRoute(std::move(route));  // drives on through the loop's nodes, no turn at each
    return;
  }
  // On arrival the robot turns to face the frontier's unknown (in the truth frame).
  sim_.SetRoute(std::move(route), goal.heading_rad + truth_from_map.theta());
}

// Steps 0.35 m away from what is near (the occupied cells within 0.6 m, weighted by 1/d²), so
// the planner can start; false when nothing is near.
bool ExploreLoop::Retreat(const ExplorationGrid& grid, const core::Pose2& estimate,
                          const core::Pose2& truth_from_map) {
  Eigen::Vector2d away = Eigen::Vector2d::Zero();
  const Eigen::Array2i c = grid.CellOf(estimate.translation());
  const int r = int(std::ceil(0.6 / grid.resolution_m()));
  for (int y = c.y() - r; y <= c.y() + r; ++y) {
    for (int x = c.x() - r; x <= c.x() + r; ++x) {
      if (grid.At(x, y) != CellState::kOccupied) continue;
      const Eigen::Vector2d d = estimate.translation() - grid.CellCenter(x, y);
      if (d.norm() > 0.6 || d.norm() < 1e-6) continue;
      away += d / d.squaredNorm();
    }
  }
  if (away.norm() <= 1e-9) return false;
  ++result_.retreats;
  sim_.SetRoute(std::vector<Eigen::Vector2d>{
      truth_from_map * (estimate.translation() + 0.35 * away.normalized())});
  last_plan_s_ = -1e9;
  return true;
}

absl::Status ExploreLoop::Finish() {
  result_.sim_time_s = sim_.elapsed_s();
  result_.path_length_m = result_.measurements.distance_m;
  result_.goal_switches = explorer_.goal_switches();
  result_.blacklisted = explorer_.blacklist();
  result_.resamplings = mapper_.resamplings();
  result_.safety_stops = sim_.safety_stops();
  const frontend::Particle& best = mapper_.particles()[size_t(mapper_.BestParticle())];
  result_.map = best.map.ToOccupancyGrid();
  const ExplorationGrid grid = ExplorationGrid::FromOccupancyGrid(result_.map);
  result_.coverage = Coverage(mask_, grid);
  result_.coverage_curve.emplace_back(result_.sim_time_s, result_.coverage);
  const auto& scans = result_.measurements.scans;
  for (const auto& [index, pose] : mapper_.BestTrajectory()) {
    const SimulatedScan& s = scans[size_t(index)];
    result_.trajectory.push_back({s.scan.time_s, pose * s.scan.base_from_laser});
  }
  absl::StatusOr<core::AteResult> ate =
      core::EvaluateAte(result_.trajectory, LaserTruth(result_.measurements));
  if (ate.ok()) result_.ate_m = ate->rmse_m;
  result_.relative_error_m =
      RelativeDistanceError(result_.trajectory, LaserTruth(result_.measurements));
  if (last_processed_odom_) closer_.Finish(Estimate().translation(), result_.sim_time_s);
  result_.loop_closings = closer_.records();
  result_.loop_opportunities = closer_.opportunities();
  if (options_.active && !closer_.maps().empty()) {
    for (const auto& n : closer_.maps()[size_t(mapper_.BestParticle())].nodes())
      result_.topological_nodes.push_back(n.position_m);
  }
  result_.uncertainty_curve.emplace_back(result_.sim_time_s, uncertainty_);
  return absl::OkStatus();
}

absl::StatusOr<ExploreResult> ExploreLoop::Run(const core::Pose2& start) {
  const auto wall0 = std::chrono::steady_clock::now();
  mask_ = ReachableFree(world_, start.translation(), options_.rbpf.map.resolution_m);
  result_.reachable_area_m2 = double(mask_.cells) * std::pow(options_.rbpf.map.resolution_m, 2);
  while (result_.stopped.empty()) {
    if (sim_.elapsed_s() >= options_.time_limit_s) {
      result_.stopped = "time_limit";
      break;
    }
    const size_t before = result_.measurements.scans.size();
    sim_.Measure(&result_.measurements);
    ProcessNewScans(before);
    if (sim_.safety_stops() > safety_stops_seen_) {
      // The base stopped short of an obstacle: the route leads into it (the map or the pose
      // estimate is off there). Plan again at the next decision, from where the robot stands.
      safety_stops_seen_ = sim_.safety_stops();
      sim_.SetRoute({});
      last_plan_s_ = -1e9;
    }
    if (!sim_.waiting() && last_processed_odom_ && sim_.elapsed_s() >= next_decision_s_) {
      Decide();
      next_decision_s_ = sim_.elapsed_s() + options_.decision_period_s;
      if (!result_.stopped.empty()) break;
    }
    if (absl::Status s = sim_.Move(&result_.measurements); !s.ok()) {
      result_.stopped = "collision";
      result_.stop_detail = std::string(s.message());
    }
  }
  if (absl::Status s = Finish(); !s.ok()) return s;
  result_.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
  return std::move(result_);
}

}  // namespace

double RelativeDistanceError(const std::vector<core::TimedPose2>& estimate,
                             const std::vector<core::TimedPose2>& truth, size_t max_poses) {
  std::vector<std::pair<Eigen::Vector2d, Eigen::Vector2d>> matched;  // (estimated, true)
  size_t j = 0;
  for (const core::TimedPose2& e : estimate) {
    while (j < truth.size() && truth[j].time_s < e.time_s - 1e-3) ++j;
    if (j < truth.size() && std::abs(truth[j].time_s - e.time_s) <= 1e-3)
      matched.emplace_back(e.pose.translation(), truth[j].pose.translation());
  }
  if (matched.size() < 2) return 0;
  std::vector<size_t> pick;
  const size_t n = std::min(max_poses, matched.size());
  for (size_t k = 0; k < n; ++k) pick.push_back(k * (matched.size() - 1) / std::max<size_t>(1, n - 1));
  double sum = 0;
  int64_t pairs = 0;
  for (size_t a = 0; a < pick.size(); ++a) {
    for (size_t b = a + 1; b < pick.size(); ++b) {
      const auto& [ea, ta] = matched[pick[a]];
      const auto& [eb, tb] = matched[pick[b]];
      sum += std::abs((ea - eb).norm() - (ta - tb).norm());
      ++pairs;
    }
  }
  return pairs > 0 ? sum / double(pairs) : 0;
}

absl::Status ExploreOptions::Validate() const {
  if (absl::Status s = robot.Validate(); !s.ok()) return s;
  if (absl::Status s = rbpf.Validate(); !s.ok()) return s;
  if (absl::Status s = explorer.Validate(); !s.ok()) return s;
  if (absl::Status s = loop.Validate(); !s.ok()) return s;
  if (absl::Status s = footprint.Validate(); !s.ok()) return s;
  if (absl::Status s = planner.Validate(); !s.ok()) return s;
  auto bad = [](const char* name, const char* range, double v) {
    return absl::InvalidArgumentError(absl::StrCat(name, ": must be in ", range, ", got ", v));
  };
  if (!(heading_bins >= 4 && heading_bins <= 256))
    return bad("heading_bins", "[4, 256]", heading_bins);
  if (!(decision_period_s > 0 && decision_period_s <= 60))
    return bad("decision_period_s", "(0, 60] s", decision_period_s);
  if (!(replan_period_s > 0 && replan_period_s <= 600))
    return bad("replan_period_s", "(0, 600] s", replan_period_s);
  if (!(time_limit_s > 0 && time_limit_s <= 1e6))
    return bad("time_limit_s", "(0, 1e6] s", time_limit_s);
  if (!(coverage_sample_s > 0 && coverage_sample_s <= 1e4))
    return bad("coverage_sample_s", "(0, 1e4] s", coverage_sample_s);
  return absl::OkStatus();
}

absl::StatusOr<ExploreResult> RunExploration(const World& world, const core::Pose2& start,
                                             const ExploreOptions& options,
                                             const std::function<void(double, double)>& progress) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  ExploreOptions run = options;
  if (run.robot.stop_distance_m == 0) run.robot.stop_distance_m = 0.25;
  run.robot.max_duration_s = std::max(run.robot.max_duration_s, run.time_limit_s);
  absl::StatusOr<RobotSimulator> sim = RobotSimulator::Create(&world, start, run.robot);
  if (!sim.ok()) return sim.status();
  ExploreLoop loop(world, run, std::move(*sim), progress);
  return loop.Run(start);
}

}  // namespace adit::sim
