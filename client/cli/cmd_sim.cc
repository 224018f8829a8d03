// `adit sim worlds`: the built-in simulated worlds (sim/builtin_worlds.h) as one JSON object:
// name, description, size, start and route length of each.
// `adit sim run --world W [--seed S] [--duration-s T] [noise options] --out LOG`: drives a robot
// along W's waypoint route (W = a built-in name, or a map_server MAP.yaml with --waypoints) with
// the laser and odometry models of sim/ (sim/robot_simulator.h) and writes the CARMEN log LOG and
// its ground truth LOG.truth (`timestamp x y theta` of the laser per scan,
// sim/carmen_log_writer.h). Prints one JSON object: log, truth, world, seed, scans, odometry,
// distance_m, seconds (simulated), seconds_wall, route_completed.
#include <chrono>
#include <cmath>
#include <memory>
#include <numbers>
#include <string>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "client/cli/cli.h"
#include "sim/builtin_worlds.h"
#include "sim/carmen_log_writer.h"
#include "sim/robot_simulator.h"

namespace adit::cli {
namespace {

constexpr double kDegToRad = std::numbers::pi / 180.0;

const sim::RobotSimulatorOptions kDefaults;

struct SimRunFlags {
  std::string world;
  uint64_t seed = 1;
  double duration_s = 0;  // 0: until the route is done
  std::string out;
  std::string waypoints;  // "x,y;x,y;..." (required for a MAP.yaml world, replaces a built-in route)
  std::string start;      // "x,y,theta_deg"
  std::string message = "robotlaser1";
  // Laser.
  int beams = kDefaults.laser.num_beams;
  double fov_deg = -2 * kDefaults.laser.angle_min_rad / kDegToRad;
  double max_range_m = kDefaults.laser.max_range_m;
  double laser_rate_hz = kDefaults.laser_rate_hz;
  double range_noise_m = kDefaults.laser.range_noise_sigma_m;
  double p_dropout = 0, p_max_range = 0, p_spurious = 0;
  std::string laser_offset = "0,0,0";  // x,y,theta_deg
  // Odometry.
  std::string odom_alpha;  // a1,a2,a3,a4
  double odom_scale = kDefaults.odometry.trans_scale;
  double odom_drift_deg_per_m = kDefaults.odometry.heading_drift_rad_per_m / kDegToRad;
  // Robot.
  double speed_mps = kDefaults.follower.max_speed_mps;
  double max_turn_deg_s = kDefaults.follower.max_angular_rad_s / kDegToRad;
};

// Comma-separated numbers, exactly `count` of them (0: any); names `flag` in errors.
absl::StatusOr<std::vector<double>> ParseNumbers(const std::string& text, size_t count,
                                                 const std::string& flag) {
  std::vector<double> out;
  for (absl::string_view part : absl::StrSplit(text, ',')) {
    double v = 0;
    if (!absl::SimpleAtod(part, &v) || !std::isfinite(v)) {
      return absl::InvalidArgumentError(absl::StrCat(flag, ": '", part, "' is not a number"));
    }
    out.push_back(v);
  }
  if (count > 0 && out.size() != count) {
    return absl::InvalidArgumentError(
        absl::StrCat(flag, ": expected ", count, " comma-separated numbers, got '", text, "'"));
  }
  return out;
}

absl::StatusOr<std::vector<Eigen::Vector2d>> ParseWaypoints(const std::string& text) {
  std::vector<Eigen::Vector2d> out;
  for (absl::string_view point : absl::StrSplit(text, ';', absl::SkipEmpty())) {
    absl::StatusOr<std::vector<double>> xy = ParseNumbers(std::string(point), 2, "--waypoints");
    if (!xy.ok()) return xy.status();
    out.emplace_back((*xy)[0], (*xy)[1]);
  }
  if (out.empty()) return absl::InvalidArgumentError("--waypoints: no waypoint");
  return out;
}

absl::StatusOr<sim::SimWorld> LoadWorld(const SimRunFlags& flags) {
  const bool is_map = absl::EndsWith(flags.world, ".yaml") || absl::EndsWith(flags.world, ".yml");
  sim::SimWorld world{flags.world, sim::World({0, 0}, {1, 1}), {}, {}};
  if (is_map) {
    absl::StatusOr<sim::World> map = sim::World::FromRosMap(flags.world);
    if (!map.ok()) return map.status();
    world.world = std::move(*map);
  } else {
    absl::StatusOr<sim::SimWorld> builtin = sim::MakeBuiltinWorld(flags.world, flags.seed);
    if (!builtin.ok()) return builtin.status();
    world = std::move(*builtin);
  }
  if (!flags.waypoints.empty()) {
    absl::StatusOr<std::vector<Eigen::Vector2d>> route = ParseWaypoints(flags.waypoints);
    if (!route.ok()) return route.status();
    world.route = std::move(*route);
    if (is_map && flags.start.empty()) {
      // From the first waypoint, facing the second.
      const Eigen::Vector2d a = world.route.front();
      const Eigen::Vector2d b = world.route.size() > 1 ? world.route[1] : a + Eigen::Vector2d(1, 0);
      world.start = core::Pose2(a.x(), a.y(), std::atan2(b.y() - a.y(), b.x() - a.x()));
      if (world.route.size() > 1) world.route.erase(world.route.begin());
    }
  } else if (is_map) {
    return absl::InvalidArgumentError(
        absl::StrCat(flags.world, ": a map world has no default route: give --waypoints"));
  }
  if (!flags.start.empty()) {
    absl::StatusOr<std::vector<double>> s = ParseNumbers(flags.start, 3, "--start");
    if (!s.ok()) return s.status();
    world.start = core::Pose2((*s)[0], (*s)[1], (*s)[2] * kDegToRad);
  }
  return world;
}

absl::StatusOr<sim::RobotSimulatorOptions> SimulatorOptions(const SimRunFlags& flags) {
  sim::RobotSimulatorOptions o;
  o.SetSeed(flags.seed);
  if (flags.duration_s < 0) return absl::InvalidArgumentError("--duration-s must be >= 0");
  if (flags.duration_s > 0) o.max_duration_s = flags.duration_s;
  o.laser_rate_hz = flags.laser_rate_hz;
  o.laser.SetFieldOfView(flags.beams, flags.fov_deg * kDegToRad);
  o.laser.max_range_m = flags.max_range_m;
  o.laser.range_noise_sigma_m = flags.range_noise_m;
  o.laser.p_dropout = flags.p_dropout;
  o.laser.p_max_range = flags.p_max_range;
  o.laser.p_spurious_long = flags.p_spurious;
  absl::StatusOr<std::vector<double>> offset = ParseNumbers(flags.laser_offset, 3, "--laser-offset");
  if (!offset.ok()) return offset.status();
  o.base_from_laser = core::Pose2((*offset)[0], (*offset)[1], (*offset)[2] * kDegToRad);
  if (!flags.odom_alpha.empty()) {
    absl::StatusOr<std::vector<double>> a = ParseNumbers(flags.odom_alpha, 4, "--odom-alpha");
    if (!a.ok()) return a.status();
    o.odometry.alpha1 = (*a)[0];
    o.odometry.alpha2 = (*a)[1];
    o.odometry.alpha3 = (*a)[2];
    o.odometry.alpha4 = (*a)[3];
  }
  o.odometry.trans_scale = flags.odom_scale;
  o.odometry.heading_drift_rad_per_m = flags.odom_drift_deg_per_m * kDegToRad;
  o.follower.max_speed_mps = flags.speed_mps;
  o.follower.max_angular_rad_s = flags.max_turn_deg_s * kDegToRad;
  if (absl::Status s = o.Validate(); !s.ok()) return s;
  return o;
}

absl::Status RunSimRun(const SimRunFlags& flags) {
  const auto wall_start = std::chrono::steady_clock::now();
  sim::CarmenLogWriterOptions writer;
  if (flags.message == "flaser") {
    writer.laser_message = sim::CarmenLaserMessage::kFlaser;
  } else if (flags.message != "robotlaser1") {
    return absl::InvalidArgumentError(
        absl::StrCat("--message: expected robotlaser1 or flaser, got '", flags.message, "'"));
  }
  absl::StatusOr<sim::SimWorld> world = LoadWorld(flags);
  if (!world.ok()) return world.status();
  absl::StatusOr<sim::RobotSimulatorOptions> options = SimulatorOptions(flags);
  if (!options.ok()) return options.status();
  absl::StatusOr<sim::SimulationResult> run =
      sim::SimulateRun(world->world, world->start, world->route, *options);
  if (!run.ok()) return run.status();
  writer.comment = absl::StrCat("world ", flags.world, " seed ", flags.seed);
  if (absl::Status s = sim::WriteSimulatedLog(*run, flags.out, writer); !s.ok()) return s;

  nlohmann::json out;
  out["log"] = flags.out;
  out["truth"] = flags.out + ".truth";
  out["world"] = flags.world;
  out["seed"] = flags.seed;
  out["scans"] = run->scans.size();
  out["odometry"] = run->odometry.size();
  out["distance_m"] = run->distance_m;
  out["seconds"] = run->duration_s;
  out["route_completed"] = run->route_completed;
  out["waypoints"] = world->route.size();
  out["waypoints_reached"] = run->waypoints_reached;
  out["seconds_wall"] =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - wall_start).count();
  PrintJsonResult(out);
  return absl::OkStatus();
}

absl::Status RunSimWorlds() {
  nlohmann::json worlds = nlohmann::json::array();
  for (const sim::BuiltinWorldInfo& info : sim::BuiltinWorlds()) {
    absl::StatusOr<sim::SimWorld> w = sim::MakeBuiltinWorld(info.name, 1);
    if (!w.ok()) return w.status();
    const Eigen::Vector2d size = w->world.max_m() - w->world.min_m();
    nlohmann::json entry;
    entry["name"] = info.name;
    entry["description"] = info.description;
    entry["size_m"] = {size.x(), size.y()};
    entry["start"] = {w->start.x(), w->start.y(), w->start.theta()};
    entry["waypoints"] = w->route.size();
    entry["route_length_m"] = sim::RouteLength(*w);
    worlds.push_back(std::move(entry));
  }
  nlohmann::json out;
  out["worlds"] = std::move(worlds);
  PrintJsonResult(out);
  return absl::OkStatus();
}

ADIT_CLI_COMMAND([](CLI::App& root) {
  CLI::App* sim = Subcommand(root, "sim", "Simulated worlds, robots and sensors");
  CLI::App* worlds = sim->add_subcommand("worlds", "List the built-in worlds (JSON)");
  SetRunner(worlds, []() { return RunSimWorlds(); });

  CLI::App* cmd = sim->add_subcommand(
      "run",
      "Drive a simulated robot along a world's waypoint route; write a CARMEN log and its ground "
      "truth (LOG.truth: 'timestamp x y theta' of the laser per scan)");
  auto f = std::make_shared<SimRunFlags>();
  cmd->add_option("--world", f->world, "built-in world name (see 'adit sim worlds') or a MAP.yaml")
      ->required();
  cmd->add_option("--seed", f->seed, "seed of the world's features and of every noise")->capture_default_str();
  cmd->add_option("--duration-s", f->duration_s,
                  "stop after this many simulated seconds (default: when the route is done)");
  cmd->add_option("--out", f->out, "CARMEN log to write (gzip when it ends in .gz); LOG.truth beside it")
      ->required();
  cmd->add_option("--waypoints", f->waypoints,
                  "route 'x,y;x,y;...' in metres (required for a MAP.yaml world, whose robot starts "
                  "at the first waypoint facing the second; replaces a built-in route)");
  cmd->add_option("--start", f->start, "start pose 'x,y,theta_deg' (default: the world's)");
  cmd->add_option("--message", f->message,
                  "laser message: robotlaser1 (carries any laser offset) or flaser (offset along x "
                  "only, as PARAM robot_frontlaser_offset)")
      ->capture_default_str();
  cmd->add_option("--beams", f->beams, "laser beams")->capture_default_str();
  cmd->add_option("--fov-deg", f->fov_deg, "laser field of view (deg)")->capture_default_str();
  cmd->add_option("--max-range", f->max_range_m, "laser max range (m)")->capture_default_str();
  cmd->add_option("--laser-rate", f->laser_rate_hz, "laser scans per second")->capture_default_str();
  cmd->add_option("--range-noise", f->range_noise_m, "range noise sigma (m)")->capture_default_str();
  cmd->add_option("--p-dropout", f->p_dropout, "probability of a dropout (reading 0) per beam")
      ->capture_default_str();
  cmd->add_option("--p-max-range", f->p_max_range, "probability of a spurious max-range reading per beam")
      ->capture_default_str();
  cmd->add_option("--p-spurious", f->p_spurious,
                  "probability of a spurious long return (uniform up to max range) per beam")
      ->capture_default_str();
  cmd->add_option("--laser-offset", f->laser_offset, "laser mount on the robot 'x,y,theta_deg'")
      ->capture_default_str();
  cmd->add_option("--odom-alpha", f->odom_alpha,
                  "odometry motion-model noise 'a1,a2,a3,a4' (Thrun et al. Table 5.6, variances; "
                  "default 0.02,0.002,0.01,0.0001 per reading at 20 Hz)");
  cmd->add_option("--odom-scale", f->odom_scale, "systematic odometry translation scale")
      ->capture_default_str();
  cmd->add_option("--odom-drift", f->odom_drift_deg_per_m,
                  "systematic odometry heading drift (deg per metre, counter-clockwise)")
      ->capture_default_str();
  cmd->add_option("--speed", f->speed_mps, "robot top speed (m/s)")->capture_default_str();
  cmd->add_option("--max-turn", f->max_turn_deg_s, "robot top turn rate (deg/s)")->capture_default_str();
  SetRunner(cmd, [f]() { return RunSimRun(*f); });
});

}  // namespace
}  // namespace adit::cli
