#include "core/trajectory_io.h"

#include <charconv>
#include <cmath>
#include <cstdio>

#include "absl/strings/str_cat.h"
#include "core/line_reader.h"
#include "core/text_fields.h"

namespace adit::core {
namespace {



void AppendNumber(std::string* out, double v) {
  char buf[32];
  const int n = std::snprintf(buf, sizeof(buf), "%.17g", v);
  out->append(buf, size_t(n));
}

// The columns of the two layouts and their ranges (core/text_fields.h). A TUM quaternion is
// normalised by the reader; its components are bounded so that their squares stay finite.
struct TrajectoryField {
  const char* name;
  FieldRange range;
};
constexpr FieldRange kQuaternionRange{-1e6, 1e6, ""};
constexpr TrajectoryField kTextFields[4] = {{"timestamp", kTimeRange},
                                            {"x", kPositionRange},
                                            {"y", kPositionRange},
                                            {"theta", kHeadingRange}};
constexpr TrajectoryField kTumFields[8] = {
    {"timestamp", kTimeRange}, {"x", kPositionRange},   {"y", kPositionRange},
    {"z", kPositionRange},     {"qx", kQuaternionRange}, {"qy", kQuaternionRange},
    {"qz", kQuaternionRange},  {"qw", kQuaternionRange}};

// fields = 0: detect from the first data line (4 or 8).
absl::StatusOr<std::vector<TimedPose2>> ReadColumns(const std::string& path, size_t fields) {
  auto reader = LineReader::Open(path);
  if (!reader.ok()) return reader.status();
  std::vector<TimedPose2> out;
  std::string_view line;
  while ((*reader)->Next(&line)) {
    const auto tok = SplitFields(line);
    if (tok.empty() || tok[0].front() == '#') continue;
    if (fields == 0) {
      if (tok.size() != 4 && tok.size() != 8) {
        return (*reader)->Error(absl::StrCat(
            "trajectory: expected 4 fields (timestamp x y theta) or 8 (TUM), got ", tok.size()));
      }
      fields = tok.size();
    }
    if (tok.size() != fields) {
      return (*reader)->Error(absl::StrCat("trajectory: expected ", fields, " fields, got ", tok.size()));
    }
    double v[8];
    const TrajectoryField* names = fields == 4 ? kTextFields : kTumFields;
    for (size_t i = 0; i < fields; ++i) {
      if (ParseFiniteDouble(tok[i], &v[i]) && InFieldRange(v[i], names[i].range)) continue;
      const absl::Status s = ParseFieldInRange(
          tok[i], absl::StrCat("trajectory: field ", i + 1, " (", names[i].name, ")"),
          names[i].range, &v[i]);
      return (*reader)->Error(std::string(s.message()));
    }
    TimedPose2 p;
    p.time_s = v[0];
    if (fields == 4) {
      p.pose = Pose2(v[1], v[2], v[3]);
    } else {
      const double qx = v[4], qy = v[5], qz = v[6], qw = v[7];
      const double norm = std::sqrt(qx * qx + qy * qy + qz * qz + qw * qw);
      if (norm < 1e-9) return (*reader)->Error("trajectory: zero quaternion");
      const double yaw = std::atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz));
      p.pose = Pose2(v[1], v[2], yaw);
    }
    out.push_back(p);
  }
  if (!(*reader)->status().ok()) return (*reader)->status();
  return out;
}

}  // namespace

std::string FormatTrajectoryText(const std::vector<TimedPose2>& trajectory) {
  std::string out;
  out.reserve(trajectory.size() * 80);
  for (const TimedPose2& p : trajectory) {
    AppendNumber(&out, p.time_s);
    out += ' ';
    AppendNumber(&out, p.pose.x());
    out += ' ';
    AppendNumber(&out, p.pose.y());
    out += ' ';
    AppendNumber(&out, p.pose.theta());
    out += '\n';
  }
  return out;
}

std::string FormatTrajectoryTum(const std::vector<TimedPose2>& trajectory) {
  std::string out;
  out.reserve(trajectory.size() * 140);
  for (const TimedPose2& p : trajectory) {
    const double half = 0.5 * p.pose.theta();
    AppendNumber(&out, p.time_s);
    out += ' ';
    AppendNumber(&out, p.pose.x());
    out += ' ';
    AppendNumber(&out, p.pose.y());
    out += " 0 0 0 ";
    AppendNumber(&out, std::sin(half));
    out += ' ';
    AppendNumber(&out, std::cos(half));
    out += '\n';
  }
  return out;
}

absl::Status WriteTrajectoryText(const std::string& path, const std::vector<TimedPose2>& trajectory) {
  return WriteFileAtomically(path, FormatTrajectoryText(trajectory));
}

absl::Status WriteTrajectoryTum(const std::string& path, const std::vector<TimedPose2>& trajectory) {
  return WriteFileAtomically(path, FormatTrajectoryTum(trajectory));
}

absl::StatusOr<std::vector<TimedPose2>> ReadTrajectoryText(const std::string& path) {
  return ReadColumns(path, 4);
}

absl::StatusOr<std::vector<TimedPose2>> ReadTrajectoryTum(const std::string& path) {
  return ReadColumns(path, 8);
}

absl::StatusOr<std::vector<TimedPose2>> ReadTrajectory(const std::string& path) {
  return ReadColumns(path, 0);
}

}  // namespace adit::core
