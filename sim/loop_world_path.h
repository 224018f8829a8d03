// Scripted ground-truth paths through MakeLoopWorld() for tests: the robot stands still for
// `standstill_poses` poses (as on the real logs, so the first submap has content before it
// moves), then drives `legs` corridor legs counter-clockwise along the corridors' centre line
// (corners (±8.5, ±5.5)) from corner `start_corner` (0 = bottom left, 1 = bottom right, ...),
// `step_m` per pose on the straight parts, turning in place at each corner in `turn_steps` steps
// of 90° / turn_steps. No controller, no noise: poses are exact (sim/robot_simulator.h drives a
// robot with a controller instead).
// Thread-safety: pure function.
#pragma once

#include <vector>

#include "core/pose2.h"

namespace adit::sim {

struct LoopWorldPathOptions {
  int start_corner = 0;
  int legs = 4;
  double step_m = 0.1;
  int standstill_poses = 10;
  int turn_steps = 15;
};

std::vector<core::Pose2> LoopWorldPath(const LoopWorldPathOptions& options = {});

}  // namespace adit::sim
