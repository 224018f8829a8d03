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
                          {"odometry_rate_hz", odometry_rate_hz},
                          {"laser_rate_hz", laser_rate_hz},
                          {"max_duration_s", max_duration_s}}) {
    if (absl::Status s = positive(field, v); !s.ok()) return s;
  }
  if (odometry_rate_hz > control_rate_hz || laser_rate_hz > control_rate_hz) {
    return absl::InvalidArgumentError(
        "sim: odometry and laser rates must not exceed control_rate_hz");
  }
  if (!(stop_distance_m >= 0 && stop_distance_m <= 5)) {
    return absl::InvalidArgumentError(
        absl::StrCat("sim: stop_distance_m must be in [0, 5], got ", stop_distance_m));
  }
  if (!(initial_wait_s >= 0) || !(final_wait_s >= 0) || !std::isfinite(start_time_s)) {
    return absl::InvalidArgumentError(
        "sim: initial_wait_s, final_wait_s must be >= 0, start_time_s finite");
  }
  if (absl::Status s = laser.Validate(); !s.ok()) return s;
  if (absl::Status s = odometry.Validate(); !s.ok()) return s;
  return follower.Validate();
}

RobotSimulator::RobotSimulator(const World* world, const core::Pose2& start,
                               const RobotSimulatorOptions& options)
    : world_(world),
      options_(options),
      dt_(1.0 / options.control_rate_hz),
      odom_every_(PeriodSteps(options.control_rate_hz, options.odometry_rate_hz)),
      laser_every_(PeriodSteps(options.control_rate_hz, options.laser_rate_hz)),
      wait_steps_(int64_t(std::llround(options.initial_wait_s / dt_))),
      laser_(options.laser),
      odometry_(options.odometry, start),
      follower_(options.follower, {}),
      truth_(start),
      truth_at_last_odometry_(start) {}

absl::StatusOr<RobotSimulator> RobotSimulator::Create(const World* world, const core::Pose2& start,
                                                      const RobotSimulatorOptions& options) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  if (world->IsOccupied(start.translation())) {
    return absl::InvalidArgumentError(
        absl::StrCat("sim: the start (", start.x(), ", ", start.y(), ") is inside an obstacle"));
  }
  return RobotSimulator(world, start, options);
}

double RobotSimulator::time_s() const {
  return RoundToMicroseconds(options_.start_time_s + double(step_) * dt_);
}

void RobotSimulator::Measure(SimulationResult* out) {
  const double t = time_s();
  const bool laser_now = step_ % laser_every_ == 0;
  if (step_ % odom_every_ == 0 || laser_now) {
    odometry_.Step(truth_at_last_odometry_.between(truth_));
    truth_at_last_odometry_ = truth_;
    SimulatedOdometry o;
    o.reading.time_s = t;
    o.reading.sequence = int64_t(out->odometry.size());
    o.reading.pose = odometry_.pose();
    o.reading.tv_mps = command_.v_mps;
    o.reading.rv_radps = command_.omega_rad_s;
    o.map_from_base = truth_;
    out->odometry.push_back(o);
  }
  if (laser_now) {
    SimulatedScan s;
    s.map_from_base = truth_;
    s.map_from_laser = truth_ * options_.base_from_laser;
    s.scan = laser_.Scan(*world_, s.map_from_laser, odometry_.pose(), t);
    s.scan.odom_pose = odometry_.pose();
    s.scan.base_from_laser = options_.base_from_laser;
    s.scan.laser_pose = odometry_.pose() * options_.base_from_laser;
    out->scans.push_back(std::move(s));
  }
  out->duration_s = double(step_) * dt_;
}

absl::Status RobotSimulator::Move(SimulationResult* out) {
  command_ = step_ < wait_steps_ ? VelocityCommand{} : follower_.Update(truth_, dt_);
  if (options_.stop_distance_m > 0 && command_.v_mps > 0) {
    const double reach = options_.stop_distance_m + command_.v_mps * dt_;
    for (double off : {0.0, 0.35, -0.35}) {
      if (world_->CastRay(truth_.translation(), truth_.theta() + off, reach) < reach) {
        command_.v_mps = 0;
        ++safety_stops_;
        break;
      }
    }
  }
  const core::Pose2 increment = UnicycleIncrement(command_, dt_);
  truth_ = truth_ * increment;
  out->distance_m += increment.translation().norm();
  ++step_;
  if (world_->IsOccupied(truth_.translation())) {
    return absl::InvalidArgumentError(
        absl::StrCat("sim: the robot hit an obstacle at (", truth_.x(), ", ", truth_.y(),
                     ") at t = ", double(step_) * dt_, " s, heading for waypoint ",
                     follower_.next_waypoint(), ": does the route cross a wall?"));
  }
  return absl::OkStatus();
}

absl::StatusOr<SimulationResult> SimulateRun(const World& world, const core::Pose2& start,
                                             const std::vector<Eigen::Vector2d>& route,
                                             const RobotSimulatorOptions& options) {
  absl::StatusOr<RobotSimulator> sim = RobotSimulator::Create(&world, start, options);
  if (!sim.ok()) return sim.status();
  sim->SetRoute(route);
  const double dt = 1.0 / options.control_rate_hz;
  const int64_t final_steps = int64_t(std::llround(options.final_wait_s / dt));
  const int64_t max_steps = int64_t(std::floor(options.max_duration_s / dt + 1e-6));
  SimulationResult result;
  int64_t done_at = -1;
  for (int64_t step = 0; step <= max_steps; ++step) {
    sim->Measure(&result);
    if (done_at >= 0 && step - done_at >= final_steps) break;
    const bool waiting = sim->waiting();
    if (absl::Status s = sim->Move(&result); !s.ok()) return s;
    if (!waiting && sim->route_done() && done_at < 0) done_at = step;
  }
  result.route_completed = sim->route_done();
  result.waypoints_reached = sim->next_waypoint();
  return result;
}

std::vector<core::TimedPose2> LaserTruth(const SimulationResult& result) {
  std::vector<core::TimedPose2> out;
  out.reserve(result.scans.size());
  for (const SimulatedScan& s : result.scans) out.push_back({s.scan.time_s, s.map_from_laser});
  return out;
}

}  // namespace adit::sim
