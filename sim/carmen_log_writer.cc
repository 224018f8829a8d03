#include "sim/carmen_log_writer.h"

#include <cmath>
#include <cstdio>
#include <numbers>

#include "absl/strings/str_cat.h"
#include "core/line_reader.h"
#include "core/trajectory_io.h"

namespace adit::sim {
namespace {

constexpr double kRadToDeg = 180.0 / std::numbers::pi;

// `decimals` fixed decimals; never "-0.000".
void AppendFixed(double v, int decimals, std::string* out) {
  char buffer[64];
  std::snprintf(buffer, sizeof(buffer), "%.*f", decimals, v);
  std::string_view s(buffer);
  if (s.front() == '-' && s.find_first_not_of("-0.") == std::string_view::npos) s.remove_prefix(1);
  out->append(s);
  out->push_back(' ');
}

void AppendPose(const core::Pose2& p, std::string* out) {
  AppendFixed(p.x(), 6, out);
  AppendFixed(p.y(), 6, out);
  AppendFixed(p.theta(), 6, out);
}

// "ipc_timestamp host logger_timestamp\n".
void AppendStamp(double t_s, const std::string& host, std::string* out) {
  AppendFixed(t_s, 6, out);
  absl::StrAppend(out, host, " ");
  AppendFixed(t_s, 6, out);
  out->back() = '\n';
}

void AppendOdom(const SimulatedOdometry& o, const std::string& host, std::string* out) {
  out->append("ODOM ");
  AppendPose(o.reading.pose, out);
  AppendFixed(o.reading.tv_mps, 6, out);
  AppendFixed(o.reading.rv_radps, 6, out);
  AppendFixed(0.0, 6, out);
  AppendStamp(o.reading.time_s, host, out);
}

void AppendScan(const SimulatedScan& s, const SimulatedOdometry* odometry,
                const CarmenLogWriterOptions& options, std::string* out) {
  const core::LaserScan& scan = s.scan;
  const size_t n = scan.ranges_m.size();
  if (options.laser_message == CarmenLaserMessage::kRobotLaser1) {
    out->append("ROBOTLASER1 0 ");
    AppendFixed(scan.angle_min_rad, 6, out);
    AppendFixed(scan.angle_increment_rad * double(n > 1 ? n - 1 : 0), 6, out);
    AppendFixed(scan.angle_increment_rad, 6, out);
    AppendFixed(scan.max_range_m, 3, out);
    absl::StrAppend(out, "0.01 0 ", n, " ");
    for (float r : scan.ranges_m) AppendFixed(r, 3, out);
    out->append("0 ");
    AppendPose(scan.laser_pose, out);
    AppendPose(scan.odom_pose, out);
    AppendFixed(odometry != nullptr ? odometry->reading.tv_mps : 0.0, 6, out);
    AppendFixed(odometry != nullptr ? odometry->reading.rv_radps : 0.0, 6, out);
    out->append("0 0 0 ");
  } else {
    absl::StrAppend(out, "FLASER ", n, " ");
    for (float r : scan.ranges_m) AppendFixed(r, 3, out);
    AppendPose(scan.odom_pose, out);  // laser pose = odometry; PARAM robot_frontlaser_offset
    AppendPose(scan.odom_pose, out);
  }
  AppendStamp(scan.time_s, options.host, out);
}

}  // namespace

absl::StatusOr<std::string> FormatCarmenLog(const SimulationResult& result,
                                            const CarmenLogWriterOptions& options) {
  if (result.scans.empty()) return absl::InvalidArgumentError("sim: the run has no laser scans");
  const core::LaserScan& first = result.scans.front().scan;
  const core::Pose2& offset = first.base_from_laser;
  if (options.laser_message == CarmenLaserMessage::kFlaser &&
      (std::abs(offset.y()) > 1e-9 || std::abs(offset.theta()) > 1e-9)) {
    return absl::InvalidArgumentError(
        "sim: FLASER can only carry a laser offset along x (PARAM robot_frontlaser_offset); use "
        "ROBOTLASER1 for a lateral or rotated mount");
  }
  std::string out = "# CARMEN log written by adit sim (sim/carmen_log_writer.h)\n";
  if (!options.comment.empty()) absl::StrAppend(&out, "# ", options.comment, "\n");
  // The reader's FLASER geometry from PARAM: angle_min = -fov / 2, increment = resolution.
  const double fov_rad = -2.0 * first.angle_min_rad;
  auto param = [&](const std::string& key, double value, int decimals) {
    absl::StrAppend(&out, "PARAM ", key, " ");
    AppendFixed(value, decimals, &out);
    absl::StrAppend(&out, options.host, " ");  // "PARAM key value host timestamp"
    AppendFixed(first.time_s, 6, &out);
    out.back() = '\n';
  };
  param("laser_front_laser_max_range", first.max_range_m, 3);
  param("laser_front_laser_fov", fov_rad * kRadToDeg, 6);
  param("laser_front_laser_resolution", first.angle_increment_rad * kRadToDeg, 6);
  param("robot_frontlaser_offset", offset.x(), 6);
  // Merge by time; at equal times the odometry reading first.
  size_t o = 0;
  for (const SimulatedScan& s : result.scans) {
    const SimulatedOdometry* same_time = nullptr;
    while (o < result.odometry.size() && result.odometry[o].reading.time_s <= s.scan.time_s) {
      if (result.odometry[o].reading.time_s == s.scan.time_s) same_time = &result.odometry[o];
      AppendOdom(result.odometry[o++], options.host, &out);
    }
    AppendScan(s, same_time, options, &out);
  }
  while (o < result.odometry.size()) AppendOdom(result.odometry[o++], options.host, &out);
  return out;
}

absl::Status WriteSimulatedLog(const SimulationResult& result, const std::string& log_path,
                               const CarmenLogWriterOptions& options) {
  absl::StatusOr<std::string> text = FormatCarmenLog(result, options);
  if (!text.ok()) return text.status();
  if (absl::Status s = core::WriteFileAtomically(log_path, *text); !s.ok()) return s;
  return core::WriteTrajectoryText(log_path + ".truth", LaserTruth(result));
}

}  // namespace adit::sim
