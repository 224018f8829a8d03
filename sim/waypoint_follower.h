// A differential-drive robot following a waypoint path with a PD controller on the heading
// error: ω = kp · e + kd · de/dt (e = bearing to the current waypoint - heading), clamped to
// ±max_angular_rad_s; v = max_speed_mps · max(0, cos e) (slows for sharp turns, turns in place
// when the waypoint is behind), slowed near the last waypoint, and rate-limited by max_accel_mps2.
// A waypoint counts as reached within waypoint_tolerance_m; the path is done at the last one.
// Kinematics: the unicycle model integrated exactly over each control period (arcs).
// Thread-safety: one thread at a time.
#pragma once

#include <cstddef>
#include <optional>
#include <vector>

#include <Eigen/Core>

#include "absl/status/status.h"
#include "core/pose2.h"

namespace adit::sim {

struct WaypointFollowerOptions {
  double max_speed_mps = 0.5;
  double max_angular_rad_s = 1.0;
  double max_accel_mps2 = 0.5;
  double kp = 2.0;
  double kd = 0.2;
  double waypoint_tolerance_m = 0.25;
  absl::Status Validate() const;
};

struct VelocityCommand {
  double v_mps = 0;
  double omega_rad_s = 0;
};

class WaypointFollower {
 public:
  WaypointFollower(const WaypointFollowerOptions& options, std::vector<Eigen::Vector2d> waypoints);

  // The command for the next `dt_s` seconds from the robot's true pose (advances past reached
  // waypoints first). Zero once done().
  VelocityCommand Update(const core::Pose2& pose, double dt_s);
  // A new path from the robot's current state (its speed is kept: no stop between routes); with
  // a final heading, the robot turns in place to it (within 0.1 rad) after the last waypoint.
  void SetWaypoints(std::vector<Eigen::Vector2d> waypoints,
                    std::optional<double> final_heading_rad = std::nullopt);
  bool done() const { return next_ >= waypoints_.size() && !final_heading_rad_; }
  size_t next_waypoint() const { return next_; }

 private:
  WaypointFollowerOptions options_;
  static constexpr double kHeadingToleranceRad = 0.1;
  std::vector<Eigen::Vector2d> waypoints_;
  std::optional<double> final_heading_rad_;
  size_t next_ = 0;
  double previous_error_rad_ = 0;
  bool has_previous_error_ = false;
  double v_mps_ = 0;
};

// The unicycle moved for dt_s with the command: the increment in the robot's frame.
core::Pose2 UnicycleIncrement(const VelocityCommand& command, double dt_s);

}  // namespace adit::sim
