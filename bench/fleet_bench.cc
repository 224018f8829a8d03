// fleet_bench: the server's goal decision (ExplorationServiceImpl::Decide, issue 25) for a fleet
// of one component on a large map, without gRPC.
//   build/bin/fleet_bench [--robots 5] [--size-m 100] [--rounds 8] [--seed 1] [--out FILE.json]
// The world: size × size m, walled, a room-and-pillar layout (3 m pillars on a 10 m lattice,
// seeded jitter), known where y < 0.4 × size or x < 0.2 × size (an L of explored roadways whose
// edge into the unknown is cut by the pillars into many frontiers), the rest unknown. Robot 0
// holds that map as one submap (0.1 m cells); robots 1..K-1 a 5 m crop around their seeded
// start, all of one component (a hand-built MapSnapshot). Routes: a C-space Planner on the
// component map at 0.05 m (as PlanRoute plans), kept across decisions (one map version).
// Each round every robot asks NextGoal from where it stands, then moves 4 m along its route;
// every third round each robot reports goal_not_reached (a fresh assignment). Reported: the
// decision time (median / p95 / max) in all, first decisions (the frontier map and the C-space
// tiles built cold), fresh assignments and kept goals; how many distinct frontiers the robots
// hold at once; prints one JSON object (and writes it to --out).
#include <array>
#include <chrono>
#include <cmath>
#include <fstream>
#include <iostream>
#include <map>
#include <random>
#include <set>
#include <vector>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "backend/global_map.h"
#include "backend/planning/planner.h"
#include "backend/types/map_snapshot.h"
#include "bench/stats.h"
#include "server/exploration_service.h"

namespace {

namespace planning = adit::backend::planning;
using adit::bench::Percentile;

constexpr uint8_t kFree = 20, kOccupied = 250, kUnknown = 0;

// The world's cell bytes at 0.1 m (OccupancyGrid::ToBytes encoding), row-major from (0, 0).
std::vector<uint8_t> World(int n, double size_m, uint64_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> jitter(-0.5, 0.5);
  std::vector<std::array<double, 4>> pillars;  // x0, y0, x1, y1
  for (double cx = 10; cx < size_m - 5; cx += 10) {
    for (double cy = 10; cy < size_m - 5; cy += 10) {
      pillars.push_back({cx - 1.5 + jitter(rng), cy - 1.5 + jitter(rng), cx + 1.5 + jitter(rng),
                         cy + 1.5 + jitter(rng)});
    }
  }
  std::vector<uint8_t> cells(size_t(n) * n, kUnknown);
  for (int iy = 0; iy < n; ++iy) {
    for (int ix = 0; ix < n; ++ix) {
      const double x = 0.1 * (ix + 0.5), y = 0.1 * (iy + 0.5);
      if (!(y < 0.4 * size_m || x < 0.2 * size_m)) continue;  // unexplored
      bool occupied = x < 0.3 || y < 0.3 || x > size_m - 0.3 || y > size_m - 0.3;
      for (const auto& p : pillars) occupied |= x >= p[0] && x <= p[2] && y >= p[1] && y <= p[3];
      cells[size_t(iy) * n + ix] = occupied ? kOccupied : kFree;
    }
  }
  return cells;
}

std::shared_ptr<adit::core::Submap> SubmapOf(int32_t robot, const std::vector<uint8_t>& world,
                                             int n, int x0, int y0, int w, int h) {
  auto submap = std::make_shared<adit::core::Submap>();
  submap->id = adit::core::SubmapId{robot, 0};
  submap->grid_geometry.resolution_m = 0.1;
  submap->grid_geometry.origin_m = Eigen::Vector2d(0.1 * x0, 0.1 * y0);
  submap->grid_geometry.width = w;
  submap->grid_geometry.height = h;
  std::vector<uint8_t> cells(size_t(w) * h);
  for (int iy = 0; iy < h; ++iy) {
    for (int ix = 0; ix < w; ++ix) cells[size_t(iy) * w + ix] = world[size_t(iy + y0) * n + ix + x0];
  }
  submap->grid_cells = adit::core::GridCells(std::move(cells));
  submap->scan_poses.push_back({0.0, adit::core::Pose2(0.1 * (x0 + w / 2), 0.1 * (y0 + h / 2), 0)});
  return submap;
}

// PlanRoute's answer from a local planner on the component map (no server, one map version).
class LocalRoutes {
 public:
  explicit LocalRoutes(const adit::core::OccupancyGrid& map)
      : cspace_(planning::FootprintOptions{}, 64), planner_(&cspace_, planning::PlannerOptions{}) {
    cspace_.Update(std::make_shared<planning::CostGrid>(planning::CostFromOccupancy(map)), 1);
  }
  absl::StatusOr<adit::v1::PlanRouteResponse> Route(const adit::v1::PlanRouteRequest& request) {
    const planning::PlanRequest plan{
        adit::core::Pose2(request.start().x_m(), request.start().y_m(), request.start().theta_rad()),
        Eigen::Vector2d(request.goal_x_m(), request.goal_y_m()), std::nullopt};
    absl::StatusOr<planning::PlanResult> result = planner_.Plan(plan);
    if (!result.ok()) return result.status();
    adit::v1::PlanRouteResponse response;
    response.set_found(result->found);
    response.set_reason(result->reason);
    for (const planning::PathPose& p : result->path) {
      adit::v1::Pose2* pose = response.add_path();
      pose->set_x_m(p.x_m);
      pose->set_y_m(p.y_m);
      pose->set_theta_rad(p.theta_rad);
    }
    response.set_length_m(result->length_m);
    response.set_cost(result->cost);
    return response;
  }
  double cspace_build_s() const { return cspace_.build_seconds(); }

