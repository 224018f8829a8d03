// Writes a simulated run as a CARMEN log that core::CarmenReader reads like a real one, and its
// ground truth beside it (docs/design.md: LOG.truth, one line per laser scan `timestamp x y theta`,
// the laser's true pose in the world frame: the frame of `adit run`'s trajectory.txt).
//
// Log contents, in time order (a scan and the odometry reading of the same instant: ODOM first):
//   # comment lines naming the generator;
//   PARAM laser_front_laser_max_range / _fov / _resolution, robot_frontlaser_offset;
//   ODOM x y theta tv rv accel ipc_timestamp host logger_timestamp;
//   ROBOTLASER1 (default): laser_type 0, start_angle, fov, resolution, max_range, accuracy 0.01,
//     remission_mode 0, ranges, 0 remissions, laser pose (odometry · base_from_laser), robot
//     (odometry) pose, tv, rv, 0 0 0 safety/turn fields — the full mount offset round-trips;
//   or FLASER n ranges laser_pose odom_pose: then only a mount offset along x can be expressed
//     (PARAM robot_frontlaser_offset, the laser pose logged equal to the odometry as CARMEN's
//     own logs do); any other offset is InvalidArgument.
// Ranges with 3 decimals (1 mm), poses with 6 (core/carmen_line.h's convention), timestamps with
// 6. `.gz` paths are written gzip-compressed. Files are written atomically.
// Thread-safety: pure functions.
#pragma once

#include <string>

#include "absl/status/status.h"
#include "sim/robot_simulator.h"

namespace adit::sim {

enum class CarmenLaserMessage { kRobotLaser1, kFlaser };

struct CarmenLogWriterOptions {
  CarmenLaserMessage laser_message = CarmenLaserMessage::kRobotLaser1;
  std::string host = "adit-sim";
  std::string comment;  // one extra "# ..." line (e.g. the world, seed and options), optional
};

// The log's text.
absl::StatusOr<std::string> FormatCarmenLog(const SimulationResult& result,
                                            const CarmenLogWriterOptions& options = {});
// Writes `log_path` and `log_path + ".truth"`.
absl::Status WriteSimulatedLog(const SimulationResult& result, const std::string& log_path,
                               const CarmenLogWriterOptions& options = {});

}  // namespace adit::sim
