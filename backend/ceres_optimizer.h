// Optimizer over ONE persistent ceres::Problem (enable_fast_removal): a residual block per
// constraint, kept in a map so constraints come and go between solves without rebuilding; poses
// are 3-vectors (x, y, θ) with the angle error wrapped to [-π, π); sparse normal Cholesky (Eigen's
// simplicial LDLᵀ by default, SuiteSparse's CHOLMOD selectable: SolveOptions::sparse_library);
// Levenberg-Marquardt with a large initial trust region (Gauss-Newton-like from a good
// initial guess); the gauge of each connected component without a fixed node is fixed at its
// smallest node id, recomputed before every solve (components join when a constraint links them).
// Residual: g2o's e = t2v(Z⁻¹·(X_i⁻¹·X_j)) weighted by the UPPER Cholesky factor U of Ω
// (Ω = UᵀU, so ‖U e‖² = eᵀΩe), with analytic Jacobians (tested against automatic
// differentiation). Ceres' examples/slam/pose_graph_2d uses the lower factor and expresses the
// translation error in the wrong frame; this does neither.
// Solve never reports a non-finite result: χ² not finite before the solve is InvalidArgument
// naming the node or constraint ("solve: the χ² of constraint 3 (0/0 -> 0/1) is not finite
// before the solve ..."), and after it InternalError ("... became non-finite"); the estimate
// then holds what Ceres left (MapBuilder rolls it back).
// Thread-safety: none; one owner thread.
#pragma once

#include <memory>

#include "backend/optimizer.h"

namespace ceres {
class CostFunction;
}

namespace adit::backend {

struct CeresOptimizerOptions {
  // Ceres' enable_fast_removal: O(1) RemoveConstraint (the server's incremental graph). A
  // one-shot batch solve that never removes turns it off: building and tearing down the
  // problem is cheaper (no per-block hash sets).
  bool fast_removal = true;
};

class CeresOptimizer : public Optimizer {
 public:
  explicit CeresOptimizer(const CeresOptimizerOptions& options = {});
  ~CeresOptimizer() override;
  CeresOptimizer(const CeresOptimizer&) = delete;
  CeresOptimizer& operator=(const CeresOptimizer&) = delete;

  void SetPose(const core::SubmapId& id, const core::Pose2& map_from_node) override;
  absl::Status SetFixed(const core::SubmapId& id, bool fixed) override;
  absl::Status AddConstraint(const Constraint& constraint, const RobustLoss& loss = {}) override;
  absl::Status RemoveConstraint(const core::ConstraintId& id) override;
  bool HasConstraint(const core::ConstraintId& id) const override;
  absl::StatusOr<SolveSummary> Solve(const SolveOptions& options = {}) override;
  absl::StatusOr<core::Pose2> Pose(const core::SubmapId& id) const override;
  std::map<core::SubmapId, core::Pose2> Poses() const override;
  double Chi2() const override;
  int num_nodes() const override;
  int num_constraints() const override;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Cost functions over parameter blocks (x_i, y_i, θ_i), (x_j, y_j, θ_j) with residual U·e for the
// measurement `from_to` and information Ω (SPD; the caller checks). The caller owns the result.
ceres::CostFunction* CreatePoseGraph2dCostFunction(const core::Pose2& from_to,
                                                   const Eigen::Matrix3d& information);
ceres::CostFunction* CreateAutoDiffPoseGraph2dCostFunction(const core::Pose2& from_to,
                                                           const Eigen::Matrix3d& information);

}  // namespace adit::backend