 private:
  planning::CSpace cspace_;
  planning::Planner planner_;
};

// The pose `distance_m` along the route (its end when shorter).
adit::v1::Pose2 Along(const adit::v1::NextGoalResponse& r, double distance_m) {
  double left = distance_m;
  for (int i = 1; i < r.route_size(); ++i) {
    const double step = std::hypot(r.route(i).x_m() - r.route(i - 1).x_m(),
                                   r.route(i).y_m() - r.route(i - 1).y_m());
    if (step >= left) return r.route(i);
    left -= step;
  }
  return r.route(r.route_size() - 1);
}

nlohmann::json Summary(const std::vector<double>& ms) {
  return {{"n", ms.size()}, {"median", Percentile(ms, 0.5)}, {"p95", Percentile(ms, 0.95)},
          {"max", Percentile(ms, 1.0)}};
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"Goal decision time of the server's exploration service for a fleet"};
  int robots = 5, rounds = 8, seed = 1;
  double size_m = 100;
  adit::server::ExplorationServiceOptions options;
  app.add_option("--resolution-m", options.resolution_m, "of the frontiers' map")->capture_default_str();
  app.add_option("--route-candidates", options.assign.route_candidates,
                 "frontiers planned in the C-space per decision")->capture_default_str();
  std::string out_path;
  app.add_option("--robots", robots, "robots of the component")->capture_default_str()->check(CLI::Range(1, 50));
  app.add_option("--size-m", size_m, "side of the square world")->capture_default_str()->check(CLI::Range(20.0, 200.0));
  app.add_option("--rounds", rounds, "requests per robot")->capture_default_str()->check(CLI::Range(1, 1000));
  app.add_option("--seed", seed, "world jitter and robot starts")->capture_default_str();
  app.add_option("--out", out_path, "also write the JSON here");
  CLI11_PARSE(app, argc, argv);

