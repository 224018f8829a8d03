// Trajectory files, one line per laser scan:
//   per-scan text  `timestamp x y theta`                (docs/design.md's trajectory.txt)
//   TUM            `timestamp x y z qx qy qz qw`        (z = 0, rotation about +z only)
// Numbers are written with 17 significant digits (lossless for doubles). Readers accept plain
// or .gz files, skip blank lines and '#' comments, and report a malformed line as
// InvalidArgument "PATH:LINE: reason", a number outside its range included (core/text_fields.h:
// timestamp within ±1e10 s, x, y, z within ±1e6 m, theta within ±1e6 rad, quaternion components
// within ±1e6). The TUM reader keeps the yaw only.
// Thread-safety: pure functions.
#pragma once

#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "core/pose2.h"

namespace adit::core {

std::string FormatTrajectoryText(const std::vector<TimedPose2>& trajectory);
std::string FormatTrajectoryTum(const std::vector<TimedPose2>& trajectory);

// Written atomically (temporary file + rename); gzip when the path ends in ".gz".
absl::Status WriteTrajectoryText(const std::string& path, const std::vector<TimedPose2>& trajectory);
absl::Status WriteTrajectoryTum(const std::string& path, const std::vector<TimedPose2>& trajectory);

absl::StatusOr<std::vector<TimedPose2>> ReadTrajectoryText(const std::string& path);
absl::StatusOr<std::vector<TimedPose2>> ReadTrajectoryTum(const std::string& path);

// Either format, chosen by the number of fields of the first data line (4: text, 8: TUM).
absl::StatusOr<std::vector<TimedPose2>> ReadTrajectory(const std::string& path);

}  // namespace adit::core
