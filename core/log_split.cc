#include "core/log_split.h"

#include <algorithm>
#include <array>
#include <cstring>
#include <filesystem>
#include <limits>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "core/carmen_line.h"
#include "core/line_reader.h"

namespace adit::core {
namespace {

constexpr int64_t kNoLine = std::numeric_limits<int64_t>::max();

// Lines [begin, end) of the input that belong to a part.
struct LineSpan {
  int64_t begin = std::numeric_limits<int64_t>::min();
  int64_t end = kNoLine;
  bool Contains(int64_t line) const { return line >= begin && line < end; }
};

bool HasFileOrder(const CarmenLog& log) {
  return log.scan_lines.size() == log.scans.size() &&
         log.rear_scan_lines.size() == log.rear_scans.size() &&
         log.odometry_lines.size() == log.odometry.size();
}

// Part p's span: from its first scan's line (part 0: the start) to the line of the first scan
// after it (the last part: the end).
LineSpan SpanOf(const CarmenLog& log, const std::vector<LogPartRange>& ranges, size_t p) {
  LineSpan span;
  const LogPartRange& r = ranges[p];
  if (p > 0) span.begin = log.scan_lines[size_t(r.first_scan)];
  const size_t after = size_t(r.first_scan + r.scans);
  if (after < log.scans.size()) span.end = log.scan_lines[after];
  return span;
}

void AddScan(const LaserScan& scan, const Pose2& part_from_odom, bool keep_line, int64_t line,
             std::vector<LaserScan>* scans, std::vector<int64_t>* lines) {
  LaserScan s = scan;
  s.odom_pose = part_from_odom * scan.odom_pose;
  s.laser_pose = part_from_odom * scan.laser_pose;
  s.sequence = int64_t(scans->size());
  scans->push_back(std::move(s));
  if (keep_line) lines->push_back(line);
}

}  // namespace

absl::StatusOr<std::vector<LogPartRange>> PlanLogSplit(int64_t scans,
                                                       const LogSplitOptions& options) {
  if (options.parts < 1) {
    return absl::InvalidArgumentError(absl::StrCat("parts must be >= 1, got ", options.parts));
  }
  if (options.parts > scans) {
    return absl::InvalidArgumentError(absl::StrCat("parts (", options.parts,
                                                   ") must not exceed the log's ", scans,
                                                   " front-laser scans"));
  }
  if (options.overlap_scans < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("overlap_scans must be >= 0, got ", options.overlap_scans));
  }
  const int64_t shortest = scans / options.parts;
  if (options.overlap_scans >= shortest) {
    return absl::InvalidArgumentError(absl::StrCat(
        "overlap_scans (", options.overlap_scans, ") must be less than the shortest part's ",
        shortest, " scans"));
  }
  std::vector<LogPartRange> ranges(size_t(options.parts));
  const int64_t extra = scans % options.parts;
  int64_t first = 0;
  for (int64_t p = 0; p < options.parts; ++p) {
    const int64_t own = shortest + (p < extra ? 1 : 0);
    const bool last = p + 1 == options.parts;
    ranges[size_t(p)] = {first, own + (last ? 0 : options.overlap_scans)};
    first += own;
  }
  return ranges;
}

absl::StatusOr<std::vector<CarmenLog>> SplitCarmenLog(const CarmenLog& log,
                                                      const LogSplitOptions& options) {
  absl::StatusOr<std::vector<LogPartRange>> ranges = PlanLogSplit(int64_t(log.scans.size()), options);
  if (!ranges.ok()) return ranges.status();
  const bool ordered = HasFileOrder(log);
  if (!ordered && (!log.rear_scans.empty() || !log.odometry.empty())) {
    return absl::InvalidArgumentError(
        "log: rear scans and ODOM records need the file order (scan_lines, rear_scan_lines and "
        "odometry_lines, as ReadCarmenLog fills them)");
  }
  std::vector<CarmenLog> parts(ranges->size());
  for (size_t p = 0; p < parts.size(); ++p) {
    const LogPartRange& r = (*ranges)[p];
    const Pose2 part_from_odom = log.scans[size_t(r.first_scan)].odom_pose.inverse();
    CarmenLog& part = parts[p];
    part.params = log.params;
    part.inferred_max_range_m = log.inferred_max_range_m;
    for (int64_t i = r.first_scan; i < r.first_scan + r.scans; ++i) {
      AddScan(log.scans[size_t(i)], part_from_odom, ordered,
              ordered ? log.scan_lines[size_t(i)] : 0, &part.scans, &part.scan_lines);
    }
    if (ordered) {
      const LineSpan span = SpanOf(log, *ranges, p);
      for (size_t i = 0; i < log.rear_scans.size(); ++i) {
        if (!span.Contains(log.rear_scan_lines[i])) continue;
        AddScan(log.rear_scans[i], part_from_odom, true, log.rear_scan_lines[i], &part.rear_scans,
                &part.rear_scan_lines);
      }
      for (size_t i = 0; i < log.odometry.size(); ++i) {
        if (!span.Contains(log.odometry_lines[i])) continue;
        OdometryReading o = log.odometry[i];
        o.pose = part_from_odom * o.pose;
        o.sequence = int64_t(part.odometry.size());
        part.odometry.push_back(o);
        part.odometry_lines.push_back(log.odometry_lines[i]);
      }
    }
    part.stats.front_scans = int64_t(part.scans.size());
    part.stats.rear_scans = int64_t(part.rear_scans.size());
    part.stats.odometry = int64_t(part.odometry.size());
  }
  return parts;
}

