// Reader for CARMEN logs (.clf / .log, plain or gzip): FLASER, RLASER, ROBOTLASER1/2, ODOM and
// PARAM messages, streamed one record at a time (CarmenReader) or all at once (ReadCarmenLog).
//
// Message formats (whitespace separated; every message ends "ipc_timestamp hostname logger_timestamp"):
//   FLASER n r1..rn x y theta odom_x odom_y odom_theta ...       (RLASER: same, rear laser)
//     x y theta is the LASER pose in the odometry frame, odom_* the robot base (raw odometry).
//   ROBOTLASER1 laser_type start_angle field_of_view angular_resolution maximum_range accuracy
//     remission_mode num_readings [ranges] num_remissions [remissions] laser_x laser_y laser_theta
//     robot_x robot_y robot_theta laser_tv laser_rv forward_safety_dist side_safety_dist
//     turn_axis ...                                               (ROBOTLASER2: same, rear laser)
//   ODOM x y theta tv rv accel ...
//   PARAM key value ...
// Comments (#), SYNC, TRUEPOS, NEFF and blank lines are skipped; other message types are skipped
// and counted per type.
//
// Beam geometry. ROBOTLASER*: angle_min = start_angle, increment = angular_resolution (from the
// message). FLASER/RLASER carry no field of view; it comes from PARAM when present
// (laser_{front,rear}_laser_fov and/or laser_{front,rear}_laser_resolution, in degrees), otherwise
// from the 180° convention of the Freiburg benchmark: angle_min = -fov/2 with
//   increment = fov / n       when n is even (180 beams -> 1°, 360 -> 0.5°; beams -90° .. 89°),
//   increment = fov / (n - 1) when n is odd  (181 beams -> 1°, 361 -> 0.5°; beams -90° .. +90°).
// With only a PARAM resolution r: increment = r, angle_min = -(n - 1) r / 2.
//
// Mount offset. base_from_laser = odom_pose⁻¹ · laser_pose. When the logged laser pose equals the
// odometry pose but PARAM robot_frontlaser_offset (rearlaser for RLASER/ROBOTLASER2) is non-zero,
// the offset (metres along the heading) is applied: laser_pose = odom_pose · (offset, 0, 0).
//
// Max range (LaserScan::max_range_m = readings at or above it are "no return"): ROBOTLASER* from
// the message; FLASER/RLASER from CarmenReaderOptions::max_range_m if > 0, else from PARAM
// (laser_{front,rear}_laser_max_range, robot_{front,rear}_laser_max), else 0 = unknown in the
// streaming reader. ReadCarmenLog then infers it from the log (see InferMaxRange).
//
// Time: each scan keeps its own ipc_timestamp as time_s (never reordered or rewritten: intel's
// run backwards 631 times); LaserScan::sequence is the scan's 0-based index in file order within
// its stream (front or rear).
//
// Ranges (core/text_fields.h; finite is not enough: a 1e308 m mount offset made the scan
// matcher's grid interpolation NaN and `adit run` die with std::bad_alloc). Every number read is
// within the range a real robot logs, else its line is malformed with the field named:
//   poses x, y (laser, odometry, robot)   |v| <= 1e6 m (the server's max_abs_position_m)
//   headings theta                        |v| <= 1e6 rad
//   timestamps (ipc, logger)              |v| <= 1e10 s
//   readings                              0 <= r <= 1e4 m (and within a float)
//   ROBOTLASER start_angle, field_of_view, angular_resolution   |v| <= 4π rad
//   ROBOTLASER maximum_range              |v| <= 1e4 m (<= 0: unknown)
//   readings and remissions per message   1..100000 and 0..100000
//   numbers the reader does not use (laser_type, accuracy, remission_mode, remissions, tv, rv,
//   accel, laser_tv/rv, safety distances, turn_axis)   |v| <= 1e9
//   PARAM robot_{front,rear}laser_offset  |v| <= 10 m
//   PARAM laser_{front,rear}_laser_fov, _resolution    |v| <= 720 deg
//   PARAM laser_{front,rear}_laser_max_range, robot_{front,rear}_laser_max   |v| <= 1e4 m
// (a PARAM line of those keys must hold a number; other PARAM values are kept as text).
//
// Errors: a malformed line (wrong field count, non-number, NaN/inf, a number outside its range,
// a negative range, truncated) is skipped with a warning "PATH:LINE: reason" (the first
// max_warnings kept, all counted), e.g. "log.clf:3: PARAM robot_frontlaser_offset '-1e308' is
// outside [-10, 10] m" or "log.clf:9: FLASER: field 185 (odom_x) '1e308' is outside [-1000000,
// 1000000] m"; with strict = true the first one is returned as InvalidArgument instead. A
// malformed PARAM line is not applied. A missing file is NotFound.
// Thread-safety: a CarmenReader is used by one thread; ReadCarmenLog is reentrant.
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "core/laser_scan.h"
#include "core/line_reader.h"
#include "core/pose2.h"

