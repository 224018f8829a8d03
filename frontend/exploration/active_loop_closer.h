// Active loop closing (seed 001 §IV, Algorithm 1; docs/design.md "Exploration"): while the
// frontier explorer explores, every particle keeps a topological map (TopologicalMap) and the
// filter's pose uncertainty H(t) is tracked. When the particle s* with the largest weight has a
// loop opportunity — a node whose grid path from the robot is shorter than c1 (6 m) while its
// topological distance from the robot's current node is longer than c2 (20 m) — and H(t) exceeds
// the threshold, the robot drives to that node (the entry point x_te) and follows the path it took
// after it was there before (the topological shortest path from x_te to the current node, a
// node every ~2.5 m), round again from x_te if it gets to the end, until the stop rule says stop:
//   kEntryUncertainty (`te`, the paper's rule): continue while H(t) > H(t_e) and H(t) > threshold,
//     H(t_e) the uncertainty when s* was last at the entry node, so particles an outer, still
//     open loop needs are not depleted;
//   kThreshold (`threshold`): continue while H(t) > threshold.
// Besides, at most max_rounds rounds and max_duration_s. Then frontier exploration resumes.
// H(t) = PoseCloudUncertainty: the area of the PCA-oriented bounding box of the particles'
// positions (the formula is in the function's comment), averaged over uncertainty_window steps.
// Thread-safety: one caller (the exploration loop).
#pragma once

#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "absl/status/status.h"
#include "core/pose2.h"
#include "frontend/exploration/exploration_grid.h"
#include "frontend/exploration/topological_map.h"

namespace adit::exploration {

enum class LoopStopRule { kEntryUncertainty, kThreshold };
const char* ToString(LoopStopRule rule);  // "te" | "threshold"

struct LoopClosingOptions {
  double node_spacing_m = 2.5;      // c, (0, 100] m
  double visibility_range_m = 8.0;  // nodes farther are not visible, (0, 100] m
  double entry_grid_m = 6.0;        // c1: grid path to the entry node below this, (0, 1e3] m
  double loop_topo_m = 20.0;        // c2: topological distance above this, (c1, 1e4] m
  LoopStopRule stop = LoopStopRule::kEntryUncertainty;
  // H threshold: start above it, stop at or below it, [0, 1e6] m². The RBPF's improved proposal
  // keeps the cloud within centimetres (H ~1e-4 to 3e-3 m² in corridor_loop with 10 particles),
  // so the default (a 3 mm box) lets every opportunity start a loop closing, and the threshold
  // rule then follows the loop until max_rounds, the paper's failing case.
  double threshold_m2 = 1e-5;
  double waypoint_reached_m = 1.0;  // a path node this close is passed, (0, 10] m
  int max_rounds = 3;               // of the loop per closing, [1, 100]
  double max_duration_s = 900;      // per closing, (0, 1e6] s
  double robot_radius_m = 0.3;      // the grid path's disc (the explorer's), [0, 5] m
  // H(t) is the mean of PoseCloudUncertainty over the last this many filter steps, [1, 1000]:
  // the RBPF's cloud collapses at each resampling and spreads again in a few steps, so one
  // step's box is mostly the phase of that cycle; 1 is the paper's instantaneous H.
  int uncertainty_window = 10;
  absl::Status Validate() const;
};

// H(t): with normalised weights w̃_i = exp(l_i − logsumexp(l)) of the positions p_i, the weighted
// mean μ = Σ w̃_i p_i and covariance Σ = Σ w̃_i (p_i − μ)(p_i − μ)ᵀ; its eigenvectors e_1, e_2;
// over the particles with w̃_i ≥ 0.01 / N (those resampling would almost surely drop do not widen
// the box), the extents L_k = max_i e_kᵀ p_i − min_i e_kᵀ p_i; H = max(L_1, r) · max(L_2, r) in m²,
// r = 1 mm (a collapsed cloud has a tiny, not a zero, box). Positions only: the heading's spread
// turns into position spread as the robot drives on, and a box over (x, y, θ) mixes metres with
// radians, so its PCA axes would depend on the units (RbpfStep::cloud_volume is that variant).
double PoseCloudUncertainty(const std::vector<core::Pose2>& poses,
                            const std::vector<double>& log_weights);

// Continue following the loop? (Algorithm 1's while condition for the rule.)
bool ContinueLoopClosing(LoopStopRule rule, double h, double h_entry, double threshold);

struct LoopOpportunity {
  int entry = -1;  // node index in the topological map
  Eigen::Vector2d entry_m = Eigen::Vector2d::Zero();
  double grid_m = 0;  // grid path from the robot
  double topo_m = 0;  // topological distance from the current node
};
// I(s) of seed 001 eq. 6 for one particle, and its node closest to the robot along the grid:
// nodes with a grid path (a disc of robot_radius_m on `grid`, from robot_m; a node in the
// clearance margin is reached from a fitting cell within 0.5 m) shorter than entry_grid_m and a
// topological distance longer than loop_topo_m. None: no opportunity.
std::optional<LoopOpportunity> FindLoopOpportunity(const TopologicalMap& topo,
                                                   const ExplorationGrid& grid,
                                                   const Eigen::Vector2d& robot_m,
                                                   const LoopClosingOptions& options);

struct LoopClosingRecord {
  Eigen::Vector2d entry_m = Eigen::Vector2d::Zero(), exit_m = Eigen::Vector2d::Zero();
  double start_s = 0, entry_s = 0, end_s = 0;  // started, reached the entry point, stopped
  double h_start = 0, h_entry_last = 0, h_end = 0;  // H(t) at start, H(t_e), H(t) at the end
  double topo_m = 0;   // the loop's topological length at the start
  int path_nodes = 0;  // nodes of the path to follow
  int rounds = 0;      // complete rounds driven
  std::string reason;  // why it stopped: uncertainty | max_rounds | max_duration | unreachable |
                       // run_end (still closing when the run ended)
};

class ActiveLoopCloser {
 public:
  // Line of sight between two points on particle i's map.
  using ParticleVisibility =
      std::function<bool(int particle, const Eigen::Vector2d& from, const Eigen::Vector2d& to)>;

