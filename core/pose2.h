// SE(2) rigid transform / pose (x, y, theta). Composition reads right to left:
// map_from_scan = map_from_submap * submap_from_scan.
// Thread-safety: plain value type.
#pragma once

#include <cmath>
#include <numbers>
#include <string>

#include <Eigen/Core>

namespace adit::core {

// Wraps an angle to [-pi, pi) (NaN stays NaN). Idempotent: NormalizeAngle(NormalizeAngle(a)) ==
// NormalizeAngle(a), so a pose written and read back keeps its angle.
inline double NormalizeAngle(double a_rad) {
  if (a_rad >= -std::numbers::pi && a_rad < std::numbers::pi) return a_rad;
  double r = std::fmod(a_rad + std::numbers::pi, 2.0 * std::numbers::pi);
  if (r < 0) r += 2.0 * std::numbers::pi;
  const double wrapped = r - std::numbers::pi;
  // r + 2 pi rounds up to 2 pi exactly for an angle just below -pi (or -pi - 2 pi k): pi, which
  // the next normalisation would turn into -pi.
  return wrapped >= std::numbers::pi ? -std::numbers::pi : wrapped;
}

class Pose2 {
 public:
  Pose2() = default;
  Pose2(double x_m, double y_m, double theta_rad)
      : x_(x_m), y_(y_m), theta_(NormalizeAngle(theta_rad)) {}
  static Pose2 FromVector(const Eigen::Vector3d& v) { return Pose2(v.x(), v.y(), v.z()); }
  static Pose2 Identity() { return Pose2(); }

  double x() const { return x_; }
  double y() const { return y_; }
  double theta() const { return theta_; }
  Eigen::Vector2d translation() const { return {x_, y_}; }
  Eigen::Vector3d vector() const { return {x_, y_, theta_}; }
  Eigen::Matrix2d rotation() const {
    const double c = std::cos(theta_), s = std::sin(theta_);
    Eigen::Matrix2d r;
    r << c, -s, s, c;
    return r;
  }

  // this * other
  Pose2 operator*(const Pose2& o) const {
    const double c = std::cos(theta_), s = std::sin(theta_);
    return Pose2(x_ + c * o.x_ - s * o.y_, y_ + s * o.x_ + c * o.y_, theta_ + o.theta_);
  }
  Eigen::Vector2d operator*(const Eigen::Vector2d& p) const {
    const double c = std::cos(theta_), s = std::sin(theta_);
    return {x_ + c * p.x() - s * p.y(), y_ + s * p.x() + c * p.y()};
  }
  Pose2 inverse() const {
    const double c = std::cos(theta_), s = std::sin(theta_);
    return Pose2(-c * x_ - s * y_, s * x_ - c * y_, -theta_);
  }
  // this⁻¹ * other: the pose of `other` in the frame of this.
  Pose2 between(const Pose2& other) const { return inverse() * other; }

  bool IsFinite() const { return std::isfinite(x_) && std::isfinite(y_) && std::isfinite(theta_); }
  std::string ToString() const;

 private:
  double x_ = 0, y_ = 0, theta_ = 0;
};

// A pose with its time stamp (seconds, as in the source log).
struct TimedPose2 {
  double time_s = 0;
  Pose2 pose;
};

}  // namespace adit::core
