// libFuzzer target: CARMEN logs (core/carmen_reader, core/carmen_line), see fuzz/fuzz_targets.h.
// The input is the bytes of a log file (plain or gzip). Checks:
//   - the lenient reader counts every line once and keeps only finite, non-negative ranges and
//     finite poses, times and max ranges; its record line numbers rise within each stream;
//   - a log the strict reader accepts reads the same leniently (no malformed line), and the
//     line tools (ForEachCarmenLine, what `adit log perturb` / `split` run after a strict read)
//     see exactly the reader's records on the same line numbers, never "the log changed";
//   - rewriting every pose line with its own logged pose (AppendWithPose) gives a log that the
//     strict reader accepts with the same records (poses within 1e9 m, where "%.6f" is exact
//     enough to re-read).
// Thread-safety: reentrant.
#include <cmath>
#include <string>
#include <vector>

#include "core/carmen_line.h"
#include "core/carmen_reader.h"
#include "fuzz/fuzz_targets.h"

namespace adit::fuzz {
namespace {

bool FinitePose(const core::Pose2& p) {
  return std::isfinite(p.x()) && std::isfinite(p.y()) && std::isfinite(p.theta());
}

bool Bounded(const core::Pose2& p, double bound) {
  return std::abs(p.x()) < bound && std::abs(p.y()) < bound;
}

void CheckScans(const std::vector<core::LaserScan>& scans, const std::vector<int64_t>& lines,
                int64_t total_lines) {
  ADIT_FUZZ_CHECK(scans.size() == lines.size(), "one line number per scan");
  for (size_t i = 0; i < scans.size(); ++i) {
    const core::LaserScan& s = scans[i];
    ADIT_FUZZ_CHECK(!s.ranges_m.empty(), "a scan has readings");
    for (float r : s.ranges_m) ADIT_FUZZ_CHECK(r >= 0 && !std::isnan(r), "range >= 0");
    ADIT_FUZZ_CHECK(std::isfinite(s.max_range_m) && s.max_range_m >= 0, "max range finite >= 0");
    ADIT_FUZZ_CHECK(std::isfinite(s.angle_min_rad) && std::isfinite(s.angle_increment_rad),
                    "beam angles finite");
    ADIT_FUZZ_CHECK(FinitePose(s.laser_pose) && FinitePose(s.odom_pose), "scan poses finite");
    ADIT_FUZZ_CHECK(std::isfinite(s.time_s), "scan time finite");
    ADIT_FUZZ_CHECK(s.sequence == int64_t(i), "scan sequence = index in its stream");
    ADIT_FUZZ_CHECK(lines[i] >= 1 && lines[i] <= total_lines, "scan line within the file");
    ADIT_FUZZ_CHECK(i == 0 || lines[i] > lines[i - 1], "scan lines rise");
  }
}

// The record line numbers per stream the line tools see; Internal errors are check failures.
struct LineTools {
  std::vector<int64_t> front, rear, odometry;
  std::string rewritten;  // every pose line with its own logged pose
  bool bounded = true;    // all logged poses within 1e9 m
};

LineTools RunLineTools(const std::string& bytes, const core::CarmenLog& log) {
  LineTools out;
  size_t f = 0, r = 0, o = 0;
  const absl::Status s = core::ForEachCarmenLineOfBytes(
      "fuzz.clf", bytes, [&](const core::CarmenLine& line) -> absl::Status {
        switch (line.stream()) {
          case core::CarmenStream::kNone:
            line.AppendTo(&out.rewritten);
            return absl::OkStatus();
          case core::CarmenStream::kFront: {
            out.front.push_back(line.number());
            ADIT_FUZZ_CHECK(f < log.scans.size(), "more front scan lines than scans");
            const core::LaserScan& scan = log.scans[f++];
            out.bounded = out.bounded && Bounded(scan.odom_pose, 1e9) && Bounded(scan.laser_pose, 1e9);
            line.AppendWithPose(scan.odom_pose, &out.rewritten);
            return absl::OkStatus();
          }
          case core::CarmenStream::kRear: {
            out.rear.push_back(line.number());
            ADIT_FUZZ_CHECK(r < log.rear_scans.size(), "more rear scan lines than scans");
            const core::LaserScan& scan = log.rear_scans[r++];
            out.bounded = out.bounded && Bounded(scan.odom_pose, 1e9) && Bounded(scan.laser_pose, 1e9);
            line.AppendWithPose(scan.odom_pose, &out.rewritten);
            return absl::OkStatus();
          }
          case core::CarmenStream::kOdometry: {
            out.odometry.push_back(line.number());
            ADIT_FUZZ_CHECK(o < log.odometry.size(), "more ODOM lines than readings");
            const core::OdometryReading& reading = log.odometry[o++];
            out.bounded = out.bounded && Bounded(reading.pose, 1e9);
            line.AppendWithPose(reading.pose, &out.rewritten);
            return absl::OkStatus();
          }
        }
        return absl::OkStatus();
      });
  if (!s.ok()) {
    ADIT_FUZZ_CHECK(s.code() != absl::StatusCode::kInternal,
                    "a strictly read log 'changed' for the line tools: " + std::string(s.message()));
    ADIT_FUZZ_CHECK(false, "the line tools refuse a strictly read log: " + std::string(s.message()));
  }
  return out;
}

}  // namespace

int FuzzCarmen(const uint8_t* data, size_t size) {
  const std::string bytes(reinterpret_cast<const char*>(data), size);
  core::CarmenReaderOptions lenient;
  lenient.max_warnings = 3;
  absl::StatusOr<core::CarmenLog> log = core::ReadCarmenLogBytes("fuzz.clf", bytes, lenient);
  if (log.ok()) {
    const core::CarmenReadStats& st = log->stats;
    ADIT_FUZZ_CHECK(int64_t(st.warnings.size()) <= lenient.max_warnings, "warnings kept <= max");
    ADIT_FUZZ_CHECK(st.malformed >= int64_t(st.warnings.size()), "every warning counted");
    ADIT_FUZZ_CHECK(st.front_scans == int64_t(log->scans.size()) &&
                        st.rear_scans == int64_t(log->rear_scans.size()) &&
                        st.odometry == int64_t(log->odometry.size()),
                    "record counts match the records");
    ADIT_FUZZ_CHECK(st.front_scans + st.rear_scans + st.odometry + st.params + st.skipped +
                            st.malformed + st.unknown ==
                        st.lines,
                    "every line counted once");
    CheckScans(log->scans, log->scan_lines, st.lines);
    CheckScans(log->rear_scans, log->rear_scan_lines, st.lines);
    ADIT_FUZZ_CHECK(log->odometry.size() == log->odometry_lines.size(), "ODOM line numbers");
    for (size_t i = 0; i < log->odometry.size(); ++i) {
      const core::OdometryReading& o = log->odometry[i];
      ADIT_FUZZ_CHECK(FinitePose(o.pose) && std::isfinite(o.time_s) && std::isfinite(o.tv_mps) &&
                          std::isfinite(o.rv_radps) && std::isfinite(o.accel_mps2),
                      "odometry finite");
      ADIT_FUZZ_CHECK(i == 0 || log->odometry_lines[i] > log->odometry_lines[i - 1],
                      "ODOM lines rise");
    }
    ADIT_FUZZ_CHECK(std::isfinite(log->inferred_max_range_m) && log->inferred_max_range_m >= 0,
                    "inferred max range finite >= 0");
  } else {
    ADIT_FUZZ_CHECK(log.status().code() == absl::StatusCode::kDataLoss,
                    "a lenient read fails only on unreadable bytes: " +
                        std::string(log.status().message()));
  }

  core::CarmenReaderOptions strict = lenient;
  strict.strict = true;
  absl::StatusOr<core::CarmenLog> checked = core::ReadCarmenLogBytes("fuzz.clf", bytes, strict);
  if (!checked.ok()) return 0;
  ADIT_FUZZ_CHECK(log.ok() && log->stats.malformed == 0 &&
                      log->scans.size() == checked->scans.size() &&
                      log->odometry.size() == checked->odometry.size(),
                  "the strict reader accepts what the lenient one reads differently");

  const LineTools tools = RunLineTools(bytes, *checked);
  ADIT_FUZZ_CHECK(tools.front == checked->scan_lines, "front scan lines differ for the line tools");
  ADIT_FUZZ_CHECK(tools.rear == checked->rear_scan_lines, "rear scan lines differ for the line tools");
  ADIT_FUZZ_CHECK(tools.odometry == checked->odometry_lines, "ODOM lines differ for the line tools");
  if (!tools.bounded) return 0;

  absl::StatusOr<core::CarmenLog> again =
      core::ReadCarmenLogBytes("rewritten.clf", tools.rewritten, strict);
  ADIT_FUZZ_CHECK(again.ok(), "a log rewritten with its own poses does not read: " +
                                  std::string(again.status().message()));
  ADIT_FUZZ_CHECK(again->scan_lines == checked->scan_lines &&
                      again->rear_scan_lines == checked->rear_scan_lines &&
                      again->odometry_lines == checked->odometry_lines,
                  "a log rewritten with its own poses has other records");
  for (size_t i = 0; i < again->odometry.size(); ++i) {
    const core::Pose2 a = again->odometry[i].pose, b = checked->odometry[i].pose;
    ADIT_FUZZ_CHECK(std::abs(a.x() - b.x()) <= 1e-6 * (1 + std::abs(b.x())) &&
                        std::abs(a.y() - b.y()) <= 1e-6 * (1 + std::abs(b.y())),
                    "a rewritten ODOM pose moved");
  }
  return 0;
}

}  // namespace adit::fuzz

#ifndef ADIT_FUZZ_REPLAY
extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  return adit::fuzz::FuzzCarmen(data, size);
}
#endif
