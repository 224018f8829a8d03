// A simulated robot run: a differential-drive robot follows a waypoint route through a World
// (WaypointFollower, at control_rate_hz), its wheel odometry is sampled at odometry_rate_hz
// (OdometryModel: true increment between readings in, noisy pose out) and its laser at
// laser_rate_hz (LaserModel, mounted at base_from_laser). Every measurement carries its ground
// truth. The robot first stands still for initial_wait_s (so the first submap has content), the
// run ends when the route is done (after final_wait_s standing) or at max_duration_s.
// Timestamps start at start_time_s and are rounded to microseconds (what a CARMEN log keeps), so
// the truth file and a log's reader agree on them exactly. Seeds: the laser and the odometry
// draw from their own options' seeds (SetSeed derives both from one).
// A run fails with InvalidArgument when an option is invalid or the robot's true position enters
// an occupied cell (the route crosses a wall).
// RobotSimulator is the same run one control period at a time, for a closed loop (an explorer
// that gives the robot a new route while it drives); SimulateRun is a RobotSimulator driven
// along one route, so both give the same measurements for the same seed and route.
// Thread-safety: SimulateRun is reentrant; a RobotSimulator is used by one thread.
#pragma once

#include <cstdint>
#include <optional>
#include <vector>

#include <Eigen/Core>

#include "absl/status/statusor.h"
#include "core/carmen_reader.h"
#include "core/laser_scan.h"
#include "core/pose2.h"
#include "sim/laser_model.h"
#include "sim/odometry_model.h"
#include "sim/waypoint_follower.h"
#include "sim/world.h"

namespace adit::sim {

// The simulator's laser: 181 beams over 180° (1° apart, end beams at ±90°, a SICK LMS 200 as on
// the Freiburg robots), 30 m max range, 1 cm range noise.
LaserModelOptions DefaultSimulatorLaser();

struct RobotSimulatorOptions {
  // Rates are rounded to a whole number of control periods (100 Hz: 20 Hz = every 5th step).
  double control_rate_hz = 100.0;
  double odometry_rate_hz = 20.0;  // ODOM messages
  double laser_rate_hz = 5.0;      // laser scans (each also gets an odometry reading)
  double initial_wait_s = 2.0;
  double final_wait_s = 1.0;
  double max_duration_s = 3600.0;
  double start_time_s = 1000.0;
  core::Pose2 base_from_laser;  // laser mount offset
  LaserModelOptions laser = DefaultSimulatorLaser();
  // A safety stop, as on a real base (0: off, the default; `adit explore` uses one): forward
  // motion is cut when the truth has an obstacle within this distance ahead (rays at 0 and
  // ±20° from the heading); turning in place stays allowed. Counted in safety_stops().
  double stop_distance_m = 0;
  OdometryModelOptions odometry;
  WaypointFollowerOptions follower;

  // laser.seed = seed, odometry.seed = a different stream derived from seed.
  void SetSeed(uint64_t seed);
  absl::Status Validate() const;
};

struct SimulatedScan {
  core::LaserScan scan;        // ranges, noisy odometry (odom_pose, laser_pose), mount offset
  core::Pose2 map_from_base;   // ground truth of the robot base
  core::Pose2 map_from_laser;  // ground truth of the laser (map_from_base · base_from_laser)
};

struct SimulatedOdometry {
  core::OdometryReading reading;  // noisy pose and the commanded velocities
  core::Pose2 map_from_base;      // ground truth
};

struct SimulationResult {
  std::vector<SimulatedScan> scans;
  std::vector<SimulatedOdometry> odometry;
  double distance_m = 0;  // true distance driven
  double duration_s = 0;  // simulated time from the first to the last step
  bool route_completed = false;
  size_t waypoints_reached = 0;
};

class RobotSimulator {
 public:
  // `world` must outlive the simulator. Errors: invalid options, a start inside an obstacle.
  static absl::StatusOr<RobotSimulator> Create(const World* world, const core::Pose2& start,
                                               const RobotSimulatorOptions& options);

  // The measurements due at the current step (odometry and/or a scan), appended to `out`.
  void Measure(SimulationResult* out);
  // Moves one control period: standing during initial_wait_s, then following the route.
  // InvalidArgument when the robot's true position enters an occupied cell.
  absl::Status Move(SimulationResult* out);
  void SetRoute(std::vector<Eigen::Vector2d> route, std::optional<double> final_heading_rad = {}) {
    follower_.SetWaypoints(std::move(route), final_heading_rad);
  }

  bool route_done() const { return follower_.done(); }
  size_t next_waypoint() const { return follower_.next_waypoint(); }
  bool waiting() const { return step_ < wait_steps_; }    // still in initial_wait_s
  int64_t safety_stops() const { return safety_stops_; }  // control periods cut by the stop
  int64_t step() const { return step_; }
  double time_s() const;  // of the current step
  double elapsed_s() const { return double(step_) * dt_; }
  const core::Pose2& truth() const { return truth_; }
  const core::Pose2& odometry() const { return odometry_.pose(); }
  const RobotSimulatorOptions& options() const { return options_; }

 private:
  RobotSimulator(const World* world, const core::Pose2& start,
                 const RobotSimulatorOptions& options);

  const World* world_;
  RobotSimulatorOptions options_;
  double dt_;
  int64_t odom_every_, laser_every_, wait_steps_;
  LaserModel laser_;
  OdometryModel odometry_;
  WaypointFollower follower_;
  core::Pose2 truth_, truth_at_last_odometry_;
  VelocityCommand command_;
  int64_t step_ = 0;
  int64_t safety_stops_ = 0;
};

// `start`: the robot's true initial pose, which is also the odometry frame's origin pose (the
// odometry starts at the truth).
absl::StatusOr<SimulationResult> SimulateRun(const World& world, const core::Pose2& start,
                                             const std::vector<Eigen::Vector2d>& route,
                                             const RobotSimulatorOptions& options);

// The ground-truth laser poses of the scans, with their timestamps (LOG.truth's contents).
std::vector<core::TimedPose2> LaserTruth(const SimulationResult& result);

}  // namespace adit::sim
