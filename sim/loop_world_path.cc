#include "sim/loop_world_path.h"

#include <cmath>

#include <Eigen/Core>

namespace adit::sim {

std::vector<core::Pose2> LoopWorldPath(const LoopWorldPathOptions& options) {
  const std::vector<Eigen::Vector2d> corners = {{-8.5, -5.5}, {8.5, -5.5}, {8.5, 5.5}, {-8.5, 5.5}};
  double heading = options.start_corner * M_PI / 2;
  const Eigen::Vector2d start = corners[size_t(options.start_corner % 4)];
  std::vector<core::Pose2> out(size_t(options.standstill_poses),
                               core::Pose2(start.x(), start.y(), heading));
  const double turn_deg = 90.0 / options.turn_steps;
  const double deg = M_PI / 180.0;
  for (int leg = options.start_corner; leg < options.start_corner + options.legs; ++leg) {
    const Eigen::Vector2d a = corners[size_t(leg % 4)], b = corners[size_t((leg + 1) % 4)];
    const double len = (b - a).norm();
    for (double s = 0; s < len; s += options.step_m) {
      const Eigen::Vector2d p = a + (b - a) * (s / len);
      out.emplace_back(p.x(), p.y(), heading);
    }
    for (int k = 1; k <= options.turn_steps; ++k) out.emplace_back(b.x(), b.y(), heading + k * turn_deg * deg);
    heading += M_PI / 2;
  }
  return out;
}

}  // namespace adit::sim
