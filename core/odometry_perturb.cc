#include "core/odometry_perturb.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <random>
#include <vector>

#include "absl/strings/str_cat.h"
#include "core/carmen_line.h"
#include "core/line_reader.h"

namespace adit::core {
namespace {

constexpr double kDegToRad = std::numbers::pi / 180.0;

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

  // File order: a record other than a front scan is anchored to the front scans before it.
  if (in.scan_lines.size() != in.scans.size() || in.rear_scan_lines.size() != in.rear_scans.size() ||
      in.odometry_lines.size() != in.odometry.size()) {
    return absl::InternalError(absl::StrCat(path, ": the reader gave no line numbers"));
  }
  const auto front_before = [&](int64_t line) {
    return size_t(std::upper_bound(in.scan_lines.begin(), in.scan_lines.end(), line) -
                  in.scan_lines.begin());
  };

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
  for (size_t i = 0; i < n; ++i) {
    LaserScan& s = out.scans[i];
    s.odom_pose = chain[i];
    s.laser_pose = s.odom_pose * s.base_from_laser;
  }
  for (size_t i = 0; i < out.rear_scans.size(); ++i) {
    LaserScan& s = out.rear_scans[i];
    s.odom_pose = anchored(s.odom_pose, front_before(in.rear_scan_lines[i]));
    s.laser_pose = s.odom_pose * s.base_from_laser;
  }
  for (size_t i = 0; i < out.odometry.size(); ++i) {
    OdometryReading& o = out.odometry[i];
    o.pose = anchored(o.pose, front_before(in.odometry_lines[i]));
  }
  return result;
}

absl::Status WritePerturbedCarmenLog(const PerturbedCarmenLog& log, const std::string& out_path) {
  std::string output;
  size_t front = 0, rear = 0, odom = 0;
  absl::Status rewritten = ForEachCarmenLine(log.path, [&](const CarmenLine& line) -> absl::Status {
    const CarmenLog& out = log.perturbed;
    switch (line.stream()) {
      case CarmenStream::kNone:
        line.AppendTo(&output);
        return absl::OkStatus();
      case CarmenStream::kFront:
      case CarmenStream::kRear: {
        const bool is_front = line.stream() == CarmenStream::kFront;
        const std::vector<LaserScan>& scans = is_front ? out.scans : out.rear_scans;
        size_t& index = is_front ? front : rear;
        if (index >= scans.size()) return line.Changed("more scans than were read");
        line.AppendWithPose(scans[index++].odom_pose, &output);
        return absl::OkStatus();
      }
      case CarmenStream::kOdometry:
        if (odom >= out.odometry.size()) return line.Changed("more ODOM messages than were read");
        line.AppendWithPose(out.odometry[odom++].pose, &output);
        return absl::OkStatus();
    }
    return absl::OkStatus();
  });
  if (!rewritten.ok()) return rewritten;
  if (front != log.perturbed.scans.size() || rear != log.perturbed.rear_scans.size() ||
      odom != log.perturbed.odometry.size()) {
    return absl::InternalError(
        absl::StrCat(log.path, ": fewer records than were read (the log changed since it was read?)"));
  }
  return WriteFileAtomically(out_path, output);
}

}  // namespace adit::core