namespace adit::core {

struct CarmenReaderOptions {
  bool strict = false;       // first malformed line -> error instead of warning
  int max_warnings = 20;     // warnings kept verbatim (all are counted)
  double max_range_m = 0;    // > 0: override every scan's max range (FLASER/RLASER and ROBOTLASER)
  // ReadCarmenLog only: infer the no-return value from the data for scans with unknown max range.
  bool infer_max_range = true;
};

// One ODOM message.
struct OdometryReading {
  double time_s = 0;       // ipc_timestamp
  int64_t sequence = 0;    // 0-based index among ODOM messages in file order
  Pose2 pose;              // robot base in the odometry frame
  double tv_mps = 0;       // translational velocity
  double rv_radps = 0;     // rotational velocity
  double accel_mps2 = 0;
};

enum class CarmenLaser { kFront, kRear };

struct CarmenRecord {
  enum class Type { kLaser, kOdometry, kParam };
  Type type = Type::kLaser;
  int64_t line = 0;           // 1-based line number in the file
  std::string message;        // "FLASER", "RLASER", "ROBOTLASER1", "ODOM", "PARAM", ...
  CarmenLaser laser = CarmenLaser::kFront;  // for kLaser
  LaserScan scan;             // for kLaser
  OdometryReading odometry;   // for kOdometry
  std::string param_key, param_value;  // for kParam
};

struct CarmenReadStats {
  int64_t lines = 0;
  int64_t front_scans = 0;    // FLASER + ROBOTLASER1
  int64_t rear_scans = 0;     // RLASER + ROBOTLASER2
  int64_t odometry = 0;
  int64_t params = 0;
  int64_t skipped = 0;        // comments, blank lines, SYNC, TRUEPOS, NEFF
  int64_t malformed = 0;      // lines skipped with a warning
  int64_t unknown = 0;        // lines of unknown message types
  std::map<std::string, int64_t> unknown_types;  // per message name
  std::vector<std::string> warnings;              // first max_warnings "PATH:LINE: reason"
};

class CarmenReader {
 public:
  static absl::StatusOr<std::unique_ptr<CarmenReader>> Open(const std::string& path,
                                                           const CarmenReaderOptions& options = {});
  // The bytes of such a file in memory (plain or gzip); `name` stands for the path in messages.
  static std::unique_ptr<CarmenReader> FromBytes(std::string name, std::string bytes,
                                                 const CarmenReaderOptions& options = {});

  // Reads the next record. Returns false at end of file; an error for I/O failures and (strict)
  // malformed lines. Malformed lines in non-strict mode are skipped (see stats().warnings).
  absl::StatusOr<bool> Next(CarmenRecord* record);

  const CarmenReadStats& stats() const { return stats_; }
  // All PARAM values seen so far (the last value of a key wins).
  const std::map<std::string, std::string>& params() const { return params_; }
  const std::string& path() const { return lines_->path(); }

 private:
  CarmenReader(std::unique_ptr<LineReader> lines, const CarmenReaderOptions& options)
      : lines_(std::move(lines)), options_(options) {}
  // Parses the current line into `record`: true if it is a record, false if skipped; an error
  // when malformed.
  absl::StatusOr<bool> ParseLine(std::string_view line, CarmenRecord* record);
  absl::Status ParseFlaser(const std::vector<std::string_view>& tok, CarmenRecord* record);
  absl::Status ParseRobotLaser(const std::vector<std::string_view>& tok, CarmenRecord* record);
  absl::Status ParseOdom(const std::vector<std::string_view>& tok, CarmenRecord* record);
  double ParamDouble(const std::string& key, double fallback) const;
  void ApplyMountOffset(CarmenLaser laser, LaserScan* scan) const;

  std::unique_ptr<LineReader> lines_;
  CarmenReaderOptions options_;
  CarmenReadStats stats_;
  std::map<std::string, std::string> params_;
  std::vector<std::string_view> tokens_;  // ParseLine's fields of the current line (reused)
};

// The whole log in memory.
struct CarmenLog {
  std::vector<LaserScan> scans;        // front laser (FLASER, ROBOTLASER1), file order
  std::vector<LaserScan> rear_scans;   // rear laser (RLASER, ROBOTLASER2), file order
  std::vector<OdometryReading> odometry;
  // 1-based line number of each record in the file, parallel to scans, rear_scans and odometry:
  // the file order across the three streams (timestamps run backwards in some logs).
  std::vector<int64_t> scan_lines, rear_scan_lines, odometry_lines;
  std::map<std::string, std::string> params;
  CarmenReadStats stats;
  double inferred_max_range_m = 0;     // front stream max range inferred from the data (0: none)
};

// Reads every record. Scans without a known max range (FLASER/RLASER without PARAM or option)
// get one inferred from the log per stream with InferMaxRange; if none is found, their
// max_range_m stays 0 (unknown: every reading is a return).
absl::StatusOr<CarmenLog> ReadCarmenLog(const std::string& path,
                                        const CarmenReaderOptions& options = {});
// The same over the bytes of a log file in memory; `name` stands for the path in messages.
absl::StatusOr<CarmenLog> ReadCarmenLogBytes(std::string name, std::string bytes,
                                             const CarmenReaderOptions& options = {});

// Finds the "no return" reading of a laser: the largest reading value v, when it repeats
// exactly in at least max(5, 0.05 % of all beams) beams and at least 5 times as often as the
// next lower distinct value (real far returns are spread, the no-return value is one repeated
// number: 81.83 on intel, 50.00 on aces). Returns the threshold max_range_m = v - 0.005 m (half
// the logs' 1 cm quantisation, so v itself counts as "no return"), or 0 when there is none.
double InferMaxRange(const std::vector<LaserScan>& scans);

}  // namespace adit::core
