// `adit explore --world NAME|MAP.yaml [--strategy frontier|active] [--stop te|threshold]
// [--threshold M2] [--mapper rbpf] [--particles N] [--seed S] [--start x,y,deg]
// [--time-limit-s T] [--no-progress] --out DIR`: a simulated robot explores the world on its own
// (sim/explore_run.h: the RBPF maps, the frontier explorer chooses, the planner routes, the
// follower drives) until no frontier is left or the time limit; with `--strategy active` it also
// closes loops actively (seed 001, frontend/exploration/active_loop_closer.h) with the stop rule
// --stop. Writes DIR/log.clf with its truth (log.clf.truth), map.pgm/.yaml of the best particle,
// map.png (that map with the path, the topological nodes and the loop closings' entry and exit
// points drawn on it), trajectory.txt (+ .tum) and report.json. Prints report.json's summary as
// one JSON line. A built-in world starts at its start pose; a MAP.yaml world (e.g. one drawn by
// `adit sim world`) at --start, or at a free pose drawn with --seed (0.6 m from every wall).
// Not built yet: --mapper graph; it is refused.
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <memory>
#include <numbers>
#include <random>
#include <string>

#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "client/cli/cli.h"
#include "client/cli/progress_bar.h"
#include "client/cli/run_steps.h"
#include "core/line_reader.h"
#include "core/map_io.h"
#include "sim/builtin_worlds.h"
#include "sim/carmen_log_writer.h"
#include "sim/explore_run.h"