  explicit ActiveLoopCloser(const LoopClosingOptions& options);

  // After each filter step: the particles' poses and log weights; `parents` the resampling's
  // picks (particle i is a copy of parents[i]; empty when it did not resample).
  void OnFilterStep(const std::vector<core::Pose2>& poses, const std::vector<double>& log_weights,
                    const std::vector<int>& parents, const ParticleVisibility& visible,
                    double time_s);

  // Each decision, for the best particle: the point to drive to while closing a loop; none: the
  // frontier explorer decides. `grid` is the best particle's map.
  std::optional<Eigen::Vector2d> Decide(int best, const ExplorationGrid& grid,
                                        const Eigen::Vector2d& robot_m, double time_s);
  // The planner found no route to the current waypoint: skip it (after 3 in a row, stop).
  void ReportUnreachable(const Eigen::Vector2d& robot_m, double time_s);
  // The run ends: a loop closing still going on is recorded, stopped with reason `run_end`.
  void Finish(const Eigen::Vector2d& robot_m, double time_s) {
    if (active_) Stop(robot_m, time_s, "run_end");
  }

  bool closing() const { return active_.has_value(); }
  double uncertainty() const { return history_.empty() ? 0 : history_.back(); }
  const std::vector<LoopClosingRecord>& records() const { return records_; }
  // Decisions (not closing) that found a loop opportunity, whether H(t) started one or not.
  int64_t opportunities() const { return opportunities_; }
  const std::vector<TopologicalMap>& maps() const { return maps_; }

 private:
  struct Active {
    LoopClosingRecord record;
    std::vector<Eigen::Vector2d> path;  // entry first
    size_t next = 0;                    // waypoint to reach
    int failures = 0;                   // unreachable waypoints in a row
  };
  void Start(const LoopOpportunity& o, const TopologicalMap& topo, double time_s);
  void Stop(const Eigen::Vector2d& robot_m, double time_s, const char* reason);

  LoopClosingOptions options_;
  std::vector<TopologicalMap> maps_;
  std::vector<double> raw_;      // PoseCloudUncertainty after each filter step
  std::vector<double> history_;  // H(t) (the window's mean) after each filter step
  std::optional<Active> active_;
  std::vector<LoopClosingRecord> records_;
  int64_t opportunities_ = 0;
};

}  // namespace adit::exploration
