// plan_bench: route planning on a map_server map (default: the intel map of `adit run`).
//   build/bin/adit run /work/shared/data/carmen/intel.clf.gz --out /tmp/intel_run
//   build/bin/plan_bench --map /tmp/intel_run/map.yaml [--pairs 20] [--seed 1] [--out FILE.json]
// Draws `pairs` seeded start/goal pairs in free space (some heading fits the footprint there) at
// least --min-distance apart and connected in 2-D; for each: the C-space hybrid A* search
// (fresh planner: heuristic field included), a replan to the same goal from a pose 1 m along the
// path (unchanged map: the rest of the path is reused) and from 0.1 m beside that pose (a search
// with the cached heuristic field), the path length against the 8-connected 2-D shortest path on the cells
// where some heading fits (and on the raw free cells), the clearance of the path from occupied
// and unknown cells, and the baseline: plain 2-D A* (8-connected, octile heuristic) on the grid
// inflated by the footprint's inscribed radius. With --server HOST:PORT --robot NAME (a server
// holding the log the map was made from, e.g. `adit run LOG --server ...`), every pair is also
// planned through PlanRoute on one channel: round-trip time against the server's own time.
// With --server --robot --follow-s S (no map needed), the map is followed while it is made
// (e.g. during `adit run LOG --server ...`): for S seconds PlanRoute is called back to back from
// the robot's latest pose to --follow-goal (every --follow-interval-s), and the calls that were the first on a new map
// version (the server brought its planner's map and C-space to it) are summarised against the
// others: server time, map update time, live-view tiles rewritten.
// With --server --robot --bumps N (after the run, on a static map): N times, the robot's last
// submap is uploaded again as its next one (the same cells on top of it: the map tiles under it
// are redrawn, and whatever the graph's loop closures and optimisation then move), and PlanRoute
// (from --bump-start, else the robot's latest pose, to --follow-goal) is polled every 20 ms until it answers on the
// new version: that first call's server time, map update time and tiles rewritten, then the
// same request once more (search only).
// With --margin-starts N: starts inside the clearance margin (MarginStarts below).
// Prints one JSON object (and writes it to --out).
#include <algorithm>
#include <chrono>
#include <cmath>
#include <fstream>
#include <iostream>
#include <queue>
#include <random>
#include <thread>
#include <vector>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "backend/planning/planner.h"
#include "bench/stats.h"
#include "client/map_client.h"
#include "client/submap_uploader.h"
#include "core/map_io.h"

