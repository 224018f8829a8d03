#include "core/odometry_perturb.h"

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <numbers>
#include <random>
#include <string_view>
#include <vector>

#include <zlib.h>

#include "absl/strings/str_cat.h"
#include "core/line_reader.h"

namespace adit::core {
namespace {

constexpr double kDegToRad = std::numbers::pi / 180.0;

enum class Stream { kNone, kFront, kRear, kOdometry };

Stream StreamOf(std::string_view message) {
  if (message == "FLASER" || message == "ROBOTLASER1") return Stream::kFront;
  if (message == "RLASER" || message == "ROBOTLASER2") return Stream::kRear;
  if (message == "ODOM") return Stream::kOdometry;
  return Stream::kNone;
}

struct Token {
  size_t begin = 0, size = 0;
};

// The same separators as the CARMEN reader (space, tab, CR).
std::vector<Token> Tokenize(std::string_view line) {
  std::vector<Token> tokens;
  auto separator = [](char c) { return c == ' ' || c == '\t' || c == '\r'; };
  size_t i = 0;
  while (i < line.size()) {
    while (i < line.size() && separator(line[i])) ++i;
    if (i >= line.size()) break;
    size_t j = i;
    while (j < line.size() && !separator(line[j])) ++j;
    tokens.push_back({i, j - i});
    i = j;
  }
  return tokens;
}

// The whole (decompressed) file; zlib reads plain files as they are.
absl::StatusOr<std::string> ReadWholeFile(const std::string& path) {
  gzFile gz = gzopen(path.c_str(), "rb");
  if (gz == nullptr) {
    return absl::NotFoundError(absl::StrCat(path, ": cannot open: ", std::strerror(errno)));
  }
  gzbuffer(gz, 1 << 17);
  std::string text;
  char chunk[1 << 16];
  while (true) {
    const int n = gzread(gz, chunk, sizeof(chunk));
    if (n < 0) {
      int err = 0;
      const std::string message = gzerror(gz, &err);
      gzclose(gz);
      return absl::DataLossError(absl::StrCat(path, ": read error: ", message));
    }
    if (n == 0) break;
    text.append(chunk, size_t(n));
  }
  gzclose(gz);
  return text;
}

// Calls fn(line_number, line, has_newline) for every line, numbered as LineReader does.
template <typename Fn>
absl::Status ForEachLine(std::string_view text, Fn fn) {
  size_t pos = 0;
  int64_t number = 0;
  while (pos < text.size()) {
    const size_t nl = text.find('\n', pos);
    const size_t end = nl == std::string_view::npos ? text.size() : nl;
    if (absl::Status s = fn(++number, text.substr(pos, end - pos), nl != std::string_view::npos);
        !s.ok()) {
      return s;
    }
    pos = end + 1;
  }
  return absl::OkStatus();
}

absl::Status Changed(const std::string& path, int64_t line, std::string_view what) {
  return absl::InternalError(absl::StrCat(path, ":", line, ": ", std::string(what),
                                          " (the log changed since it was read?)"));
}

bool ParseDouble(std::string_view s, double* out) {
  if (!s.empty() && s.front() == '+') s.remove_prefix(1);
  const char* end = s.data() + s.size();
  auto [ptr, ec] = std::from_chars(s.data(), end, *out);
  return ec == std::errc() && ptr == end && std::isfinite(*out);
}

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

// One standard normal from the engine: Box–Muller on two 53-bit uniforms, u1 in (0, 1].
double StandardNormal(std::mt19937_64& engine) {
  constexpr double kScale = 1.0 / 9007199254740992.0;  // 2^-53
  const double u1 = double((engine() >> 11) + 1) * kScale;
  const double u2 = double(engine() >> 11) * kScale;
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * std::numbers::pi * u2);
}

}  // namespace

absl::Status OdometryPerturbation::Validate() const {
  if (!std::isfinite(rot_bias_deg_per_m)) {
    return absl::InvalidArgumentError("rot_bias_deg_per_m must be a finite number");
  }
  if (!std::isfinite(trans_scale) || trans_scale <= 0) {
    return absl::InvalidArgumentError(absl::StrCat("trans_scale must be > 0, got ", trans_scale));
  }
  if (!std::isfinite(rot_noise_deg_per_m) || rot_noise_deg_per_m < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("rot_noise_deg_per_m must be >= 0, got ", rot_noise_deg_per_m));
  }
  return absl::OkStatus();
}

