// One line of a CARMEN log as text, with the positions of its pose fields: what the tools that
// rewrite a log's poses and copy every other byte use (`adit log perturb`, core/odometry_perturb.h;
// `adit log split`, core/log_split.h).
//
// Pose-carrying lines (stream() != kNone): FLASER/RLASER (laser pose, odometry pose),
// ROBOTLASER1/2 (laser pose, robot pose) and ODOM (x y theta). AppendWithPose replaces only those
// fields, with 6-decimal numbers (the CARMEN convention; 1 µm, 1 µrad; never "-0.000000"); every
// other byte, including range strings, timestamps, host names and "\r", is copied. The laser
// pose written is odom_pose · (logged odom⁻¹ · logged laser), and exactly odom_pose when the two
// were logged equal (so the reader applies PARAM robot_*laser_offset again). Every other line
// (comments, PARAM, SYNC, unknown messages, blank lines) has stream() == kNone and is copied by
// AppendTo.
//
// Lines are numbered like LineReader (1-based). The callers read the log strictly with
// ReadCarmenLog first, so a pose-carrying line with a wrong field count or a pose that is not a
// number within the reader's ranges (core/carmen_reader.h) is
// InternalError "PATH:LINE: reason (the log changed since it was read?)" (Changed()).
// Thread-safety: a CarmenLine is a view of the text it was parsed from (valid while that text
// is); ForEachCarmenLine is reentrant.
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "core/pose2.h"

namespace adit::core {

enum class CarmenStream { kNone, kFront, kRear, kOdometry };

// kFront for FLASER and ROBOTLASER1, kRear for RLASER and ROBOTLASER2, kOdometry for ODOM.
CarmenStream CarmenStreamOf(std::string_view message);

class CarmenLine {
 public:
  // `text` without its "\n"; `newline`: whether the file had one after it. `path` is kept by
  // reference for Changed() and must outlive the line.
  static absl::StatusOr<CarmenLine> Parse(std::string_view text, int64_t number, bool newline,
                                          const std::string& path);

  int64_t number() const { return number_; }
  std::string_view text() const { return text_; }
  CarmenStream stream() const { return stream_; }
  std::string_view message() const;  // first field ("" for a blank line)

  // Appends the line as it is, with its newline if it had one.
  void AppendTo(std::string* out) const;
  // Appends the line with its robot base pose (ODOM: its pose) replaced by `odom_pose` and the
  // laser pose following it (see the header comment). Only for stream() != kNone.
  void AppendWithPose(const Pose2& odom_pose, std::string* out) const;

  // InternalError "PATH:LINE: what (the log changed since it was read?)".
  absl::Status Changed(std::string_view what) const;

 private:
  struct Token {
    size_t begin = 0, size = 0;
  };
  CarmenLine() = default;

  std::string_view text_;
  int64_t number_ = 0;
  bool newline_ = false;
  const std::string* path_ = nullptr;
  CarmenStream stream_ = CarmenStream::kNone;
  std::vector<Token> tokens_;
  bool has_laser_ = false;     // FLASER/RLASER/ROBOTLASER*: a laser pose before the odometry pose
  size_t laser_at_ = 0, odom_at_ = 0;  // token index of the first field of each pose
  bool laser_is_odom_ = false;         // logged laser pose == logged odometry pose
  Pose2 odom_from_laser_;              // logged odom⁻¹ · logged laser
};

// Reads `path` whole (plain or gzip; NotFound when it cannot be opened, DataLoss on a read
// error) and calls fn for each line in file order; stops at and returns fn's first error.
absl::Status ForEachCarmenLine(const std::string& path,
                               const std::function<absl::Status(const CarmenLine&)>& fn);
// The same over the bytes of such a file in memory; `name` stands for the path in messages.
absl::Status ForEachCarmenLineOfBytes(const std::string& name, std::string bytes,
                                      const std::function<absl::Status(const CarmenLine&)>& fn);

}  // namespace adit::core