namespace {

using adit::bench::Percentile;

namespace planning = adit::backend::planning;

double Seconds(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// 8-connected A* over `free` cells (octile heuristic; 0 weight = Dijkstra). Path length in
// metres, or -1 when the goal is not reachable.
double GridAStar(const std::vector<uint8_t>& free, int w, int h, double res, int start, int goal,
                 bool heuristic) {
  if (!free[size_t(start)] || !free[size_t(goal)]) return -1;
  const int gx = goal % w, gy = goal / w;
  auto octile = [&](int c) {
    if (!heuristic) return 0.0;
    const double dx = std::abs(c % w - gx), dy = std::abs(c / w - gy);
    return res * (std::max(dx, dy) + (std::sqrt(2.0) - 1) * std::min(dx, dy));
  };
  std::vector<double> g(free.size(), std::numeric_limits<double>::infinity());
  std::vector<uint8_t> closed(free.size(), 0);
  using Entry = std::pair<double, int>;
  std::priority_queue<Entry, std::vector<Entry>, std::greater<>> open;
  g[size_t(start)] = 0;
  open.emplace(octile(start), start);
  static constexpr int kDx[8] = {1, -1, 0, 0, 1, 1, -1, -1};
  static constexpr int kDy[8] = {0, 0, 1, -1, 1, -1, 1, -1};
  while (!open.empty()) {
    const int c = open.top().second;
    open.pop();
    if (closed[size_t(c)]) continue;
    if (c == goal) return g[size_t(c)];
    closed[size_t(c)] = 1;
    for (int k = 0; k < 8; ++k) {
      const int nx = c % w + kDx[k], ny = c / w + kDy[k];
      if (nx < 0 || ny < 0 || nx >= w || ny >= h) continue;
      const int n = ny * w + nx;
      if (!free[size_t(n)] || closed[size_t(n)]) continue;
      const double ng = g[size_t(c)] + res * (k < 4 ? 1.0 : std::sqrt(2.0));
      if (ng < g[size_t(n)]) {
        g[size_t(n)] = ng;
        open.emplace(ng + octile(n), n);
      }
    }
  }
  return -1;
}

// --follow-s: PlanRoute back to back while the server's map changes.
int Follow(const std::string& server, const std::string& robot, double follow_s,
           double interval_s, const std::vector<double>& goal, const std::string& out_path) {
  if (server.empty() || robot.empty()) {
    std::cerr << "plan_bench: --follow-s needs --server and --robot\n";
    return 1;
  }
  adit::client::ClientOptions options;
  options.server = server;
  auto client = adit::client::MapClient::Connect(options);
  if (!client.ok()) {
    std::cerr << "plan_bench: " << client.status().message() << "\n";
    return 1;
  }
  std::vector<double> new_server_ms, new_update_ms, new_tiles, same_server_ms, new_round_ms;
  nlohmann::json calls = nlohmann::json::array();
  uint64_t last_version = 0;
  int found = 0, errors = 0, from_submaps = 0;
  const auto t_end = std::chrono::steady_clock::now() +
                     std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                         std::chrono::duration<double>(follow_s));
  while (std::chrono::steady_clock::now() < t_end) {
    adit::client::RouteQuery query;
    query.robot = robot;
    query.goal_x_m = goal[0];
    query.goal_y_m = goal[1];
    const auto t0 = std::chrono::steady_clock::now();
    auto route = (*client)->PlanRoute(query);
    const double ms = 1e3 * Seconds(t0);
    if (!route.ok()) {  // e.g. no pose yet at the start of a run
      ++errors;
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
      continue;
    }
    found += route->found;
    const bool new_version = route->version != last_version;
    last_version = route->version;
    calls.push_back({{"version", route->version}, {"round_trip_ms", ms},
                     {"server_ms", 1e3 * route->seconds}, {"map_update_ms", 1e3 * route->map_update_s},
                     {"map_tiles_changed", route->map_tiles_changed},
                     {"map_blocks_changed", route->map_blocks_changed},
                     {"cspace_tiles_built", route->cspace_tiles_built}, {"found", route->found},
                     {"length_m", route->length_m}});
    if (new_version) {
      new_server_ms.push_back(1e3 * route->seconds);
      new_round_ms.push_back(ms);
      new_update_ms.push_back(1e3 * route->map_update_s);
      new_tiles.push_back(double(route->map_tiles_changed));
      from_submaps += route->map_tiles_changed < 0;
    } else {
      same_server_ms.push_back(1e3 * route->seconds);
    }
    std::this_thread::sleep_for(std::chrono::duration<double>(interval_s));
  }
  // The first call of a run builds the planner's whole map: summarised apart.
  nlohmann::json first = calls.empty() ? nlohmann::json() : calls.front();
  if (!new_server_ms.empty()) {
    new_server_ms.erase(new_server_ms.begin());
    new_round_ms.erase(new_round_ms.begin());
    new_update_ms.erase(new_update_ms.begin());
    new_tiles.erase(new_tiles.begin());
  }
  nlohmann::json out = {
      {"server", server},
      {"robot", robot},
      {"follow_s", follow_s},
      {"interval_s", interval_s},
      {"goal", goal},
      {"calls", int(calls.size())},
      {"errors", errors},
      {"found", found},
      {"first_call", first},
      {"new_version_calls", int(new_server_ms.size())},
      {"new_version_from_submaps", from_submaps},
      {"new_version_server_ms_median", Percentile(new_server_ms, 0.5)},
      {"new_version_server_ms_p95", Percentile(new_server_ms, 0.95)},
      {"new_version_server_ms_max", new_server_ms.empty() ? 0.0 : *std::max_element(new_server_ms.begin(), new_server_ms.end())},
      {"new_version_round_trip_ms_median", Percentile(new_round_ms, 0.5)},
      {"new_version_round_trip_ms_p95", Percentile(new_round_ms, 0.95)},
      {"new_version_map_update_ms_median", Percentile(new_update_ms, 0.5)},
      {"new_version_map_update_ms_p95", Percentile(new_update_ms, 0.95)},
      {"new_version_tiles_changed_median", Percentile(new_tiles, 0.5)},
      {"new_version_tiles_changed_max", new_tiles.empty() ? 0.0 : *std::max_element(new_tiles.begin(), new_tiles.end())},
      {"same_version_calls", int(same_server_ms.size())},
      {"same_version_server_ms_median", Percentile(same_server_ms, 0.5)},
      {"same_version_server_ms_p95", Percentile(same_server_ms, 0.95)}};
  nlohmann::json full = out;
  full["per_call"] = calls;
  if (!out_path.empty()) std::ofstream(out_path) << full.dump(2) << "\n";
  std::cout << out.dump() << std::endl;
  return 0;
}

// --bumps: a few map tiles change, then the first PlanRoute on the new version.
int Bumps(const std::string& server, const std::string& robot, int bumps,
          const std::vector<double>& goal, const std::vector<double>& start,
          const std::string& out_path) {
  adit::client::ClientOptions options;
  options.server = server;
  auto client = adit::client::MapClient::Connect(options);
  if (!client.ok()) {
    std::cerr << "plan_bench: " << client.status().message() << "\n";
    return 1;
  }
  auto uploader = (*client)->OpenUploader(robot, adit::client::UploaderOptions{});
  if (!uploader.ok()) {
    std::cerr << "plan_bench: " << uploader.status().message() << "\n";
    return 1;
  }
  int64_t next = (*uploader)->registration().next_submap_index;
  if (next == 0) {
    std::cerr << "plan_bench: --bumps: robot " << robot << " has no submap\n";
    return 1;
  }
  adit::client::RouteQuery query;
  query.robot = robot;
  query.goal_x_m = goal[0];
  query.goal_y_m = goal[1];
  if (start.size() == 3) query.start = adit::core::Pose2(start[0], start[1], start[2]);
  auto warm = (*client)->PlanRoute(query);  // the planner's map at the current version
  if (!warm.ok()) {
    std::cerr << "plan_bench: PlanRoute: " << warm.status().message() << "\n";
    return 1;
  }
  uint64_t version = warm->version;
  nlohmann::json rows = nlohmann::json::array();
  std::vector<double> server_ms, update_ms, tiles, search_ms, round_ms;
  for (int b = 0; b < bumps; ++b) {
    auto last = (*client)->GetSubmap(robot, next - 1);
    if (!last.ok()) {
      std::cerr << "plan_bench: GetSubmap: " << last.status().message() << "\n";
      return 1;
    }
    adit::core::Submap copy = *last;
    copy.id.index = next;
    const double dt = copy.last_scan_time_s - copy.first_scan_time_s + 1.0;
    copy.first_scan_time_s += dt;
    copy.last_scan_time_s += dt;
    for (adit::core::TimedPose2& p : copy.scan_poses) p.time_s += dt;
    copy.previous_from_this = adit::core::Pose2();
    if (absl::Status s = (*uploader)->Send(copy); !s.ok()) {
      std::cerr << "plan_bench: upload: " << s.message() << "\n";
      return 1;
    }
    if (absl::Status s = (*uploader)->Flush(60); !s.ok()) {
      std::cerr << "plan_bench: upload: " << s.message() << "\n";
      return 1;
    }
    ++next;
    // The first answer on a newer version.
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
    absl::StatusOr<adit::client::RouteResult> route;
    double ms = 0;
    do {
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
      const auto t0 = std::chrono::steady_clock::now();
      route = (*client)->PlanRoute(query);
      ms = 1e3 * Seconds(t0);
      if (!route.ok()) {
        std::cerr << "plan_bench: PlanRoute: " << route.status().message() << "\n";
        return 1;
      }
    } while (route->version == version && std::chrono::steady_clock::now() < deadline);
    if (route->version == version) {
      std::cerr << "plan_bench: --bumps: no new version within 30 s\n";
      return 1;
    }
    version = route->version;
    auto again = (*client)->PlanRoute(query);  // the same version again (the path reused)
    rows.push_back({{"version", route->version}, {"round_trip_ms", ms},
                    {"server_ms", 1e3 * route->seconds}, {"map_update_ms", 1e3 * route->map_update_s},
                    {"map_tiles_changed", route->map_tiles_changed},
                    {"map_blocks_changed", route->map_blocks_changed},
                    {"cspace_tiles_built", route->cspace_tiles_built}, {"found", route->found},
                    {"length_m", route->length_m},
                    {"same_version_server_ms", again.ok() ? 1e3 * again->seconds : -1.0}});
    server_ms.push_back(1e3 * route->seconds);
    round_ms.push_back(ms);
    update_ms.push_back(1e3 * route->map_update_s);
    tiles.push_back(double(route->map_tiles_changed));
    if (again.ok()) search_ms.push_back(1e3 * again->seconds);
  }
  nlohmann::json out = {{"server", server},
                        {"robot", robot},
                        {"bumps", bumps},
                        {"goal", goal},
                        {"start", start},
                        {"first_call_server_ms_median", Percentile(server_ms, 0.5)},
                        {"first_call_server_ms_max", server_ms.empty() ? 0.0 : *std::max_element(server_ms.begin(), server_ms.end())},
                        {"first_call_round_trip_ms_median", Percentile(round_ms, 0.5)},
                        {"map_update_ms_median", Percentile(update_ms, 0.5)},
                        {"map_update_ms_max", update_ms.empty() ? 0.0 : *std::max_element(update_ms.begin(), update_ms.end())},
                        {"tiles_changed_median", Percentile(tiles, 0.5)},
                        {"tiles_changed_max", tiles.empty() ? 0.0 : *std::max_element(tiles.begin(), tiles.end())},
                        {"same_version_server_ms_median", Percentile(search_ms, 0.5)}};
  nlohmann::json full = out;
  full["per_bump"] = rows;
  if (!out_path.empty()) std::ofstream(out_path) << full.dump(2) << "\n";
  std::cout << out.dump() << std::endl;
  return 0;
}

}  // namespace