absl::StatusOr<PerturbedCarmenLog> PerturbCarmenLog(const std::string& path,
                                                    const OdometryPerturbation& perturbation,
                                                    CarmenReaderOptions options) {
  if (absl::Status s = perturbation.Validate(); !s.ok()) return s;
  options.strict = true;
  absl::StatusOr<CarmenLog> read = ReadCarmenLog(path, options);
  if (!read.ok()) return read.status();
  PerturbedCarmenLog result;
  result.path = path;
  result.original = std::move(*read);
  const CarmenLog& in = result.original;
  if (in.scans.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": no front-laser scans (FLASER/ROBOTLASER1) to perturb"));
  }

  // File order of the pose-carrying records. The log was read strictly, so every line whose
  // message is one of them became a record of its stream, in order.
  absl::StatusOr<std::string> text = ReadWholeFile(path);
  if (!text.ok()) return text.status();
  std::vector<Stream> order;
  order.reserve(in.scans.size() + in.rear_scans.size() + in.odometry.size());
  absl::Status scanned = ForEachLine(*text, [&](int64_t, std::string_view line, bool) {
    const std::vector<Token> tok = Tokenize(line);
    if (!tok.empty()) {
      const Stream stream = StreamOf(line.substr(tok[0].begin, tok[0].size));
      if (stream != Stream::kNone) order.push_back(stream);
    }
    return absl::OkStatus();
  });
  if (!scanned.ok()) return scanned;
  const auto count = [&](Stream s) { return size_t(std::count(order.begin(), order.end(), s)); };
  if (count(Stream::kFront) != in.scans.size() || count(Stream::kRear) != in.rear_scans.size() ||
      count(Stream::kOdometry) != in.odometry.size()) {
    return absl::InternalError(absl::StrCat(path, ": record counts differ between two reads"));
  }

  const double k = perturbation.trans_scale;
  const double bias = perturbation.rot_bias_deg_per_m * kDegToRad;
  const double sigma = perturbation.rot_noise_deg_per_m * kDegToRad;

  // Front-scan chain.
  const size_t n = in.scans.size();
  std::vector<Pose2> chain(n);
  std::vector<double> length(n, 0.0), noise(n, 0.0);
  std::mt19937_64 engine(perturbation.seed);
  chain[0] = in.scans[0].odom_pose;
  for (size_t i = 1; i < n; ++i) {
    const Pose2 d = in.scans[i - 1].odom_pose.between(in.scans[i].odom_pose);
    length[i] = std::hypot(d.x(), d.y());
    noise[i] = sigma * length[i] * StandardNormal(engine);
    result.distance_m += length[i];
    chain[i] = chain[i - 1] * Pose2(k * d.x(), k * d.y(), d.theta() + bias * length[i] + noise[i]);
  }

  // Everything else, anchored to the previous front scan in file order.
  auto anchored = [&](const Pose2& pose, size_t front_seen) {
    if (front_seen == 0) {  // before the first front scan: integrate backwards from it
      const Pose2 e = pose.between(in.scans[0].odom_pose);
      const double t = std::hypot(e.x(), e.y());
      return chain[0] * Pose2(k * e.x(), k * e.y(), e.theta() + bias * t).inverse();
    }
    const size_t a = front_seen - 1;
    const Pose2 r = in.scans[a].odom_pose.between(pose);
    const double t = std::hypot(r.x(), r.y());
    double share = 0;
    if (a + 1 < n && length[a + 1] > 0) share = noise[a + 1] * std::min(1.0, t / length[a + 1]);
    return chain[a] * Pose2(k * r.x(), k * r.y(), r.theta() + bias * t + share);
  };

  CarmenLog& out = result.perturbed;
  out = in;
  size_t front = 0, rear = 0, odom = 0;
  for (Stream stream : order) {
    switch (stream) {
      case Stream::kFront: {
        LaserScan& s = out.scans[front];
        s.odom_pose = chain[front];
        s.laser_pose = s.odom_pose * s.base_from_laser;
        ++front;
        break;
      }
      case Stream::kRear: {
        LaserScan& s = out.rear_scans[rear++];
        s.odom_pose = anchored(s.odom_pose, front);
        s.laser_pose = s.odom_pose * s.base_from_laser;
        break;
      }
      case Stream::kOdometry: {
        OdometryReading& o = out.odometry[odom++];
        o.pose = anchored(o.pose, front);
        break;
      }
      case Stream::kNone:
        break;
    }
  }
  return result;
}

