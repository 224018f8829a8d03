// Odometry perturbation of CARMEN logs (`adit log perturb`): re-integrates the raw odometry of a
// log with a heading bias, a translation scale and Gaussian heading noise, so that a front-end's
// robustness to bad odometry can be measured on real laser data. Only poses change: ranges,
// timestamps, velocities and every other message are kept.
//
// Model, on the front-laser scans (FLASER, ROBOTLASER1) in file order. With F_i the logged robot
// base pose (LaserScan::odom_pose) of scan i and d_i = F_{i-1}⁻¹ · F_i = (dx, dy, dθ) its increment
// in the frame of the previous scan, s_i = ‖(dx, dy)‖ (metres, of the ORIGINAL increment):
//   d'_i = (k·dx, k·dy, dθ + b·s_i + n_i),    n_i = σ·s_i·z_i,  z_i ~ N(0, 1)
//   F'_0 = F_0,  F'_i = F'_{i-1} · d'_i
// where k = trans_scale, b = rot_bias_deg_per_m and σ = rot_noise_deg_per_m (both in radians
// internally). So the heading noise of an increment has standard deviation σ·s_i (proportional
// to the increment's length, not to its square root): over a path of increments s_1..s_m the
// accumulated heading noise has standard deviation σ·sqrt(Σ s_i²), which depends on how densely
// the log is sampled. A pure rotation (s_i = 0) gets neither bias nor noise; the heading bias is
// positive counter-clockwise. z_i is drawn for every increment (also when σ = 0) from
// std::mt19937_64(seed) by Box–Muller on two 53-bit uniforms (not std::normal_distribution,
// whose algorithm differs between standard libraries), so a seed gives the same log everywhere.
// Every scan's laser pose becomes F'_i · base_from_laser.
//
// Other pose-carrying records (RLASER, ROBOTLASER2, ODOM) follow the front-scan chain, anchored
// by FILE order (timestamps run backwards in some logs) to the previous front scan a: with
// r = F_a⁻¹ · P = (rx, ry, rθ), t = ‖(rx, ry)‖, the record's pose becomes
//   P' = F'_a · (k·rx, k·ry, rθ + b·t + n_{a+1}·min(1, t / s_{a+1}))
// (a share of the next increment's noise draw; none after the last front scan or when
// s_{a+1} = 0), so a record logged at the pose of the next front scan gets that scan's perturbed
// pose. Records before the first front scan are integrated backwards from it: with
// e = P⁻¹ · F_0, P' = F_0 · (k·e.x, k·e.y, e.θ + b·‖e.xy‖)⁻¹ (no noise). Rear scans' laser poses
// become P' · base_from_laser. ODOM velocities (tv, rv, accel) are not changed.
//
// Writing rewrites the ORIGINAL lines of the input (core/carmen_line.h), replacing only the pose
// fields (FLASER/RLASER laser and odometry pose, ROBOTLASER1/2 laser and robot pose, ODOM x y
// theta) with 6-decimal numbers (the CARMEN convention; 1 µm, 1 µrad); every other byte,
// including comments, PARAM lines, unknown messages, range strings and line endings, is copied.
// The laser pose written is P' · (logged odom⁻¹ · logged laser), and exactly the odometry pose
// when the two were logged equal (so the reader applies PARAM robot_*laser_offset again). Gzip
// when the path ends in .gz.
//
// Errors: the log is read strictly (a malformed line would not be rewritten): the first one is
// InvalidArgument "PATH:LINE: reason" (core/carmen_reader.h); a log without front-laser scans and
// invalid parameters (non-finite, trans_scale <= 0, rot_noise < 0) are InvalidArgument too.
// Thread-safety: pure functions (reentrant).
#pragma once

#include <cstdint>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "core/carmen_reader.h"

namespace adit::core {

struct OdometryPerturbation {
  double rot_bias_deg_per_m = 0;   // b: heading added per metre of each increment (CCW positive)
  double trans_scale = 1.0;        // k: translation of each increment multiplied by this (> 0)
  double rot_noise_deg_per_m = 0;  // σ: heading noise std of an increment = σ · its length (>= 0)
  uint64_t seed = 0;               // std::mt19937_64 seed of the noise

  // InvalidArgument naming the bad parameter.
  absl::Status Validate() const;
};

struct PerturbedCarmenLog {
  std::string path;     // the input log
  CarmenLog original;   // as read by ReadCarmenLog (strict)
  CarmenLog perturbed;  // the same with odom_pose / laser_pose / odometry pose perturbed
  double distance_m = 0;  // Σ s_i: length of the original front-scan odometry path
};

// Reads `path` (options.strict is forced on) and perturbs its poses as described above.
absl::StatusOr<PerturbedCarmenLog> PerturbCarmenLog(const std::string& path,
                                                    const OdometryPerturbation& perturbation,
                                                    CarmenReaderOptions options = {});

// Rewrites log.path with log.perturbed's poses into out_path (atomically; gzip for ".gz").
// Fails (naming the line) if the input no longer matches `log`.
absl::Status WritePerturbedCarmenLog(const PerturbedCarmenLog& log, const std::string& out_path);

}  // namespace adit::core
