#include "sim/waypoint_follower.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"

namespace adit::sim {

absl::Status WaypointFollowerOptions::Validate() const {
  for (auto [field, value] : {std::pair{"max_speed_mps", max_speed_mps},
                              {"max_angular_rad_s", max_angular_rad_s},
                              {"max_accel_mps2", max_accel_mps2},
                              {"kp", kp},
                              {"waypoint_tolerance_m", waypoint_tolerance_m}}) {
    if (!(value > 0) || !std::isfinite(value)) {
      return absl::InvalidArgumentError(
          absl::StrCat("follower: ", field, " must be > 0, got ", value));
    }
  }
  if (!(kd >= 0))
    return absl::InvalidArgumentError(absl::StrCat("follower: kd must be >= 0, got ", kd));
  return absl::OkStatus();
}

WaypointFollower::WaypointFollower(const WaypointFollowerOptions& options,
                                   std::vector<Eigen::Vector2d> waypoints)
    : options_(options), waypoints_(std::move(waypoints)) {}

void WaypointFollower::SetWaypoints(std::vector<Eigen::Vector2d> waypoints,
                                    std::optional<double> final_heading_rad) {
  waypoints_ = std::move(waypoints);
  final_heading_rad_ = final_heading_rad;
  next_ = 0;
  has_previous_error_ = false;
}

VelocityCommand WaypointFollower::Update(const core::Pose2& pose, double dt_s) {
  while (next_ < waypoints_.size() &&
         (waypoints_[next_] - pose.translation()).norm() < options_.waypoint_tolerance_m) {
    ++next_;
    has_previous_error_ = false;  // a new target: no derivative kick from the bearing jump
  }
  if (next_ >= waypoints_.size()) {
    v_mps_ = 0;
    if (!final_heading_rad_) return {};
    // Turn in place to the final heading, then done.
    const double error = core::NormalizeAngle(*final_heading_rad_ - pose.theta());
    if (std::abs(error) < kHeadingToleranceRad) {
      final_heading_rad_.reset();
      return {};
    }
    VelocityCommand turn;
    turn.omega_rad_s =
        std::clamp(options_.kp * error, -options_.max_angular_rad_s, options_.max_angular_rad_s);
    return turn;
  }
  const Eigen::Vector2d to = waypoints_[next_] - pose.translation();
  const double error = core::NormalizeAngle(std::atan2(to.y(), to.x()) - pose.theta());
  const double derivative = has_previous_error_ && dt_s > 0
                                ? core::NormalizeAngle(error - previous_error_rad_) / dt_s
                                : 0.0;
  previous_error_rad_ = error;
  has_previous_error_ = true;
  VelocityCommand command;
  command.omega_rad_s = std::clamp(options_.kp * error + options_.kd * derivative,
                                   -options_.max_angular_rad_s, options_.max_angular_rad_s);
  double v = options_.max_speed_mps * std::max(0.0, std::cos(error));
  if (next_ + 1 == waypoints_.size()) {
    // Arrive at the last waypoint at walking pace rather than overshoot it: v ≤ sqrt(2 a d).
    v = std::min(v, std::sqrt(2 * options_.max_accel_mps2 * to.norm()));
  }
  const double dv = options_.max_accel_mps2 * dt_s;
  v_mps_ = std::clamp(v, v_mps_ - dv, v_mps_ + dv);
  command.v_mps = v_mps_;
  return command;
}

core::Pose2 UnicycleIncrement(const VelocityCommand& c, double dt_s) {
  const double dtheta = c.omega_rad_s * dt_s;
  if (std::abs(dtheta) < 1e-9) return core::Pose2(c.v_mps * dt_s, 0, dtheta);
  const double r = c.v_mps / c.omega_rad_s;
  return core::Pose2(r * std::sin(dtheta), r * (1 - std::cos(dtheta)), dtheta);
}

}  // namespace adit::sim