std::string SplitLogPartPath(const std::string& out_prefix, int part) {
  for (const char* extension : {".clf.gz", ".log.gz", ".gz", ".clf", ".log"}) {
    if (absl::EndsWith(out_prefix, extension)) {
      const std::string stem = out_prefix.substr(0, out_prefix.size() - std::strlen(extension));
      return absl::StrCat(stem, part, extension);
    }
  }
  return absl::StrCat(out_prefix, part, ".clf.gz");
}

absl::StatusOr<std::vector<SplitLogFile>> WriteSplitCarmenLog(const std::string& input_path,
                                                              const LogSplitOptions& options,
                                                              const std::string& out_prefix) {
  absl::StatusOr<CarmenLog> log = ReadCarmenLog(input_path, {.strict = true});
  if (!log.ok()) return log.status();
  absl::StatusOr<std::vector<LogPartRange>> ranges =
      PlanLogSplit(int64_t(log->scans.size()), options);
  if (!ranges.ok()) return ranges.status();
  std::vector<SplitLogFile> files(ranges->size());
  for (size_t p = 0; p < files.size(); ++p) {
    files[p].path = SplitLogPartPath(out_prefix, int(p));
    std::error_code ec;
    if (files[p].path == input_path || std::filesystem::equivalent(input_path, files[p].path, ec)) {
      return absl::InvalidArgumentError(
          absl::StrCat(files[p].path, ": a part would overwrite the input log"));
    }
  }
  absl::StatusOr<std::vector<CarmenLog>> parts = SplitCarmenLog(*log, options);
  if (!parts.ok()) return parts.status();

  // The header: every line before the first pose-carrying message.
  int64_t first_message = log->scan_lines.front();
  if (!log->rear_scan_lines.empty()) first_message = std::min(first_message, log->rear_scan_lines.front());
  if (!log->odometry_lines.empty()) first_message = std::min(first_message, log->odometry_lines.front());
  std::vector<LineSpan> spans(parts->size());
  for (size_t p = 0; p < spans.size(); ++p) spans[p] = SpanOf(*log, *ranges, p);

  std::vector<std::string> outputs(parts->size());
  // Per part, the next record of each stream (kFront, kRear, kOdometry).
  std::vector<std::array<size_t, 3>> next(parts->size(), {0, 0, 0});
  absl::Status rewritten = ForEachCarmenLine(input_path, [&](const CarmenLine& line) -> absl::Status {
    const int64_t number = line.number();
    for (size_t p = 0; p < parts->size(); ++p) {
      std::string& out = outputs[p];
      if (number < first_message) {
        line.AppendTo(&out);
        continue;
      }
      if (!spans[p].Contains(number)) {
        if (number < spans[p].begin && line.message() == "PARAM") line.AppendTo(&out);
        continue;
      }
      if (line.stream() == CarmenStream::kNone) {
        line.AppendTo(&out);
        continue;
      }
      const CarmenLog& part = (*parts)[p];
      const std::vector<int64_t>& lines = line.stream() == CarmenStream::kFront ? part.scan_lines
                                          : line.stream() == CarmenStream::kRear
                                              ? part.rear_scan_lines
                                              : part.odometry_lines;
      size_t& k = next[p][size_t(line.stream()) - 1];
      if (k >= lines.size() || lines[k] != number) {
        return line.Changed(absl::StrCat(std::string(line.message()), ": not a record that was read"));
      }
      const Pose2& pose = line.stream() == CarmenStream::kFront ? part.scans[k].odom_pose
                          : line.stream() == CarmenStream::kRear ? part.rear_scans[k].odom_pose
                                                                  : part.odometry[k].pose;
      ++k;
      line.AppendWithPose(pose, &out);
    }
    return absl::OkStatus();
  });
  if (!rewritten.ok()) return rewritten;

  for (size_t p = 0; p < parts->size(); ++p) {
    const CarmenLog& part = (*parts)[p];
    if (next[p][0] != part.scans.size() || next[p][1] != part.rear_scans.size() ||
        next[p][2] != part.odometry.size()) {
      return absl::InternalError(absl::StrCat(
          input_path, ": fewer records than were read (the log changed since it was read?)"));
    }
    if (absl::Status s = WriteFileAtomically(files[p].path, outputs[p]); !s.ok()) return s;
    SplitLogFile& f = files[p];
    f.range = (*ranges)[p];
    f.rear_scans = int64_t(part.rear_scans.size());
    f.odometry = int64_t(part.odometry.size());
    f.first_time_s = part.scans.front().time_s;
    f.last_time_s = part.scans.back().time_s;
    f.odom_from_part = log->scans[size_t(f.range.first_scan)].odom_pose;
  }
  return files;
}

}  // namespace adit::core
