#include "sim/robot_simulator.h"

#include <cmath>

#include "absl/strings/str_cat.h"

namespace adit::sim {
namespace {

double RoundToMicroseconds(double t_s) { return std::round(t_s * 1e6) / 1e6; }

// Steps of the control period between two events of a rate (at least one).
int64_t PeriodSteps(double control_rate_hz, double rate_hz) {
  return std::max<int64_t>(1, int64_t(std::llround(control_rate_hz / rate_hz)));
}

}  // namespace

LaserModelOptions DefaultSimulatorLaser() {
  LaserModelOptions o;
  o.SetFieldOfView(181, M_PI);
  o.max_range_m = 30.0;
  o.range_noise_sigma_m = 0.01;
  return o;
}

void RobotSimulatorOptions::SetSeed(uint64_t seed) {
  laser.seed = seed;
  odometry.seed = seed * 0x9E3779B97F4A7C15ull + 1;
}

absl::Status RobotSimulatorOptions::Validate() const {
  auto positive = [](const char* field, double v) -> absl::Status {
    if (v > 0 && std::isfinite(v)) return absl::OkStatus();
    return absl::InvalidArgumentError(absl::StrCat("sim: ", field, " must be > 0, got ", v));
  };
  for (auto [field, v] : {std::pair{"control_rate_hz", control_rate_hz},
                          {"odometry_rate_hz", odometry_rate_hz}, {"laser_rate_hz", laser_rate_hz},
                          {"max_duration_s", max_duration_s}}) {
    if (absl::Status s = positive(field, v); !s.ok()) return s;
  }
  if (odometry_rate_hz > control_rate_hz || laser_rate_hz > control_rate_hz) {
    return absl::InvalidArgumentError("sim: odometry and laser rates must not exceed control_rate_hz");
  }
  if (!(initial_wait_s >= 0) || !(final_wait_s >= 0) || !std::isfinite(start_time_s)) {
    return absl::InvalidArgumentError("sim: initial_wait_s, final_wait_s must be >= 0, start_time_s finite");
  }
  if (absl::Status s = laser.Validate(); !s.ok()) return s;
  if (absl::Status s = odometry.Validate(); !s.ok()) return s;
  return follower.Validate();
}

absl::StatusOr<SimulationResult> SimulateRun(const World& world, const core::Pose2& start,
                                             const std::vector<Eigen::Vector2d>& route,
                                             const RobotSimulatorOptions& options) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  if (world.IsOccupied(start.translation())) {
    return absl::InvalidArgumentError(absl::StrCat("sim: the start (", start.x(), ", ", start.y(),
                                                   ") is inside an obstacle"));
  }
  const double dt = 1.0 / options.control_rate_hz;
  const int64_t odom_every = PeriodSteps(options.control_rate_hz, options.odometry_rate_hz);
  const int64_t laser_every = PeriodSteps(options.control_rate_hz, options.laser_rate_hz);
  const int64_t wait_steps = int64_t(std::llround(options.initial_wait_s / dt));
  const int64_t final_steps = int64_t(std::llround(options.final_wait_s / dt));
  const int64_t max_steps = int64_t(std::floor(options.max_duration_s / dt + 1e-6));

  LaserModel laser(options.laser);
  OdometryModel odometry(options.odometry, start);
  WaypointFollower follower(options.follower, route);
  SimulationResult result;
  core::Pose2 truth = start;
  core::Pose2 truth_at_last_odometry = start;
  VelocityCommand command;
  int64_t done_at = -1;
  for (int64_t step = 0; step <= max_steps; ++step) {
    const double t = RoundToMicroseconds(options.start_time_s + double(step) * dt);
    const bool laser_now = step % laser_every == 0;
    if (step % odom_every == 0 || laser_now) {
      odometry.Step(truth_at_last_odometry.between(truth));
      truth_at_last_odometry = truth;
      SimulatedOdometry o;
      o.reading.time_s = t;
      o.reading.sequence = int64_t(result.odometry.size());
      o.reading.pose = odometry.pose();
      o.reading.tv_mps = command.v_mps;
      o.reading.rv_radps = command.omega_rad_s;
      o.map_from_base = truth;
      result.odometry.push_back(o);
    }
    if (laser_now) {
      SimulatedScan s;
      s.map_from_base = truth;
      s.map_from_laser = truth * options.base_from_laser;
      s.scan = laser.Scan(world, s.map_from_laser, odometry.pose(), t);
      s.scan.odom_pose = odometry.pose();
      s.scan.base_from_laser = options.base_from_laser;
      s.scan.laser_pose = odometry.pose() * options.base_from_laser;
      result.scans.push_back(std::move(s));
    }
    result.duration_s = double(step) * dt;
    if (done_at >= 0 && step - done_at >= final_steps) break;
    command = step < wait_steps ? VelocityCommand{} : follower.Update(truth, dt);
    if (step >= wait_steps && follower.done() && done_at < 0) done_at = step;
    const core::Pose2 increment = UnicycleIncrement(command, dt);
    truth = truth * increment;
    result.distance_m += increment.translation().norm();
    if (world.IsOccupied(truth.translation())) {
      return absl::InvalidArgumentError(absl::StrCat(
          "sim: the robot hit an obstacle at (", truth.x(), ", ", truth.y(), ") at t = ",
          double(step + 1) * dt, " s, heading for waypoint ", follower.next_waypoint(),
          ": does the route cross a wall?"));
    }
  }
  result.route_completed = follower.done();
  result.waypoints_reached = follower.next_waypoint();
  return result;
}

std::vector<core::TimedPose2> LaserTruth(const SimulationResult& result) {
  std::vector<core::TimedPose2> out;
  out.reserve(result.scans.size());
  for (const SimulatedScan& s : result.scans) out.push_back({s.scan.time_s, s.map_from_laser});
  return out;
}

}  // namespace adit::sim
