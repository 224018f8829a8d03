// A small pose-graph optimiser interface (slam_toolbox's solver plugin shape): nodes with
// initial poses, relative-pose constraints that can be added and removed between solves, fixed
// nodes, solve with options, read poses and a summary. The objective is g2o's
// Σ ρ_k(‖U_k e_k‖²), e = t2v(Z⁻¹·(X_i⁻¹·X_j)), U_k the upper Cholesky factor of Ω_k, ρ_k the
// constraint's robust loss (identity by default). The gauge of every connected component that
// has no fixed node is fixed at its first (smallest-id) node.
// Thread-safety: none; one owner thread.
#pragma once

#include <map>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "backend/types/constraint.h"
#include "core/ids.h"
#include "core/pose2.h"

namespace adit::backend {

// Robust loss on the whitened residual; `scale` is in standard deviations (the residual is
// already scaled by the constraint's information), so a scale of ~1-3 suits any information.
// kDcs (Dynamic Covariance Scaling, backend/robust_baselines.h): `scale` is DCS's Φ, in χ² units.
struct RobustLoss {
  enum class Kind { kNone, kHuber, kCauchy, kDcs };
  Kind kind = Kind::kNone;
  double scale = 1.0;
};

struct SolveOptions {
  int max_iterations = 50;
  // Stop when the relative decrease of the cost in one step is below this.
  double function_tolerance = 1e-8;
  double gradient_tolerance = 1e-10;
  // Gauss-Newton-regime stop: end after an accepted step whose actual/predicted decrease ratio is
  // within 5% of 1 (the quadratic model is exact there) and whose relative decrease is below this;
  // the next step would change the cost by about its square (measured ≤ 1e-8 relative on every
  // graph of bench/posegraph_bench), so the factorisation that Ceres' function_tolerance needs
  // to notice convergence is saved. 0 disables.
  double quadratic_stop_relative_decrease = 1e-3;
  double parameter_tolerance = 1e-10;
  // Levenberg-Marquardt's initial trust-region radius: large = Gauss-Newton-like first steps
  // (right from a good initial guess), small = cautious. Ceres damps the Jacobi-scaled normal
  // equations by 1/radius; pose graphs have low-frequency modes (the whole chain bending) with
  // eigenvalues far below 1e-4 after scaling, so a moderate radius such as 1e4 damps exactly the
  // modes a loop closure must move: measured, 10-15 iterations instead of 3 on every graph of
  // bench/posegraph_bench. The price of 1e12 is a few quickly-rejected steps after a large change.
  double initial_trust_region_radius = 1e12;
  int num_threads = 2;
  double max_time_s = 1e9;
  // Sparse Cholesky behind Ceres' SPARSE_NORMAL_CHOLESKY. Measured on city10000 here (Debian's
  // SuiteSparse 5.12 with ATLAS BLAS): Eigen's simplicial LDLT factorises in about half the time of
  // CHOLMOD's supernodal factorisation, so it is the default; SuiteSparse stays selectable.
  enum class SparseLibrary { kEigen, kSuiteSparse };
  SparseLibrary sparse_library = SparseLibrary::kEigen;
  // Non-empty: a local solve, only these nodes move (every other node is held, as a fixed node
  // is); the summary's χ² is still over every constraint. Unknown ids are ignored.
  std::vector<core::SubmapId> variable_nodes;
};

struct SolveSummary {
  double initial_chi2 = 0;   // Σ eᵀΩe (no robust loss) before the solve
  double final_chi2 = 0;     // and after
  int iterations = 0;        // LM steps (accepted + rejected), not counting the initial state
  double seconds = 0;        // wall time of Solve
  bool converged = false;
  std::string message;
};

class Optimizer {
 public:
  virtual ~Optimizer() = default;

  // Adds node `id` with initial pose, or resets the estimate of an existing one.
  virtual void SetPose(const core::SubmapId& id, const core::Pose2& map_from_node) = 0;
  // NotFound for unknown nodes.
  virtual absl::Status SetFixed(const core::SubmapId& id, bool fixed) = 0;
  // Both endpoints must have been added (NotFound otherwise); AlreadyExists for a used id;
  // InvalidArgument when the information is not SPD or the loss scale is not positive.
  virtual absl::Status AddConstraint(const Constraint& constraint, const RobustLoss& loss = {}) = 0;
  virtual absl::Status RemoveConstraint(const core::ConstraintId& id) = 0;
  virtual bool HasConstraint(const core::ConstraintId& id) const = 0;

  virtual absl::StatusOr<SolveSummary> Solve(const SolveOptions& options = {}) = 0;

  virtual absl::StatusOr<core::Pose2> Pose(const core::SubmapId& id) const = 0;
  virtual std::map<core::SubmapId, core::Pose2> Poses() const = 0;
  // Σ eᵀΩe (no robust loss) over all constraints at the current estimate.
  virtual double Chi2() const = 0;
  virtual int num_nodes() const = 0;
  virtual int num_constraints() const = 0;
};

}  // namespace adit::backend