// --margin-starts N: the reproduction. N seeded starts on free cells whose nearest
// occupied or unknown cell centre lies 0.25-0.46 m from the robot's centre, heading 0, each to a
// goal >= 10 m away where some heading fits; how many are planned from, the escapes, and the
// refusals with their reasons.
int MarginStarts(const planning::CostGrid& grid, int n, int seed, const planning::PlannerOptions& options,
                 int headings, const std::string& out_path) {
  const int w = grid.width(), h = grid.height();
  const double res = grid.geometry.resolution_m;
  const planning::FootprintOptions footprint;
  planning::CSpace cspace(footprint, headings);
  cspace.Update(std::make_shared<planning::CostGrid>(grid), 1);
  std::mt19937 rng(seed);
  std::vector<int> starts, goals;
  const int r = int(std::ceil(0.46 / res)) + 1;
  for (int iy = 0; iy < h; ++iy) {
    for (int ix = 0; ix < w; ++ix) {
      if (grid.At(ix, iy) > 0) continue;
      if (cspace.MinCost(ix, iy) < planning::CSpace::kLethal) goals.push_back(iy * w + ix);
      double nearest = 1e9;
      for (int dy = -r; dy <= r; ++dy) {
        for (int dx = -r; dx <= r; ++dx) {
          if (grid.At(ix + dx, iy + dy) >= planning::kLethalCost) nearest = std::min(nearest, res * std::hypot(dx, dy));
        }
      }
      if (nearest >= 0.25 && nearest <= 0.46) starts.push_back(iy * w + ix);
    }
  }
  nlohmann::json runs = nlohmann::json::array();
  int planned = 0, in_margin = 0, escaped = 0;
  std::vector<double> ms;
  for (int i = 0; i < n && !starts.empty() && !goals.empty(); ++i) {
    const int s = starts[std::uniform_int_distribution<size_t>(0, starts.size() - 1)(rng)];
    const Eigen::Vector2d sp = grid.CellCenter(s % w, s / w);
    Eigen::Vector2d gp;
    do {
      const int g = goals[std::uniform_int_distribution<size_t>(0, goals.size() - 1)(rng)];
      gp = grid.CellCenter(g % w, g / w);
    } while ((gp - sp).norm() < 10.0);
    planning::Planner planner(&cspace, options);
    auto result = planner.Plan({adit::core::Pose2(sp.x(), sp.y(), 0.0), gp, std::nullopt});
    if (!result.ok()) continue;
    planned += result->found;
    in_margin += result->start_in_margin;
    escaped += result->escape_m > 0;
    ms.push_back(1e3 * result->seconds);
    nlohmann::json run = {{"start", {sp.x(), sp.y(), 0.0}}, {"goal", {gp.x(), gp.y()}},
                          {"found", result->found}, {"start_in_margin", result->start_in_margin},
                          {"escape_m", result->escape_m}, {"ms", 1e3 * result->seconds}};
    if (!result->found) run["reason"] = result->reason;
    runs.push_back(run);
  }
  nlohmann::json out = {{"mode", "margin_starts"}, {"starts", int(runs.size())}, {"seed", seed},
                        {"margin_escape_m", options.margin_escape_m},
                        {"max_escape_m", options.max_escape_m}, {"found", planned},
                        {"start_in_margin", in_margin}, {"escaped", escaped},
                        {"ms_median", Percentile(ms, 0.5)}, {"ms_p95", Percentile(ms, 0.95)},
                        {"runs", runs}};
  std::cout << out.dump(2) << "\n";
  if (!out_path.empty()) std::ofstream(out_path) << out.dump(2) << "\n";
  return 0;
}