absl::Status WritePerturbedCarmenLog(const PerturbedCarmenLog& log, const std::string& out_path) {
  const std::string& path = log.path;
  absl::StatusOr<std::string> text = ReadWholeFile(path);
  if (!text.ok()) return text.status();
  std::string output;
  output.reserve(text->size() + text->size() / 8);
  size_t front = 0, rear = 0, odom = 0;
  absl::Status rewritten = ForEachLine(*text, [&](int64_t number, std::string_view line,
                                                  bool newline) -> absl::Status {
    const std::vector<Token> tok = Tokenize(line);
    const auto field = [&](size_t i) { return line.substr(tok[i].begin, tok[i].size); };
    const Stream stream = tok.empty() ? Stream::kNone : StreamOf(field(0));
    if (stream == Stream::kNone) {
      output.append(line);
      if (newline) output.push_back('\n');
      return absl::OkStatus();
    }
    const std::string_view message = field(0);
    // Token indices of the laser pose (or none) and the odometry / robot pose.
    size_t laser_at = 0, odom_at = 0;
    bool has_laser = true;
    if (message == "ODOM") {
      if (tok.size() != 10) return Changed(path, number, "ODOM: unexpected field count");
      has_laser = false;
      odom_at = 1;
    } else if (message == "FLASER" || message == "RLASER") {
      size_t readings = 0;
      if (tok.size() < 2 || !ParseIndex(field(1), &readings) || tok.size() != readings + 11) {
        return Changed(path, number, absl::StrCat(std::string(message), ": unexpected field count"));
      }
      laser_at = 2 + readings;
      odom_at = laser_at + 3;
    } else {  // ROBOTLASER1/2
      size_t readings = 0, remissions = 0;
      if (tok.size() < 10 || !ParseIndex(field(8), &readings) || tok.size() <= 9 + readings ||
          !ParseIndex(field(9 + readings), &remissions) ||
          tok.size() != 9 + readings + 1 + remissions + 14) {
        return Changed(path, number, absl::StrCat(std::string(message), ": unexpected field count"));
      }
      laser_at = 9 + readings + 1 + remissions;
      odom_at = laser_at + 3;
    }
    auto logged_pose = [&](size_t at, Pose2* pose) {
      double v[3];
      for (int i = 0; i < 3; ++i) {
        if (!ParseDouble(field(at + size_t(i)), &v[i])) return false;
      }
      *pose = Pose2(v[0], v[1], v[2]);
      return true;
    };
    Pose2 new_odom, new_laser;
    switch (stream) {
      case Stream::kFront:
      case Stream::kRear: {
        const std::vector<LaserScan>& scans =
            stream == Stream::kFront ? log.perturbed.scans : log.perturbed.rear_scans;
        size_t& index = stream == Stream::kFront ? front : rear;
        if (index >= scans.size()) return Changed(path, number, "more scans than were read");
        new_odom = scans[index++].odom_pose;
        break;
      }
      case Stream::kOdometry:
        if (odom >= log.perturbed.odometry.size()) {
          return Changed(path, number, "more ODOM messages than were read");
        }
        new_odom = log.perturbed.odometry[odom++].pose;
        break;
      case Stream::kNone:
        break;
    }
    std::string replacement[6];  // laser x y theta, odometry x y theta
    const std::string odom_fields[3] = {FormatNumber(new_odom.x()), FormatNumber(new_odom.y()),
                                        FormatNumber(new_odom.theta())};
    if (has_laser) {
      Pose2 logged_laser, logged_odom;
      if (!logged_pose(laser_at, &logged_laser) || !logged_pose(odom_at, &logged_odom)) {
        return Changed(path, number, absl::StrCat(std::string(message), ": pose is not a number"));
      }
      if (SamePose(logged_laser, logged_odom)) {
        for (int i = 0; i < 3; ++i) replacement[i] = odom_fields[i];
      } else {
        new_laser = new_odom * logged_odom.between(logged_laser);
        replacement[0] = FormatNumber(new_laser.x());
        replacement[1] = FormatNumber(new_laser.y());
        replacement[2] = FormatNumber(new_laser.theta());
      }
    }
    for (int i = 0; i < 3; ++i) replacement[3 + i] = odom_fields[i];

    size_t copied = 0;  // bytes of `line` already in the output
    for (size_t i = 0; i < tok.size(); ++i) {
      const std::string* value = nullptr;
      if (has_laser && i >= laser_at && i < laser_at + 3) value = &replacement[i - laser_at];
      if (i >= odom_at && i < odom_at + 3) value = &replacement[3 + i - odom_at];
      if (value == nullptr) continue;
      output.append(line.substr(copied, tok[i].begin - copied));
      output.append(*value);
      copied = tok[i].begin + tok[i].size;
    }
    output.append(line.substr(copied));
    if (newline) output.push_back('\n');
    return absl::OkStatus();
  });
  if (!rewritten.ok()) return rewritten;
  if (front != log.perturbed.scans.size() || rear != log.perturbed.rear_scans.size() ||
      odom != log.perturbed.odometry.size()) {
    return absl::InternalError(
        absl::StrCat(path, ": fewer records than were read (the log changed since it was read?)"));
  }
  return WriteFileAtomically(out_path, output);
}

}  // namespace adit::core