namespace adit::cli {
namespace {

constexpr double kDegToRad = std::numbers::pi / 180.0;

struct ExploreFlags {
  std::string world;
  std::string strategy = "frontier";
  std::string stop = "te";
  double threshold_m2 = exploration::LoopClosingOptions().threshold_m2;
  std::string mapper = "rbpf";
  int particles = 30;
  uint64_t seed = 1;
  std::string start;
  double time_limit_s = 1800;
  bool progress = true;
  std::string out;
};

// A free pose 0.6 m from every wall (16 rays), drawn uniformly in the world's box.
absl::StatusOr<core::Pose2> RandomFreePose(const sim::World& world, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> ux(world.min_m().x(), world.max_m().x());
  std::uniform_real_distribution<double> uy(world.min_m().y(), world.max_m().y());
  std::uniform_real_distribution<double> ut(-std::numbers::pi, std::numbers::pi);
  for (int attempt = 0; attempt < 100000; ++attempt) {
    const Eigen::Vector2d p(ux(rng), uy(rng));
    if (world.IsOccupied(p)) continue;
    bool clear = true;
    for (int k = 0; k < 16 && clear; ++k)
      clear = world.CastRay(p, k * std::numbers::pi / 8, 0.6) >= 0.6;
    if (clear) return core::Pose2(p.x(), p.y(), ut(rng));
  }
  return absl::NotFoundError("--world: no free pose 0.6 m from every wall found: give --start");
}

absl::StatusOr<sim::SimWorld> LoadExploreWorld(const ExploreFlags& flags) {
  if (absl::EndsWith(flags.world, ".yaml") || absl::EndsWith(flags.world, ".yml")) {
    absl::StatusOr<sim::World> map = sim::World::FromRosMap(flags.world);
    if (!map.ok()) return map.status();
    sim::SimWorld w{flags.world, std::move(*map), {}, {}};
    if (flags.start.empty()) {
      absl::StatusOr<core::Pose2> start = RandomFreePose(w.world, flags.seed);
      if (!start.ok()) return start.status();
      w.start = *start;
    }
    return w;
  }
  return sim::MakeBuiltinWorld(flags.world, flags.seed);
}

absl::StatusOr<core::Pose2> ParseStart(const std::string& text) {
  const std::vector<std::string> parts = absl::StrSplit(text, ',');
  double v[3];
  for (size_t i = 0; i < 3; ++i) {
    if (parts.size() != 3 || !absl::SimpleAtod(parts[i], &v[i]) || !std::isfinite(v[i])) {
      return absl::InvalidArgumentError(
          absl::StrCat("--start: expected x,y,theta_deg, got '", text, "'"));
    }
  }
  return core::Pose2(v[0], v[1], v[2] * kDegToRad);
}

double Percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const double pos = q * double(v.size() - 1);
  const size_t lo = size_t(std::floor(pos)), hi = std::min(v.size() - 1, lo + 1);
  return v[lo] + (v[hi] - v[lo]) * (pos - double(lo));
}

nlohmann::json Report(const ExploreFlags& flags, const sim::SimWorld& world,
                      const sim::ExploreResult& r) {
  nlohmann::json j;
  j["world"] = flags.world;
  j["strategy"] = flags.strategy;
  j["mapper"] = flags.mapper;
  j["particles"] = flags.particles;
  j["seed"] = flags.seed;
  j["start"] = {world.start.x(), world.start.y(), world.start.theta() / kDegToRad};
  j["stopped"] = r.stopped;
  if (!r.stop_detail.empty()) j["stop_detail"] = r.stop_detail;
  j["coverage"] = r.coverage;
  j["coverage_curve"] = nlohmann::json::array();
  for (const auto& [t, c] : r.coverage_curve) j["coverage_curve"].push_back({t, c});
  j["reachable_area_m2"] = r.reachable_area_m2;
  j["path_length_m"] = r.path_length_m;
  j["sim_time_s"] = r.sim_time_s;
  j["wall_s"] = r.wall_s;
  j["realtime_factor"] = r.wall_s > 0 ? r.sim_time_s / r.wall_s : 0;
  j["ate_m"] = r.ate_m;
  j["decisions"] = r.decisions;
  j["goals"] = r.goals;
  j["goal_switches"] = r.goal_switches;
  j["oscillations"] = r.oscillations;
  j["plans"] = r.plans;
  j["plans_failed"] = r.plans_failed;
  j["retreats"] = r.retreats;
  j["safety_stops"] = r.safety_stops;
  if (!r.last_plan_failure.empty()) j["last_plan_failure"] = r.last_plan_failure;
  j["decision_ms"] = {{"median", 1e3 * Percentile(r.decision_seconds, 0.5)},
                      {"p95", 1e3 * Percentile(r.decision_seconds, 0.95)},
                      {"max", 1e3 * Percentile(r.decision_seconds, 1.0)}};
  j["blacklisted"] = nlohmann::json::array();
  for (const auto& b : r.blacklisted) {
    j["blacklisted"].push_back({{"x_m", b.goal_m.x()},
                                {"y_m", b.goal_m.y()},
                                {"reason", b.reason},
                                {"time_s", b.time_s},
                                {"retries", b.retries},
                                {"active", b.active}});
  }
  if (flags.strategy == "active") {
    j["stop_rule"] = flags.stop;
    j["threshold_m2"] = flags.threshold_m2;
  }
  j["relative_error_m"] = r.relative_error_m;
  j["loop_opportunities"] = r.loop_opportunities;
  j["loop_closings"] = nlohmann::json::array();
  for (const auto& c : r.loop_closings) {
    j["loop_closings"].push_back({{"entry", {c.entry_m.x(), c.entry_m.y()}},
                                  {"exit", {c.exit_m.x(), c.exit_m.y()}},
                                  {"start_s", c.start_s},
                                  {"entry_s", c.entry_s},
                                  {"end_s", c.end_s},
                                  {"h_start_m2", c.h_start},
                                  {"h_entry_last_m2", c.h_entry_last},
                                  {"h_end_m2", c.h_end},
                                  {"loop_topo_m", c.topo_m},
                                  {"path_nodes", c.path_nodes},
                                  {"rounds", c.rounds},
                                  {"reason", c.reason}});
  }
  j["uncertainty_curve"] = nlohmann::json::array();
  for (const auto& [t, h] : r.uncertainty_curve) j["uncertainty_curve"].push_back({t, h});
  j["topological_nodes"] = r.topological_nodes.size();
  j["resamplings"] = r.resamplings;
  j["scans"] = r.measurements.scans.size();
  j["out"] = flags.out;
  return j;
}

// The best particle's map with the estimated path (grey 120), the topological nodes (3 × 3,
// grey 60) and each loop closing's entry (a filled 9 × 9 black square) and exit (a hollow one).
core::MapImage AnnotatedMap(const sim::ExploreResult& r) {
  core::MapImage image = core::RenderMap(r.map);
  auto set = [&image](const Eigen::Vector2d& p, int dx, int dy, uint8_t v) {
    const Eigen::Vector2d c = (p - image.origin_m) / image.resolution_m;
    const int x = int(std::floor(c.x())) + dx, y = image.height - 1 - int(std::floor(c.y())) - dy;
    if (x >= 0 && y >= 0 && x < image.width && y < image.height)
      image.pixels[size_t(y) * size_t(image.width) + size_t(x)] = v;
  };
  for (size_t i = 1; i < r.trajectory.size(); ++i) {
    const Eigen::Vector2d a = r.trajectory[i - 1].pose.translation();
    const Eigen::Vector2d b = r.trajectory[i].pose.translation();
    const int n = std::max(1, int(std::ceil((b - a).norm() / (0.5 * image.resolution_m))));
    for (int k = 0; k <= n; ++k) set(a + (b - a) * (double(k) / n), 0, 0, 120);
  }
  auto square = [&set](const Eigen::Vector2d& p, int half, bool filled, uint8_t v) {
    for (int dy = -half; dy <= half; ++dy) {
      for (int dx = -half; dx <= half; ++dx) {
        if (filled || std::abs(dx) == half || std::abs(dy) == half) set(p, dx, dy, v);
      }
    }
  };
  for (const Eigen::Vector2d& n : r.topological_nodes) square(n, 1, true, 60);
  for (const auto& c : r.loop_closings) {
    square(c.entry_m, 4, true, 0);
    square(c.exit_m, 4, false, 0);
    square(c.exit_m, 3, false, 0);
  }
  return image;
}

absl::Status RunExplore(const ExploreFlags& flags) {
  if (flags.strategy != "frontier" && flags.strategy != "active") {
    return absl::InvalidArgumentError(
        absl::StrCat("--strategy: expected frontier or active, got '", flags.strategy, "'"));
  }
  if (flags.stop != "te" && flags.stop != "threshold") {
    return absl::InvalidArgumentError(
        absl::StrCat("--stop: expected te or threshold, got '", flags.stop, "'"));
  }
  if (flags.mapper != "rbpf") {
    return absl::InvalidArgumentError(
        absl::StrCat("--mapper: '", flags.mapper,
                     "' is not available (built: rbpf; the graph mapper is not built yet)"));
  }
  absl::StatusOr<sim::SimWorld> world = LoadExploreWorld(flags);
  if (!world.ok()) return world.status();
  if (!flags.start.empty()) {
    absl::StatusOr<core::Pose2> start = ParseStart(flags.start);
    if (!start.ok()) return start.status();
    world->start = *start;
  }
  sim::ExploreOptions options;
  options.robot.SetSeed(flags.seed);
  options.rbpf.filter.particles = flags.particles;
  options.rbpf.filter.seed = int64_t(flags.seed);
  options.time_limit_s = flags.time_limit_s;
  options.active = flags.strategy == "active";
  options.loop.stop = flags.stop == "threshold" ? exploration::LoopStopRule::kThreshold
                                                : exploration::LoopStopRule::kEntryUncertainty;
  options.loop.threshold_m2 = flags.threshold_m2;
  options.loop.robot_radius_m = options.explorer.frontiers.robot_radius_m;
  if (absl::Status s = options.loop.Validate(); !s.ok())
    return absl::InvalidArgumentError(absl::StrCat("--threshold: ", s.message()));
  std::error_code ec;
  std::filesystem::create_directories(flags.out, ec);
  if (ec)
    return absl::PermissionDeniedError(
        absl::StrCat("--out: cannot create ", flags.out, ": ", ec.message()));
  ProgressBar bar(flags.progress && StderrIsTerminal(), 100, flags.time_limit_s, "% coverage");
  absl::StatusOr<sim::ExploreResult> result =
      sim::RunExploration(world->world, world->start, options, [&bar](double, double coverage) {
        bar.Update(int64_t(100 * coverage), int64_t(100 * coverage));
      });
  if (!result.ok()) return result.status();
  const std::filesystem::path out(flags.out);
  sim::CarmenLogWriterOptions writer;
  writer.comment = absl::StrCat("adit explore: world ", flags.world, " seed ", flags.seed);
  if (absl::Status s =
          sim::WriteSimulatedLog(result->measurements, (out / "log.clf").string(), writer);
      !s.ok())
    return s;
  if (absl::Status s = WriteMapAndTrajectory(flags.out, result->map, result->trajectory); !s.ok())
    return s;
  if (absl::Status s = core::WritePng(AnnotatedMap(*result), (out / "map.png").string()); !s.ok())
    return s;
  nlohmann::json report = Report(flags, *world, *result);
  if (absl::Status s =
          core::WriteFileAtomically((out / "report.json").string(), report.dump(2) + "\n");
      !s.ok())
    return s;
  report.erase("coverage_curve");
  report.erase("uncertainty_curve");
  report.erase("blacklisted");
  PrintJsonResult(report);
  return absl::OkStatus();
}

ADIT_CLI_COMMAND([](CLI::App& root) {
  CLI::App* cmd = root.add_subcommand("explore",
                                      "A simulated robot explores a world on its own: RBPF "
                                      "mapping, frontier goals, planned routes");
  auto f = std::make_shared<ExploreFlags>();
  cmd->add_option("--world", f->world, "built-in world (see 'adit sim worlds') or a MAP.yaml")
      ->required();
  cmd->add_option("--strategy", f->strategy,
                  "frontier, or active: frontiers and active loop closing (seed 001)")
      ->capture_default_str();
  cmd->add_option("--stop", f->stop,
                  "active: stop re-traversing a loop when H(t) <= H(t_e) or the threshold (te), "
                  "or only at the threshold (threshold)")
      ->capture_default_str();
  cmd->add_option("--threshold", f->threshold_m2,
                  "active: the uncertainty H(t) (m², the particle cloud's PCA box) above which a "
                  "loop is closed and at which it stops")
      ->capture_default_str();
  cmd->add_option("--mapper", f->mapper, "rbpf (graph: not built yet)")->capture_default_str();
  cmd->add_option("--particles", f->particles, "RBPF particles")->capture_default_str();
  cmd->add_option("--seed", f->seed, "seed of the world, the noise, the filter and a drawn start")
      ->capture_default_str();
  cmd->add_option("--start", f->start,
                  "start pose 'x,y,theta_deg' (default: the world's, or drawn)");
  cmd->add_option("--time-limit-s", f->time_limit_s, "simulated seconds at most")
      ->capture_default_str();
  cmd->add_flag("!--no-progress", f->progress, "no progress bar on stderr");
  cmd->add_option("--out", f->out,
                  "output folder: log.clf(.truth), map.png, trajectory.txt, report.json")
      ->required();
  SetRunner(cmd, [f]() { return RunExplore(*f); });
});

}  // namespace
}  // namespace adit::cli
