#include "core/carmen_reader.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <limits>
#include <numbers>
#include <span>
#include <unordered_map>

#include "absl/strings/str_cat.h"
#include "core/text_fields.h"

namespace adit::core {
namespace {

constexpr double kDegToRad = std::numbers::pi / 180.0;

// The ranges of the CARMEN fields (besides kPositionRange, kHeadingRange and kTimeRange of
// core/text_fields.h; see the header comment).
constexpr FieldRange kBeamRange{0, 1e4, "m"};          // a laser reading
constexpr FieldRange kMaxRangeRange{-1e4, 1e4, "m"};   // a laser's max range; <= 0: unknown
constexpr FieldRange kMountOffsetRange{-10, 10, "m"};  // PARAM robot_*laser_offset
constexpr FieldRange kBeamAngleRange{-4 * std::numbers::pi, 4 * std::numbers::pi, "rad"};
constexpr FieldRange kParamAngleRange{-720, 720, "deg"};  // PARAM laser_*_laser_fov, _resolution
constexpr FieldRange kAuxiliaryRange{-1e9, 1e9, ""};   // numbers the reader does not use
constexpr FieldRange kAnyFinite{-std::numeric_limits<double>::max(),
                                std::numeric_limits<double>::max(), ""};

// A number field of a message: its name in errors and its range.
struct NumberField {
  const char* name;
  FieldRange range;
};

constexpr NumberField kReading[] = {{"range", kAnyFinite}};  // CheckRange bounds each beam
constexpr NumberField kRemission[] = {{"remission", kAuxiliaryRange}};
// FLASER/RLASER after the readings.
constexpr NumberField kFlaserPoses[] = {
    {"laser_x", kPositionRange}, {"laser_y", kPositionRange}, {"laser_theta", kHeadingRange},
    {"odom_x", kPositionRange},  {"odom_y", kPositionRange},  {"odom_theta", kHeadingRange},
    {"ipc_timestamp", kTimeRange}};
// ROBOTLASER1/2 fields 1..7 and the 12 numbers after the remissions.
constexpr NumberField kRobotLaserHeader[] = {
    {"laser_type", kAuxiliaryRange},      {"start_angle", kBeamAngleRange},
    {"field_of_view", kBeamAngleRange},   {"angular_resolution", kBeamAngleRange},
    {"maximum_range", kMaxRangeRange},    {"accuracy", kAuxiliaryRange},
    {"remission_mode", kAuxiliaryRange}};
constexpr NumberField kRobotLaserPoses[] = {
    {"laser_x", kPositionRange},          {"laser_y", kPositionRange},
    {"laser_theta", kHeadingRange},       {"robot_x", kPositionRange},
    {"robot_y", kPositionRange},          {"robot_theta", kHeadingRange},
    {"laser_tv", kAuxiliaryRange},        {"laser_rv", kAuxiliaryRange},
    {"forward_safety_dist", kAuxiliaryRange}, {"side_safety_dist", kAuxiliaryRange},
    {"turn_axis", kAuxiliaryRange},       {"ipc_timestamp", kTimeRange}};
constexpr NumberField kOdomFields[] = {
    {"x", kPositionRange},   {"y", kPositionRange},     {"theta", kHeadingRange},
    {"tv", kAuxiliaryRange}, {"rv", kAuxiliaryRange},   {"accel", kAuxiliaryRange},
    {"ipc_timestamp", kTimeRange}};

// The PARAM keys the reader reads as numbers, with their ranges.
const FieldRange* NumericParamRange(std::string_view key) {
  static const std::unordered_map<std::string_view, FieldRange> kParams = {
      {"robot_frontlaser_offset", kMountOffsetRange},
      {"robot_rearlaser_offset", kMountOffsetRange},
      {"laser_front_laser_fov", kParamAngleRange},
      {"laser_rear_laser_fov", kParamAngleRange},
      {"laser_front_laser_resolution", kParamAngleRange},
      {"laser_rear_laser_resolution", kParamAngleRange},
      {"laser_front_laser_max_range", kMaxRangeRange},
      {"laser_rear_laser_max_range", kMaxRangeRange},
      {"robot_front_laser_max", kMaxRangeRange},
      {"robot_rear_laser_max", kMaxRangeRange}};
  const auto it = kParams.find(key);
  return it == kParams.end() ? nullptr : &it->second;
}

bool ParseCount(std::string_view s, int64_t* out) {
  const char* end = s.data() + s.size();
  auto [ptr, ec] = std::from_chars(s.data(), end, *out);
  return ec == std::errc() && ptr == end;
}

// Reads tokens [first, first + n) as finite numbers within their fields' ranges: fields[i] for
// token first + i, or fields[0] for all when there is one.
absl::Status ParseNumbers(const std::vector<std::string_view>& tok, size_t first, size_t n,
                          const char* what, std::span<const NumberField> fields,
                          std::vector<double>* out) {
  out->resize(n);
  for (size_t i = 0; i < n; ++i) {
    const std::string_view text = tok[first + i];
    double& v = (*out)[i];
    if (!ParseFiniteDouble(text, &v)) {
      return absl::InvalidArgumentError(absl::StrCat(
          what, ": field ", first + i, " '", std::string(text), "' is not a finite number"));
    }
    const NumberField& field = fields[fields.size() == 1 ? 0 : i];
    if (!InFieldRange(v, field.range)) {
      const absl::Status s = CheckFieldRange(
          v, text, absl::StrCat("field ", first + i, " (", field.name, ")"), field.range);
      return absl::InvalidArgumentError(absl::StrCat(what, ": ", s.message()));
    }
  }
  return absl::OkStatus();
}

// The logger timestamp, the last field of every message.
absl::Status ParseLoggerTimestamp(const std::string& name, std::string_view text) {
  double logger_ts = 0;
  if (!ParseFiniteDouble(text, &logger_ts)) {
    return absl::InvalidArgumentError(absl::StrCat(name, ": bad logger timestamp"));
  }
  const absl::Status s = CheckFieldRange(logger_ts, text, "logger_timestamp", kTimeRange);
  if (!s.ok()) return absl::InvalidArgumentError(absl::StrCat(name, ": ", s.message()));
  return absl::OkStatus();
}

// Ranges are kept as float: a reading beyond float's range (1e39) would become infinity; and a
// reading must be one a laser can return (kBeamRange).
absl::Status CheckRange(const std::string& name, size_t beam, double range_m) {
  if (range_m < 0) {
    return absl::InvalidArgumentError(absl::StrCat(name, ": negative range at beam ", beam));
  }
  if (range_m > double(std::numeric_limits<float>::max())) {
    return absl::InvalidArgumentError(
        absl::StrCat(name, ": range ", range_m, " at beam ", beam, " is beyond a float's range"));
  }
  if (!InFieldRange(range_m, kBeamRange)) {
    const absl::Status s =
        CheckFieldRange(range_m, absl::StrCat("range at beam ", beam), kBeamRange);
    return absl::InvalidArgumentError(absl::StrCat(name, ": ", s.message()));
  }
  return absl::OkStatus();
}

bool SamePose(const Pose2& a, const Pose2& b) {
  return std::abs(a.x() - b.x()) < 1e-9 && std::abs(a.y() - b.y()) < 1e-9 &&
         std::abs(NormalizeAngle(a.theta() - b.theta())) < 1e-9;
}

const char* Side(CarmenLaser laser) { return laser == CarmenLaser::kFront ? "front" : "rear"; }

}  // namespace

absl::StatusOr<std::unique_ptr<CarmenReader>> CarmenReader::Open(const std::string& path,
                                                                 const CarmenReaderOptions& options) {
  auto lines = LineReader::Open(path);
  if (!lines.ok()) return lines.status();
  return std::unique_ptr<CarmenReader>(new CarmenReader(std::move(*lines), options));
}

std::unique_ptr<CarmenReader> CarmenReader::FromBytes(std::string name, std::string bytes,
                                                      const CarmenReaderOptions& options) {
  return std::unique_ptr<CarmenReader>(
      new CarmenReader(LineReader::FromBytes(std::move(name), std::move(bytes)), options));
}

double CarmenReader::ParamDouble(const std::string& key, double fallback) const {
  auto it = params_.find(key);
  if (it == params_.end()) return fallback;
  double v = 0;
  return ParseFiniteDouble(it->second, &v) ? v : fallback;
}

void CarmenReader::ApplyMountOffset(CarmenLaser laser, LaserScan* scan) const {
  const double offset_m = ParamDouble(
      laser == CarmenLaser::kFront ? "robot_frontlaser_offset" : "robot_rearlaser_offset", 0.0);
  if (SamePose(scan->laser_pose, scan->odom_pose)) {
    // Logged laser pose = odometry: the mount offset is the PARAM one (often 0).
    scan->base_from_laser = Pose2(offset_m, 0.0, 0.0);
    if (offset_m != 0.0) scan->laser_pose = scan->odom_pose * scan->base_from_laser;
    return;
  }
  scan->base_from_laser = scan->odom_pose.inverse() * scan->laser_pose;
}

absl::Status CarmenReader::ParseFlaser(const std::vector<std::string_view>& tok,
                                       CarmenRecord* record) {
  const std::string& name = record->message;
  int64_t n = 0;
  if (tok.size() < 2 || !ParseCount(tok[1], &n) || n < 1 || n > 100000) {
    return absl::InvalidArgumentError(absl::StrCat(name, ": bad number of readings"));
  }
  const size_t expected = size_t(n) + 11;
  if (tok.size() != expected) {
    return absl::InvalidArgumentError(absl::StrCat(name, ": expected ", expected, " fields for ", n,
                                                   " readings, got ", tok.size()));
  }
  std::vector<double> ranges, pose;
  if (auto s = ParseNumbers(tok, 2, size_t(n), name.c_str(), kReading, &ranges); !s.ok()) return s;
  if (auto s = ParseNumbers(tok, 2 + size_t(n), 7, name.c_str(), kFlaserPoses, &pose); !s.ok()) {
    return s;
  }
  if (auto s = ParseLoggerTimestamp(name, tok[expected - 1]); !s.ok()) return s;
  LaserScan& scan = record->scan;
  scan.ranges_m.resize(ranges.size());
  for (size_t i = 0; i < ranges.size(); ++i) {
    if (auto s = CheckRange(name, i, ranges[i]); !s.ok()) return s;
    scan.ranges_m[i] = float(ranges[i]);
  }
  scan.laser_pose = Pose2(pose[0], pose[1], pose[2]);
  scan.odom_pose = Pose2(pose[3], pose[4], pose[5]);
  scan.time_s = pose[6];

  const std::string side = Side(record->laser);
  const double fov_deg = ParamDouble(absl::StrCat("laser_", side, "_laser_fov"), 0.0);
  const double res_deg = ParamDouble(absl::StrCat("laser_", side, "_laser_resolution"), 0.0);
  if (res_deg > 0) {
    scan.angle_increment_rad = res_deg * kDegToRad;
    scan.angle_min_rad = fov_deg > 0 ? -0.5 * fov_deg * kDegToRad
                                     : -0.5 * double(n - 1) * scan.angle_increment_rad;
  } else {
    const double fov_rad = (fov_deg > 0 ? fov_deg : 180.0) * kDegToRad;
    const int64_t steps = (n % 2 == 0) ? n : std::max<int64_t>(n - 1, 1);
    scan.angle_increment_rad = fov_rad / double(steps);
    scan.angle_min_rad = -0.5 * fov_rad;
  }
  double max_range = options_.max_range_m;
  if (max_range <= 0) max_range = ParamDouble(absl::StrCat("laser_", side, "_laser_max_range"), 0.0);
  if (max_range <= 0) max_range = ParamDouble(absl::StrCat("robot_", side, "_laser_max"), 0.0);
  scan.max_range_m = std::max(max_range, 0.0);
  ApplyMountOffset(record->laser, &scan);
  return absl::OkStatus();
}

absl::Status CarmenReader::ParseRobotLaser(const std::vector<std::string_view>& tok,
                                           CarmenRecord* record) {
  const std::string& name = record->message;
  // 0 name, 1 laser_type, 2 start_angle, 3 fov, 4 resolution, 5 max_range, 6 accuracy,
  // 7 remission_mode, 8 num_readings, [ranges], num_remissions, [remissions], 11 numbers,
  // ipc_timestamp, host, logger_timestamp.
  if (tok.size() < 9) return absl::InvalidArgumentError(absl::StrCat(name, ": truncated header"));
  int64_t n = 0;
  if (!ParseCount(tok[8], &n) || n < 1 || n > 100000) {
    return absl::InvalidArgumentError(absl::StrCat(name, ": bad number of readings"));
  }
  const size_t rem_index = 9 + size_t(n);
  int64_t m = 0;
  if (tok.size() <= rem_index || !ParseCount(tok[rem_index], &m) || m < 0 || m > 100000) {
    return absl::InvalidArgumentError(absl::StrCat(name, ": truncated or bad number of remissions"));
  }
  const size_t tail = rem_index + 1 + size_t(m);
  const size_t expected = tail + 12 + 2;  // 11 pose/velocity numbers + ipc_timestamp, host, logger
  if (tok.size() != expected) {
    return absl::InvalidArgumentError(absl::StrCat(name, ": expected ", expected, " fields for ", n,
                                                   " readings and ", m, " remissions, got ",
                                                   tok.size()));
  }
  std::vector<double> header, ranges, remissions, rest;
  const char* what = name.c_str();
  if (auto s = ParseNumbers(tok, 1, 7, what, kRobotLaserHeader, &header); !s.ok()) return s;
  if (auto s = ParseNumbers(tok, 9, size_t(n), what, kReading, &ranges); !s.ok()) return s;
  if (auto s = ParseNumbers(tok, rem_index + 1, size_t(m), what, kRemission, &remissions);
      !s.ok()) {
    return s;
  }
  if (auto s = ParseNumbers(tok, tail, 12, what, kRobotLaserPoses, &rest); !s.ok()) return s;
  if (auto s = ParseLoggerTimestamp(name, tok[expected - 1]); !s.ok()) return s;
  LaserScan& scan = record->scan;
  scan.ranges_m.resize(ranges.size());
  for (size_t i = 0; i < ranges.size(); ++i) {
    if (auto s = CheckRange(name, i, ranges[i]); !s.ok()) return s;
    scan.ranges_m[i] = float(ranges[i]);
  }
  const double start = header[1], fov = header[2], res = header[3], max_range = header[4];
  scan.angle_min_rad = start;
  if (res > 0) {
    scan.angle_increment_rad = res;
  } else if (fov > 0) {
    scan.angle_increment_rad = n > 1 ? fov / double(n - 1) : 0.0;
  } else {
    return absl::InvalidArgumentError(absl::StrCat(name, ": no angular resolution or field of view"));
  }
  scan.max_range_m = options_.max_range_m > 0 ? options_.max_range_m : std::max(max_range, 0.0);
  scan.laser_pose = Pose2(rest[0], rest[1], rest[2]);
  scan.odom_pose = Pose2(rest[3], rest[4], rest[5]);
  scan.time_s = rest[11];
  ApplyMountOffset(record->laser, &scan);
  return absl::OkStatus();
}

absl::Status CarmenReader::ParseOdom(const std::vector<std::string_view>& tok,
                                     CarmenRecord* record) {
  if (tok.size() != 10) {
    return absl::InvalidArgumentError(absl::StrCat("ODOM: expected 10 fields, got ", tok.size()));
  }
  std::vector<double> v;
  if (auto s = ParseNumbers(tok, 1, 7, "ODOM", kOdomFields, &v); !s.ok()) return s;
  if (auto s = ParseLoggerTimestamp("ODOM", tok[9]); !s.ok()) return s;
  OdometryReading& o = record->odometry;
  o.pose = Pose2(v[0], v[1], v[2]);
  o.tv_mps = v[3];
  o.rv_radps = v[4];
  o.accel_mps2 = v[5];
  o.time_s = v[6];
  return absl::OkStatus();
}

absl::StatusOr<bool> CarmenReader::ParseLine(std::string_view line, CarmenRecord* record) {
  SplitFields(line, &tokens_);
  const std::vector<std::string_view>& tok = tokens_;
  if (tok.empty() || tok[0].front() == '#') {
    ++stats_.skipped;
    return false;
  }
  const std::string_view name = tok[0];
  record->message.assign(name);
  record->line = lines_->line_number();
  if (name == "FLASER" || name == "RLASER") {
    record->type = CarmenRecord::Type::kLaser;
    record->laser = name == "FLASER" ? CarmenLaser::kFront : CarmenLaser::kRear;
    if (auto s = ParseFlaser(tok, record); !s.ok()) return s;
    return true;
  }
  if (name == "ROBOTLASER1" || name == "ROBOTLASER2") {
    record->type = CarmenRecord::Type::kLaser;
    record->laser = name == "ROBOTLASER1" ? CarmenLaser::kFront : CarmenLaser::kRear;
    if (auto s = ParseRobotLaser(tok, record); !s.ok()) return s;
    return true;
  }
  if (name == "ODOM") {
    record->type = CarmenRecord::Type::kOdometry;
    if (auto s = ParseOdom(tok, record); !s.ok()) return s;
    return true;
  }
  if (name == "PARAM") {
    if (tok.size() < 3) return absl::InvalidArgumentError("PARAM: expected a key and a value");
    record->type = CarmenRecord::Type::kParam;
    record->param_key = std::string(tok[1]);
    // "PARAM key value host ts": the value may have spaces when more fields are present.
    const size_t value_end = tok.size() >= 5 ? tok.size() - 2 : tok.size();
    std::string value;
    for (size_t i = 2; i < value_end; ++i) {
      if (i > 2) value += ' ';
      value.append(tok[i].data(), tok[i].size());
    }
    // A key read as a number must hold one within its range (else it would fall back to the
    // default silently, or pass 1e308 on as a mount offset). A value of several words (CARMEN's
    // own "PARAM key value ipc_ts host logger_ts" leaves "value ipc_ts" here) is not checked:
    // ParamDouble never reads it as a number, so it falls back to the default, as it always has.
    const FieldRange* range = NumericParamRange(record->param_key);
    if (range != nullptr && value.find(' ') == std::string::npos) {
      double v = 0;
      if (auto s = ParseFieldInRange(value, absl::StrCat("PARAM ", record->param_key), *range, &v);
          !s.ok()) {
        return s;
      }
    }
    record->param_value = value;
    params_[record->param_key] = value;
    return true;
  }
  if (name == "SYNC" || name == "TRUEPOS" || name == "NEFF") {
    ++stats_.skipped;
    return false;
  }
  ++stats_.unknown;
  ++stats_.unknown_types[std::string(name)];
  return false;
}

absl::StatusOr<bool> CarmenReader::Next(CarmenRecord* record) {
  std::string_view line;
  while (lines_->Next(&line)) {
    ++stats_.lines;
    *record = CarmenRecord();
    absl::StatusOr<bool> parsed = ParseLine(line, record);
    if (!parsed.ok()) {
      const absl::Status error = lines_->Error(std::string(parsed.status().message()));
      if (options_.strict) return error;
      ++stats_.malformed;
      if (int64_t(stats_.warnings.size()) < options_.max_warnings) {
        stats_.warnings.emplace_back(error.message());
      }
      continue;
    }
    if (!*parsed) continue;
    switch (record->type) {
      case CarmenRecord::Type::kLaser:
        record->scan.sequence = record->laser == CarmenLaser::kFront ? stats_.front_scans++
                                                                     : stats_.rear_scans++;
        break;
      case CarmenRecord::Type::kOdometry:
        record->odometry.sequence = stats_.odometry++;
        break;
      case CarmenRecord::Type::kParam:
        ++stats_.params;
        break;
    }
    return true;
  }
  if (!lines_->status().ok()) return lines_->status();
  return false;
}

double InferMaxRange(const std::vector<LaserScan>& scans) {
  constexpr int64_t kMinCount = 5;
  constexpr double kMinFraction = 0.0005;
  constexpr double kSpikeRatio = 5.0;
  float top = -1.f, second = -1.f;
  int64_t top_count = 0, second_count = 0, beams = 0;
  for (const LaserScan& scan : scans) {
    for (float r : scan.ranges_m) {
      if (!std::isfinite(r)) continue;  // not a reading the no-return value could be
      ++beams;
      if (r > top) {
        second = top;
        second_count = top_count;
        top = r;
        top_count = 1;
      } else if (r == top) {
        ++top_count;
      } else if (r > second) {
        second = r;
        second_count = 1;
      } else if (r == second) {
        ++second_count;
      }
    }
  }
  if (top <= 0 || top_count < kMinCount) return 0.0;
  if (double(top_count) < kMinFraction * double(beams)) return 0.0;
  if (double(top_count) < kSpikeRatio * double(second_count)) return 0.0;
  // Rounded to 0.1 mm so that the threshold prints cleanly (81.825, 49.995); still below the float
  // reading it separates.
  return std::round((double(top) - 0.005) * 1e4) / 1e4;
}

namespace {

absl::StatusOr<CarmenLog> ReadWholeLog(CarmenReader* reader, const CarmenReaderOptions& options) {
  CarmenLog log;
  CarmenRecord record;
  while (true) {
    absl::StatusOr<bool> more = reader->Next(&record);
    if (!more.ok()) return more.status();
    if (!*more) break;
    switch (record.type) {
      case CarmenRecord::Type::kLaser:
        if (record.laser == CarmenLaser::kFront) {
          log.scans.push_back(std::move(record.scan));
          log.scan_lines.push_back(record.line);
        } else {
          log.rear_scans.push_back(std::move(record.scan));
          log.rear_scan_lines.push_back(record.line);
        }
        break;
      case CarmenRecord::Type::kOdometry:
        log.odometry.push_back(record.odometry);
        log.odometry_lines.push_back(record.line);
        break;
      case CarmenRecord::Type::kParam:
        break;
    }
  }
  log.params = reader->params();
  log.stats = reader->stats();
  if (options.infer_max_range) {
    for (std::vector<LaserScan>* stream : {&log.scans, &log.rear_scans}) {
      const bool any_unknown = std::any_of(stream->begin(), stream->end(),
                                           [](const LaserScan& s) { return s.max_range_m <= 0; });
      if (!any_unknown) continue;
      const double inferred = InferMaxRange(*stream);
      if (stream == &log.scans) log.inferred_max_range_m = inferred;
      if (inferred <= 0) continue;
      for (LaserScan& s : *stream) {
        if (s.max_range_m <= 0) s.max_range_m = inferred;
      }
    }
  }
  return log;
}

}  // namespace

absl::StatusOr<CarmenLog> ReadCarmenLog(const std::string& path, const CarmenReaderOptions& options) {
  auto reader = CarmenReader::Open(path, options);
  if (!reader.ok()) return reader.status();
  return ReadWholeLog(reader->get(), options);
}

absl::StatusOr<CarmenLog> ReadCarmenLogBytes(std::string name, std::string bytes,
                                             const CarmenReaderOptions& options) {
  std::unique_ptr<CarmenReader> reader =
      CarmenReader::FromBytes(std::move(name), std::move(bytes), options);
  return ReadWholeLog(reader.get(), options);
}

}  // namespace adit::core
