#include "core/carmen_line.h"

#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>

#include "absl/strings/str_cat.h"
#include "core/line_reader.h"
#include "core/text_fields.h"

namespace adit::core {
namespace {

bool ParseIndex(std::string_view s, size_t* out) {
  int64_t v = 0;
  const char* end = s.data() + s.size();
  auto [ptr, ec] = std::from_chars(s.data(), end, v);
  if (ec != std::errc() || ptr != end || v < 0) return false;
  *out = size_t(v);
  return true;
}

bool SamePose(const Pose2& a, const Pose2& b) {
  return std::abs(a.x() - b.x()) < 1e-9 && std::abs(a.y() - b.y()) < 1e-9 &&
         std::abs(NormalizeAngle(a.theta() - b.theta())) < 1e-9;
}

// 6 decimals, the CARMEN convention; never "-0.000000".
std::string FormatNumber(double v) {
  char buffer[64];
  std::snprintf(buffer, sizeof(buffer), "%.6f", v);
  std::string s(buffer);
  if (s == "-0.000000") s = "0.000000";
  return s;
}

}  // namespace

CarmenStream CarmenStreamOf(std::string_view message) {
  if (message == "FLASER" || message == "ROBOTLASER1") return CarmenStream::kFront;
  if (message == "RLASER" || message == "ROBOTLASER2") return CarmenStream::kRear;
  if (message == "ODOM") return CarmenStream::kOdometry;
  return CarmenStream::kNone;
}

absl::StatusOr<CarmenLine> CarmenLine::Parse(std::string_view text, int64_t number, bool newline,
                                             const std::string& path) {
  CarmenLine line;
  line.text_ = text;
  line.number_ = number;
  line.newline_ = newline;
  line.path_ = &path;
  // The same separators as the CARMEN reader (space, tab, CR).
  auto separator = [](char c) { return c == ' ' || c == '\t' || c == '\r'; };
  size_t i = 0;
  while (i < text.size()) {
    while (i < text.size() && separator(text[i])) ++i;
    if (i >= text.size()) break;
    size_t j = i;
    while (j < text.size() && !separator(text[j])) ++j;
    line.tokens_.push_back({i, j - i});
    i = j;
  }
  const std::vector<Token>& tok = line.tokens_;
  const auto field = [&](size_t k) { return text.substr(tok[k].begin, tok[k].size); };
  if (tok.empty()) return line;
  line.stream_ = CarmenStreamOf(field(0));
  if (line.stream_ == CarmenStream::kNone) return line;

  const std::string message(field(0));
  if (message == "ODOM") {
    if (tok.size() != 10) return line.Changed("ODOM: unexpected field count");
    line.odom_at_ = 1;
    return line;
  }
  line.has_laser_ = true;
  if (message == "FLASER" || message == "RLASER") {
    size_t readings = 0;
    if (tok.size() < 2 || !ParseIndex(field(1), &readings) || tok.size() != readings + 11) {
      return line.Changed(absl::StrCat(message, ": unexpected field count"));
    }
    line.laser_at_ = 2 + readings;
  } else {  // ROBOTLASER1/2
    size_t readings = 0, remissions = 0;
    if (tok.size() < 10 || !ParseIndex(field(8), &readings) || tok.size() <= 9 + readings ||
        !ParseIndex(field(9 + readings), &remissions) ||
        tok.size() != 9 + readings + 1 + remissions + 14) {
      return line.Changed(absl::StrCat(message, ": unexpected field count"));
    }
    line.laser_at_ = 9 + readings + 1 + remissions;
  }
  line.odom_at_ = line.laser_at_ + 3;
  // Within the ranges the reader takes (core/carmen_reader.h).
  auto logged_pose = [&](size_t at, Pose2* pose) {
    double v[3];
    for (size_t k = 0; k < 3; ++k) {
      if (!ParseFiniteDouble(field(at + k), &v[k]) ||
          !InFieldRange(v[k], k < 2 ? kPositionRange : kHeadingRange)) {
        return false;
      }
    }
    *pose = Pose2(v[0], v[1], v[2]);
    return true;
  };
  Pose2 logged_laser, logged_odom;
  if (!logged_pose(line.laser_at_, &logged_laser) || !logged_pose(line.odom_at_, &logged_odom)) {
    return line.Changed(absl::StrCat(message, ": pose is not a number within its range"));
  }
  line.laser_is_odom_ = SamePose(logged_laser, logged_odom);
  line.odom_from_laser_ = logged_odom.between(logged_laser);
  return line;
}

std::string_view CarmenLine::message() const {
  return tokens_.empty() ? std::string_view() : text_.substr(tokens_[0].begin, tokens_[0].size);
}

void CarmenLine::AppendTo(std::string* out) const {
  out->append(text_);
  if (newline_) out->push_back('\n');
}

void CarmenLine::AppendWithPose(const Pose2& odom_pose, std::string* out) const {
  std::string replacement[6];  // laser x y theta, odometry x y theta
  replacement[3] = FormatNumber(odom_pose.x());
  replacement[4] = FormatNumber(odom_pose.y());
  replacement[5] = FormatNumber(odom_pose.theta());
  if (has_laser_) {
    if (laser_is_odom_) {
      for (int i = 0; i < 3; ++i) replacement[i] = replacement[3 + i];
    } else {
      const Pose2 laser = odom_pose * odom_from_laser_;
      replacement[0] = FormatNumber(laser.x());
      replacement[1] = FormatNumber(laser.y());
      replacement[2] = FormatNumber(laser.theta());
    }
  }
  size_t copied = 0;  // bytes of the line already in the output
  for (size_t i = 0; i < tokens_.size(); ++i) {
    const std::string* value = nullptr;
    if (has_laser_ && i >= laser_at_ && i < laser_at_ + 3) value = &replacement[i - laser_at_];
    if (i >= odom_at_ && i < odom_at_ + 3) value = &replacement[3 + i - odom_at_];
    if (value == nullptr) continue;
    out->append(text_.substr(copied, tokens_[i].begin - copied));
    out->append(*value);
    copied = tokens_[i].begin + tokens_[i].size;
  }
  out->append(text_.substr(copied));
  if (newline_) out->push_back('\n');
}

absl::Status CarmenLine::Changed(std::string_view what) const {
  return absl::InternalError(absl::StrCat(path_ != nullptr ? *path_ : std::string(), ":", number_,
                                          ": ", std::string(what),
                                          " (the log changed since it was read?)"));
}

namespace {

absl::Status ForEachLineOfText(const std::string& path, std::string_view all,
                               const std::function<absl::Status(const CarmenLine&)>& fn) {
  size_t pos = 0;
  int64_t number = 0;
  while (pos < all.size()) {
    const size_t nl = all.find('\n', pos);
    const size_t end = nl == std::string_view::npos ? all.size() : nl;
    absl::StatusOr<CarmenLine> line =
        CarmenLine::Parse(all.substr(pos, end - pos), ++number, nl != std::string_view::npos, path);
    if (!line.ok()) return line.status();
    if (absl::Status s = fn(*line); !s.ok()) return s;
    pos = end + 1;
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status ForEachCarmenLine(const std::string& path,
                               const std::function<absl::Status(const CarmenLine&)>& fn) {
  absl::StatusOr<std::string> text = ReadTextFile(path);
  if (!text.ok()) return text.status();
  return ForEachLineOfText(path, *text, fn);
}

absl::Status ForEachCarmenLineOfBytes(const std::string& name, std::string bytes,
                                      const std::function<absl::Status(const CarmenLine&)>& fn) {
  absl::StatusOr<std::string> text = DecodeTextBytes(name, std::move(bytes));
  if (!text.ok()) return text.status();
  return ForEachLineOfText(name, *text, fn);
}

}  // namespace adit::core