  const int n = int(std::lround(size_m / 0.1));
  const std::vector<uint8_t> world = World(n, size_m, uint64_t(seed));
  std::mt19937 rng(uint64_t(seed) + 1);
  std::vector<adit::v1::Pose2> at(static_cast<size_t>(robots));
  auto snapshot = std::make_shared<adit::backend::MapSnapshot>();
  snapshot->version = 1;
  for (int r = 0; r < robots; ++r) {
    // A seeded free known cell at least 1 m from anything occupied or unknown.
    int ix, iy;
    for (;;) {
      ix = std::uniform_int_distribution<int>(10, n - 11)(rng);
      iy = std::uniform_int_distribution<int>(10, n - 11)(rng);
      bool clear = true;
      for (int dy = -10; dy <= 10 && clear; ++dy) {
        for (int dx = -10; dx <= 10 && clear; ++dx) clear = world[size_t(iy + dy) * n + ix + dx] == kFree;
      }
      if (clear) break;
    }
    at[size_t(r)].set_x_m(0.1 * (ix + 0.5));
    at[size_t(r)].set_y_m(0.1 * (iy + 0.5));
    auto submap = r == 0 ? SubmapOf(0, world, n, 0, 0, n, n)
                         : SubmapOf(r, world, n, std::max(0, ix - 25), std::max(0, iy - 25), 50, 50);
    snapshot->submaps[submap->id] = submap;
    snapshot->submap_poses[submap->id] = adit::core::Pose2();
    snapshot->robot_component[r] = 0;
  }
  adit::backend::GlobalMapOptions map_options;
  map_options.component = 0;
  const auto t_map = std::chrono::steady_clock::now();
  absl::StatusOr<adit::core::OccupancyGrid> map = AssembleGlobalMap(*snapshot, map_options);
  if (!map.ok()) {
    std::cerr << "fleet_bench: " << map.status() << "\n";
    return 1;
  }
  LocalRoutes routes(*map);
  const double map_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_map).count();

  adit::server::ExplorationSources sources;
  sources.find_robot = [robots](const std::string& name) -> std::optional<int32_t> {
    const int r = std::atoi(name.c_str() + 1);
    if (name.empty() || name[0] != 'r' || r < 0 || r >= robots) return std::nullopt;
    return r;
  };
  sources.snapshot = [snapshot] { return snapshot; };
  sources.route = [&routes](const adit::v1::PlanRouteRequest& request, std::function<bool()>) {
    return routes.Route(request);
  };
  adit::server::ExplorationServiceImpl service(std::move(sources), nullptr, options);
  // The frontier search alone (one robot's, on the frontiers' map), for the breakdown.
  adit::backend::GlobalMapOptions frontier_map_options;
  frontier_map_options.component = 0;
  frontier_map_options.resolution_m = options.resolution_m;
  const adit::exploration::ExplorationGrid frontier_grid =
      adit::exploration::ExplorationGrid::FromOccupancyGrid(
          *AssembleGlobalMap(*snapshot, frontier_map_options));
  const auto t_frontiers = std::chrono::steady_clock::now();
  const adit::exploration::FrontierSearch search = adit::exploration::FindFrontiers(
      frontier_grid, {at[0].x_m(), at[0].y_m()}, options.frontiers);
  const double frontiers_ms =
      1e3 * std::chrono::duration<double>(std::chrono::steady_clock::now() - t_frontiers).count();

  std::vector<double> all_ms, first_ms, fresh_ms, kept_ms;
  std::map<std::string, int> reasons;
  int most_distinct = 0, least_distinct = robots;
  for (int round = 0; round < rounds; ++round) {
    std::set<uint64_t> held;
    for (int r = 0; r < robots; ++r) {
      adit::v1::NextGoalRequest request;
      request.set_robot("r" + std::to_string(r));
      *request.mutable_start() = at[size_t(r)];
      request.set_goal_not_reached(round > 0 && round % 3 == 0);
      const auto t0 = std::chrono::steady_clock::now();
      absl::StatusOr<adit::v1::NextGoalResponse> answer = service.Decide(request);
      const double ms = 1e3 * std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      if (!answer.ok()) {
        std::cerr << "fleet_bench: " << answer.status() << "\n";
        return 1;
      }
      all_ms.push_back(ms);
      (round == 0 ? first_ms : answer->kept() ? kept_ms : fresh_ms).push_back(ms);
      ++reasons[adit::v1::NextGoalResponse::Reason_Name(answer->reason())];
      if (answer->reason() != adit::v1::NextGoalResponse::FRONTIER) continue;
      held.insert(answer->frontier_id());
      at[size_t(r)] = Along(*answer, 4.0);
    }
    most_distinct = std::max(most_distinct, int(held.size()));
    least_distinct = std::min(least_distinct, int(held.size()));
  }
  nlohmann::json out = {
      {"robots", robots}, {"size_m", size_m}, {"rounds", rounds}, {"seed", seed},
      {"map_cells", {map->width(), map->height()}}, {"map_and_cspace_setup_s", map_s},
      {"cspace_build_s", routes.cspace_build_s()},
      {"resolution_m", options.resolution_m},
      {"route_candidates", options.assign.route_candidates},
      {"frontier_search_ms", frontiers_ms}, {"frontiers", search.frontiers.size()},
      {"decision_ms", Summary(all_ms)}, {"first_decision_ms", Summary(first_ms)},
      {"fresh_assignment_ms", Summary(fresh_ms)}, {"kept_goal_ms", Summary(kept_ms)},
      {"reasons", reasons}, {"distinct_goals_per_round", {{"min", least_distinct}, {"max", most_distinct}}}};
  std::cout << out.dump(2) << "\n";
  if (!out_path.empty()) std::ofstream(out_path) << out.dump(2) << "\n";
  return 0;
}