int main(int argc, char** argv) {
  CLI::App app{"Route planning benchmark (C-space hybrid A* vs 2-D A* on an inflated grid)"};
  std::string map_path = "/tmp/intel_run/map.yaml";
  std::string out_path;
  int pairs = 20;
  int seed = 1;
  int headings = 64;
  double min_distance_m = 10.0;
  double heuristic_weight = planning::PlannerOptions{}.heuristic_weight;
  double step_m = planning::PlannerOptions{}.step_m;
  double state_cell_m = planning::PlannerOptions{}.state_cell_m;
  app.add_option("--map", map_path, "map_server YAML")->capture_default_str();
  app.add_option("--pairs", pairs, "start/goal pairs")->capture_default_str();
  app.add_option("--seed", seed, "random seed of the pairs")->capture_default_str();
  app.add_option("--headings", headings, "heading bins")->capture_default_str();
  app.add_option("--min-distance", min_distance_m, "metres between start and goal")->capture_default_str();
  app.add_option("--heuristic-weight", heuristic_weight, "weighted A* factor (1 = optimal)")->capture_default_str();
  app.add_option("--step", step_m, "planner motion length, metres")->capture_default_str();
  app.add_option("--state-cell", state_cell_m, "planner closed-set cell, metres")->capture_default_str();
  std::string server, robot;
  app.add_option("--server", server, "also plan every pair through PlanRoute on this server");
  app.add_option("--robot", robot, "with --server: the robot whose map the pairs are on");
  app.add_option("--out", out_path, "also write the JSON here");
  double follow_s = 0;
  std::vector<double> follow_goal = {0.0, 0.0};
  app.add_option("--follow-s", follow_s, "with --server: plan back to back for this long while the map changes");
  double follow_interval_s = 0.2;
  app.add_option("--follow-interval-s", follow_interval_s, "with --follow-s: pause between calls")
      ->capture_default_str();
  app.add_option("--follow-goal", follow_goal, "with --follow-s: the goal X,Y (map frame)")
      ->delimiter(',')
      ->expected(2);
  int bumps = 0;
  std::vector<double> bump_start;
  app.add_option("--bump-start", bump_start, "with --bumps: plan from X,Y,TH (default: the robot's latest pose)")
      ->delimiter(',')
      ->expected(3);
  app.add_option("--bumps", bumps, "with --server: re-upload the robot's last submap N times, time the first PlanRoute on each new version");
  int margin_starts = 0;
  double margin_escape_m = planning::PlannerOptions{}.margin_escape_m;
  double max_escape_m = planning::PlannerOptions{}.max_escape_m;
  app.add_option("--margin-starts", margin_starts,
                 "instead: N seeded starts 0.25-0.46 m from a wall, heading 0 (issue 25's check)");
  app.add_option("--margin-escape", margin_escape_m, "PlannerOptions::margin_escape_m (0: refuse "
                 "starts in the clearance margin, the behaviour before)")->capture_default_str();
  app.add_option("--max-escape", max_escape_m, "PlannerOptions::max_escape_m")->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  if (bumps > 0) return Bumps(server, robot, bumps, follow_goal, bump_start, out_path);
  if (follow_s > 0) return Follow(server, robot, follow_s, follow_interval_s, follow_goal, out_path);

  auto image = adit::core::ReadRosMap(map_path);
  if (!image.ok()) {
    std::cerr << "plan_bench: " << image.status().message() << "\n";
    return 1;
  }
  auto grid = std::make_shared<planning::CostGrid>(planning::CostFromMapImage(*image));
  if (margin_starts > 0) {
    planning::PlannerOptions options;
    options.margin_escape_m = margin_escape_m;
    options.max_escape_m = max_escape_m;
    return MarginStarts(*grid, margin_starts, seed, options, headings, out_path);
  }
  const int w = grid->width(), h = grid->height();
  const double res = grid->geometry.resolution_m;
  const planning::FootprintOptions footprint;
  planning::PlannerOptions planner_options;
  planner_options.heuristic_weight = heuristic_weight;
  planner_options.step_m = step_m;
  planner_options.state_cell_m = state_cell_m;
  planning::CSpace cspace(footprint, headings);
  auto t0 = std::chrono::steady_clock::now();
  cspace.Update(grid, 1);
  cspace.BuildAll();
  const double cspace_build_s = Seconds(t0);

  // Masks: cells where some heading fits (C-space), raw free cells, the inflated grid.
  std::vector<uint8_t> fits(size_t(w) * h), raw(size_t(w) * h), inflated(size_t(w) * h, 1);
  for (int iy = 0; iy < h; ++iy) {
    for (int ix = 0; ix < w; ++ix) {
      const size_t c = grid->Index(ix, iy);
      fits[c] = cspace.MinCost(ix, iy) < planning::CSpace::kLethal;
      raw[c] = grid->cost[c] < planning::kLethalCost;
    }
  }
  t0 = std::chrono::steady_clock::now();
  const double inflate_m = footprint.inscribed_radius_m();
  const int r = int(std::ceil(inflate_m / res));
  for (int iy = 0; iy < h; ++iy) {
    for (int ix = 0; ix < w; ++ix) {
      if (grid->cost[grid->Index(ix, iy)] < planning::kLethalCost) continue;
      for (int dy = -r; dy <= r; ++dy) {
        for (int dx = -r; dx <= r; ++dx) {
          if (std::hypot(dx, dy) * res > inflate_m || !grid->Contains(ix + dx, iy + dy)) continue;
          inflated[grid->Index(ix + dx, iy + dy)] = 0;
        }
      }
    }
  }
  for (int iy = 0; iy < h; ++iy) {  // the border of the map counts as an obstacle
    for (int ix = 0; ix < w; ++ix) {
      if (ix < r || iy < r || ix >= w - r || iy >= h - r) inflated[grid->Index(ix, iy)] = 0;
    }
  }
  const double inflate_s = Seconds(t0);

  // Seeded pairs: both in free space, >= min_distance apart, connected in 2-D (C-space cells).
  std::mt19937 rng(seed);
  std::vector<int> free_cells;
  for (int c = 0; c < w * h; ++c) {
    if (fits[size_t(c)]) free_cells.push_back(c);
  }
  nlohmann::json runs = nlohmann::json::array();
  std::vector<double> search_ms, replan_ms, research_ms, ratios, ratios_raw, baseline_ms, baseline_ratios;
  int found = 0, unreachable_reported = 0, baseline_found = 0, clearance_violations = 0;
  double min_clearance = std::numeric_limits<double>::infinity();
  double replan_clearance = std::numeric_limits<double>::infinity();
  int spliced = 0;
  int attempts = 0;
  while (int(runs.size()) < pairs && attempts < 100000 && !free_cells.empty()) {
    ++attempts;
    const int s = free_cells[std::uniform_int_distribution<size_t>(0, free_cells.size() - 1)(rng)];
    const int g = free_cells[std::uniform_int_distribution<size_t>(0, free_cells.size() - 1)(rng)];
    const Eigen::Vector2d sp = grid->CellCenter(s % w, s / w), gp = grid->CellCenter(g % w, g / w);
    if ((sp - gp).norm() < min_distance_m) continue;
    std::vector<int> bins;
    for (int b = 0; b < headings; ++b) {
      if (cspace.Cost(s % w, s / w, b) < planning::CSpace::kLethal) bins.push_back(b);
    }
    const double shortest = GridAStar(fits, w, h, res, s, g, false);
    if (shortest < 0 || bins.empty()) continue;  // not connected: not a reachable pair
    const double theta = cspace.kernels().BinHeading(
        bins[std::uniform_int_distribution<size_t>(0, bins.size() - 1)(rng)]);

    planning::Planner planner(&cspace, planner_options);  // fresh: the heuristic is built too
    auto result = planner.Plan({adit::core::Pose2(sp.x(), sp.y(), theta), gp, std::nullopt});
    if (!result.ok()) {
      std::cerr << "plan_bench: " << result.status().message() << "\n";
      return 1;
    }
    nlohmann::json run;
    run["start"] = {sp.x(), sp.y(), theta};
    run["goal"] = {gp.x(), gp.y()};
    run["found"] = result->found;
    run["search_ms"] = 1e3 * result->seconds;
    run["expansions"] = result->expansions;
    run["shortest_2d_m"] = shortest;
    search_ms.push_back(1e3 * result->seconds);
    if (result->found) {
      ++found;
      run["length_m"] = result->length_m;
      run["ratio_vs_2d"] = result->length_m / shortest;
      ratios.push_back(result->length_m / shortest);
      const double shortest_raw = GridAStar(raw, w, h, res, s, g, false);
      if (shortest_raw > 0) ratios_raw.push_back(result->length_m / shortest_raw);
      const double clearance = planning::PathClearance(*grid, footprint, result->path);
      run["clearance_m"] = clearance;
      min_clearance = std::min(min_clearance, clearance);
      clearance_violations += clearance < footprint.clearance_m;
      // Replan to the same goal, 1 m further along the path, unchanged map.
      size_t k = 0;
      for (double along = 0; k + 1 < result->path.size() && along < 1.0; ++k) {
        along += std::hypot(result->path[k + 1].x_m - result->path[k].x_m,
                            result->path[k + 1].y_m - result->path[k].y_m);
      }
      const planning::PathPose& p = result->path[k];
      auto again = planner.Plan({adit::core::Pose2(p.x_m, p.y_m, p.theta_rad), gp, std::nullopt});
      if (again.ok() && again->found) {
        replan_ms.push_back(1e3 * again->seconds);
        run["replan_ms"] = 1e3 * again->seconds;
        run["replan_reused"] = again->reused;
      }
      // The same, 0.1 m off the path (sideways): no reuse, a search with the cached heuristic.
      const adit::core::Pose2 off(p.x_m - 0.1 * std::sin(p.theta_rad), p.y_m + 0.1 * std::cos(p.theta_rad),
                                  p.theta_rad);
      if (cspace.CostAt(off.x(), off.y(), off.theta()) < planning::CSpace::kLethal) {
        auto research = planner.Plan({off, gp, std::nullopt});
        if (research.ok() && research->found && !research->reused) {
          research_ms.push_back(1e3 * research->seconds);
          run["replan_off_path_ms"] = 1e3 * research->seconds;
          run["replan_off_path_spliced"] = research->spliced;
          run["replan_off_path_expansions"] = research->expansions;
          run["replan_off_path_length_m"] = research->length_m;
          const double c = planning::PathClearance(*grid, footprint, research->path);
          run["replan_off_path_clearance_m"] = c;
          replan_clearance = std::min(replan_clearance, c);
          spliced += research->spliced;
          clearance_violations += c < footprint.clearance_m;
        }
      }
    } else {
      ++unreachable_reported;  // the pair is connected in 2-D
      run["reason"] = result->reason;
    }
    // Baseline: plain 2-D A* on the inflated grid.
    t0 = std::chrono::steady_clock::now();
    const double base = GridAStar(inflated, w, h, res, s, g, true);
    const double base_ms = 1e3 * Seconds(t0);
    run["baseline_ms"] = base_ms;
    run["baseline_found"] = base > 0;
    baseline_ms.push_back(base_ms);
    if (base > 0) {
      ++baseline_found;
      run["baseline_length_m"] = base;
      baseline_ratios.push_back(base / shortest);
    }
    runs.push_back(run);
  }

  // PlanRoute through gRPC: one warm-up call (the server assembles its map and the C-space tiles
  // lazily), then every pair; overhead = round trip - the server's own time.
  nlohmann::json grpc_result;
  if (!server.empty()) {
    adit::client::ClientOptions options;
    options.server = server;
    auto client = adit::client::MapClient::Connect(options);
    if (!client.ok()) {
      std::cerr << "plan_bench: " << client.status().message() << "\n";
      return 1;
    }
    std::vector<double> round_ms, server_ms, overhead_ms;
    int grpc_found = 0;
    for (int pass = 0; pass < 2; ++pass) {
      for (nlohmann::json& run : runs) {
        adit::client::RouteQuery query;
        query.robot = robot;
        query.start = adit::core::Pose2(run["start"][0], run["start"][1], run["start"][2]);
        query.goal_x_m = run["goal"][0];
        query.goal_y_m = run["goal"][1];
        t0 = std::chrono::steady_clock::now();
        auto route = (*client)->PlanRoute(query);
        const double ms = 1e3 * Seconds(t0);
        if (!route.ok()) {
          std::cerr << "plan_bench: PlanRoute: " << route.status().message() << "\n";
          return 1;
        }
        if (pass == 0) continue;  // warm-up: map assembly and tiles
        grpc_found += route->found;
        round_ms.push_back(ms);
        server_ms.push_back(1e3 * route->seconds);
        overhead_ms.push_back(ms - 1e3 * route->seconds);
        run["grpc_round_trip_ms"] = ms;
        run["grpc_server_ms"] = 1e3 * route->seconds;
        run["grpc_path_poses"] = route->path.size();
      }
    }
    grpc_result = {{"server", server},
                   {"found", grpc_found},
                   {"note", "second pass over the pairs (tiles built; each pair searched again)"},
                   {"round_trip_ms_median", Percentile(round_ms, 0.5)},
                   {"server_ms_median", Percentile(server_ms, 0.5)},
                   {"overhead_ms_median", Percentile(overhead_ms, 0.5)},
                   {"overhead_ms_p95", Percentile(overhead_ms, 0.95)},
                   {"overhead_ms_max", overhead_ms.empty() ? 0.0 : *std::max_element(overhead_ms.begin(), overhead_ms.end())}};
  }

  nlohmann::json out;
  out["map"] = map_path;
  out["cells"] = {w, h};
  out["resolution_m"] = res;
  out["headings"] = headings;
  out["heuristic_weight"] = heuristic_weight;
  out["step_m"] = step_m;
  out["state_cell_m"] = state_cell_m;
  out["footprint"] = {{"length_m", footprint.length_m}, {"width_m", footprint.width_m},
                      {"wheel_bar_width_m", footprint.wheel_bar_width_m},
                      {"clearance_m", footprint.clearance_m}};
  out["pairs"] = int(runs.size());
  out["seed"] = seed;
  out["min_distance_m"] = min_distance_m;
  out["cspace_build_s"] = cspace_build_s;
  out["cspace_tiles"] = cspace.tiles_built();
  out["found"] = found;
  out["unreachable_reported"] = unreachable_reported;
  out["search_ms_median"] = Percentile(search_ms, 0.5);
  out["search_ms_p95"] = Percentile(search_ms, 0.95);
  out["replan_ms_median"] = Percentile(replan_ms, 0.5);
  out["replan_ms_p95"] = Percentile(replan_ms, 0.95);
  out["replan_off_path_ms_median"] = Percentile(research_ms, 0.5);
  out["replan_off_path_ms_p95"] = Percentile(research_ms, 0.95);
  out["replan_off_path_pairs"] = int(research_ms.size());
  out["replan_off_path_spliced"] = spliced;
  out["replan_off_path_min_clearance_m"] = std::isfinite(replan_clearance) ? replan_clearance : -1.0;
  out["length_ratio_vs_2d_median"] = Percentile(ratios, 0.5);
  out["length_ratio_vs_2d_max"] = ratios.empty() ? 0.0 : *std::max_element(ratios.begin(), ratios.end());
  out["length_ratio_vs_raw_2d_median"] = Percentile(ratios_raw, 0.5);
  out["min_clearance_m"] = std::isfinite(min_clearance) ? min_clearance : -1.0;
  out["clearance_violations"] = clearance_violations;
  out["baseline"] = {{"method", "8-connected 2-D A* (octile) on the grid inflated by the inscribed radius"},
                     {"inflate_m", inflate_m},
                     {"inflate_s", inflate_s},
                     {"found", baseline_found},
                     {"search_ms_median", Percentile(baseline_ms, 0.5)},
                     {"search_ms_p95", Percentile(baseline_ms, 0.95)},
                     {"length_ratio_vs_2d_median", Percentile(baseline_ratios, 0.5)}};
  if (!grpc_result.is_null()) out["grpc"] = grpc_result;
  out["runs"] = runs;
  if (!out_path.empty()) std::ofstream(out_path) << out.dump(2) << "\n";
  nlohmann::json summary = out;
  summary.erase("runs");
  std::cout << summary.dump() << std::endl;
  return 0;
}
