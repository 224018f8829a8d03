// Splitting one CARMEN log into N consecutive parts, each re-based so that its own odometry
// starts at (0, 0, 0) (`adit log split`): the test of robots with unknown relative starts, each
// with its own odometry frame, on one real log.
//
// Parts. The n front-laser scans (CarmenLog::scans, file order) are cut into `parts` consecutive
// ranges of near-equal count: part p has n / parts scans, one more for the first n % parts parts,
// and with overlap_scans = K additionally the first K scans of part p + 1 (so K scans are shared
// at each boundary; the last part has none added). Rear scans and ODOM records follow by FILE
// order (timestamps run backwards in some logs): part p's span runs from the line of its first
// scan (part 0: from the start of the file) to just before the line of the first scan after it
// (the last part: to the end of the file), and a record belongs to each part whose span holds
// its line (CarmenLog::*_lines).
//
// Re-basing. With F0 = the robot base odometry pose (LaserScan::odom_pose) of the part's first
// scan, every pose P of the part (laser_pose and odom_pose of its scans and rear scans, the pose
// of its ODOM records) becomes F0⁻¹ · P; so the first scan's odom_pose is the identity and the
// relative pose of any two records of a part is unchanged. Timestamps, ranges, velocities and
// base_from_laser are kept (ground-truth relations are keyed by timestamps, so they still score a
// trajectory merged from the parts). Each part's sequence numbers restart at 0 per stream; its
// *_lines keep the input's line numbers, its params and inferred_max_range_m are the input's, and
// its stats hold only the record counts (front_scans, rear_scans, odometry).
//
// Files. Each part is written by rewriting the ORIGINAL lines of the input (core/carmen_line.h,
// as `adit log perturb` does: only pose fields change, to 6-decimal numbers): the header (every
// line before the first pose-carrying message: comments, PARAM, ...), then the PARAM lines after
// the header that come before the part's span (so its lines parse as in the input), then every
// line of its span (comments and unknown messages included). Part i of out_prefix goes to
// SplitLogPartPath(out_prefix, i): the index goes before the prefix's extension (.clf, .log,
// .clf.gz, .log.gz or .gz), ".clf.gz" is appended when it has none; gzip when the name ends in
// .gz. Reading a part file gives the in-memory part up to that rounding (and up to a max range
// the reader infers from the part's own data when the log does not state one).
//
// Errors: InvalidArgument naming the option for parts < 1, parts > n, overlap_scans < 0 and
// overlap_scans >= the shortest part's own count (n / parts); a file is read strictly, so a
// malformed line is InvalidArgument "PATH:LINE: reason" (core/carmen_reader.h); an output path
// equal to the input is InvalidArgument.
// Thread-safety: pure functions (reentrant).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "core/carmen_reader.h"
#include "core/pose2.h"

namespace adit::core {

struct LogSplitOptions {
  int parts = 2;          // number of parts (>= 1, <= the log's front-laser scans)
  int overlap_scans = 0;  // scans shared at each boundary (>= 0, < the shortest part)
};

// Front-laser scans [first_scan, first_scan + scans) of the input.
struct LogPartRange {
  int64_t first_scan = 0;
  int64_t scans = 0;
};

// The parts' scan ranges for a log of `scans` front-laser scans; InvalidArgument naming the
// option when the options are invalid for it.
absl::StatusOr<std::vector<LogPartRange>> PlanLogSplit(int64_t scans,
                                                       const LogSplitOptions& options);

// The parts of `log`, re-based. Rear scans and ODOM records need the file order (the *_lines of
// ReadCarmenLog): a log that has them without it is InvalidArgument.
absl::StatusOr<std::vector<CarmenLog>> SplitCarmenLog(const CarmenLog& log,
                                                      const LogSplitOptions& options);

// The file of part `part` for `out_prefix` (see the header comment).
std::string SplitLogPartPath(const std::string& out_prefix, int part);

// One written part.
struct SplitLogFile {
  std::string path;
  LogPartRange range;
  int64_t rear_scans = 0;
  int64_t odometry = 0;
  double first_time_s = 0;  // timestamp of the part's first scan
  double last_time_s = 0;   // timestamp of its last scan (file order: not always the largest)
  Pose2 odom_from_part;     // F0: the part's frame in the input's odometry frame (poses became
                            // odom_from_part⁻¹ · P)
};

// Reads input_path strictly, splits it and writes every part atomically (a failure may leave the
// parts written before it).
absl::StatusOr<std::vector<SplitLogFile>> WriteSplitCarmenLog(const std::string& input_path,
                                                              const LogSplitOptions& options,
                                                              const std::string& out_prefix);

}  // namespace adit::core
