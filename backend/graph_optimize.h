// Batch pose-graph optimisation of a file or an in-memory graph: load → initial guess (chordal
// relaxation by default, or spanning-tree odometry, or the file's vertices) → Ceres solve →
// statistics. Used by `adit graph optimize` and bench/posegraph_bench.
// χ² values are g2o's: Σ eᵀΩe over the constraints, Ω as stored, no robust loss applied.
// Thread-safety: pure functions.
#pragma once

#include <string>

#include "absl/status/statusor.h"
#include "backend/data_association/data_association.h"
#include "backend/optimizer.h"
#include "backend/pose_graph.h"
#include "backend/robust_baselines.h"
#include "core/g2o_io.h"

namespace adit::backend {

enum class InitMethod { kChordal, kOdometry, kGiven };
// kDcs: Dynamic Covariance Scaling on the loop closures (odometry plain); kGnc: graduated
// non-convexity with the truncated-least-squares loss on the loop closures, whose final binary
// weights are decisions (backend/robust_baselines.h).
enum class RobustMode { kNone, kHuber, kCauchy, kLazy, kDcs, kGnc };

absl::StatusOr<InitMethod> ParseInitMethod(const std::string& name);  // chordal|odometry|given
absl::StatusOr<RobustMode> ParseRobustMode(const std::string& name);  // none|huber|cauchy|lazy|dcs|gnc
const char* ToString(InitMethod method);
const char* ToString(RobustMode mode);

struct GraphOptimizeOptions {
  InitMethod init = InitMethod::kChordal;
  RobustMode robust = RobustMode::kNone;
  double robust_scale = 1.0;  // huber, cauchy: in standard deviations of the whitened residual
  double dcs_phi = 1.0;       // kDcs: Φ in χ² units (Agarwal et al.'s default 1)
  GncOptions gnc;             // kGnc
  SolveOptions solve;
  // kLazy: every non-sequential edge (|from − to| ≠ 1) is a hypothesis of the data-association
  // search, decided in the order a robot would meet it (by its newer vertex).
  DataAssociationOptions association;
  core::PoseGraphFormat format = core::PoseGraphFormat::kAuto;

  GraphOptimizeOptions() {
    solve.max_iterations = 100;
    solve.function_tolerance = 1e-7;
  }
};

struct GraphOptimizeResult {
  int vertices = 0;
  int edges = 0;
  InitMethod init = InitMethod::kChordal;
  double given_chi2 = -1;    // χ² at the file's vertices, −1 when it has none (for every node)
  double initial_chi2 = 0;   // χ² at the initial guess the solver starts from
  double final_chi2 = 0;
  int iterations = 0;
  bool converged = false;
  std::string solver_message;
  double seconds_read = 0;
  double seconds_init = 0;
  double seconds_solve = 0;
  double seconds_total = 0;
  PoseGraph graph;           // with the optimised poses; kLazy, kGnc: rejected edges kRejected
  // kGnc only: its rounds and whether its weights became binary.
  int gnc_rounds = 0;
  bool gnc_converged = false;
  // kLazy (and kGnc for the two counts).
  int loop_closures_accepted = 0;
  int loop_closures_rejected = 0;
  AssociationStats association;
  double seconds_search = 0;  // the incremental search (inside seconds_solve)
};

// Initial guess in place. kGiven: FailedPrecondition unless every node has a pose.
absl::Status InitializeGraph(InitMethod method, PoseGraph* graph);

// An optimisation that would end (or start) with a χ² or a pose that is not finite is an error
// naming it, never a result (see CeresOptimizer::Solve, ChordalInitialize); OptimizeGraphFile
// prefixes errors after the read with the path.
absl::StatusOr<GraphOptimizeResult> OptimizeGraph(PoseGraph graph, const GraphOptimizeOptions& options);
absl::StatusOr<GraphOptimizeResult> OptimizeGraphFile(const std::string& path,
                                                      const GraphOptimizeOptions& options);

}  // namespace adit::backend
