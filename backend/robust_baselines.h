// Robust back-ends that the lazy data association (backend/data_association/) is measured
// against on false loop closures (bench/data_association_bench, `adit graph optimize --robust`):
//   * DCS, Dynamic Covariance Scaling (Agarwal, Tipaldi, Spinello, Stachniss, Burgard, ICRA
//     2013): each loop closure's residual is scaled by s = min(1, 2Φ / (Φ + χ²)), χ² = eᵀΩe its
//     whitened squared residual. Solved in closed form as the M-estimator it is equivalent to,
//     ρ(χ²) = χ² for χ² ≤ Φ and Φ(3χ² − Φ)/(Φ + χ²) above (ρ' = s²), a Ceres loss function
//     (NewDcsLoss, used by CeresOptimizer for RobustLoss::Kind::kDcs with scale = Φ).
//   * GNC-TLS, graduated non-convexity with the truncated-least-squares loss (Yang, Antonante,
//     Tzoumas, Carlone, "Graduated non-convexity for robust spatial perception", RA-L 2020):
//     weights w_i ∈ [0, 1] per loop closure, alternated with weighted least-squares solves while
//     the surrogate's parameter μ grows from μ₀ = c̄² / (2 r²_max − c̄²) (r²_max the largest
//     loop-closure χ² of the plain least-squares solve) by `mu_factor` per round; the TLS weight
//     update is the paper's closed form
//         w = 1                          for χ² ≤ μ/(μ+1) c̄²,
//         w = c̄ √(μ(μ+1)) / √χ² − μ      between,
//         w = 0                          for χ² ≥ (μ+1)/μ c̄²,
//     c̄² the χ² threshold of the measurement's 3 dof (default p = 0.99: 11.34). Stops when every
//     weight is within `weight_tolerance` of 0 or 1, or after `max_rounds`; a last solve with the
//     binary weights follows. Sequential constraints (odometry) and priors keep weight 1.
// Thread-safety: pure functions over the optimizer they are given (one caller at a time).
#pragma once

#include <vector>

#include "absl/status/statusor.h"
#include "backend/optimizer.h"
#include "backend/types/constraint.h"

namespace ceres {
class LossFunction;
}  // namespace ceres

namespace adit::backend {

// DCS's loss with parameter Φ > 0 (χ² units); the caller owns it (Ceres takes ownership when it
// is given to a residual block).
ceres::LossFunction* NewDcsLoss(double phi);

// DCS's scale s = min(1, 2Φ / (Φ + χ²)) of a constraint whose whitened squared residual is chi2.
double DcsScale(double chi2, double phi);

struct GncOptions {
  double chi2_threshold = 11.345;  // c̄²: χ²₃ at p = 0.99
  double mu_factor = 1.4;          // μ ← mu_factor · μ per round (Yang et al.)
  int max_rounds = 100;
  double weight_tolerance = 1e-4;  // converged when every weight is this close to 0 or 1
  int round_max_iterations = 10;   // LM iterations of each round's warm solve

  absl::Status Validate() const;  // InvalidArgument naming the field
};

// TLS weight of a residual of whitened χ² `chi2` at surrogate parameter mu (the closed form).
double GncTlsWeight(double chi2, double mu, double chi2_threshold);

struct GncResult {
  std::vector<double> weights;  // per constraint, in the order given; 1 for the fixed ones
  int rounds = 0;
  double mu = 0;                // the last round's
  bool converged = false;       // the weights became binary within max_rounds
  SolveSummary first;           // the plain least-squares solve
  SolveSummary last;            // the final solve with the binary weights
};

// GNC-TLS over `constraints` (each added to `optimizer`, which must hold their nodes with their
// initial poses and no constraint yet): loop closures (every type but kSequential and kPrior)
// are weighted, the rest fixed at 1. `solve` bounds the first and the last solve. At the end the
// optimizer holds the constraints whose binary weight is 1 with their own information.
absl::StatusOr<GncResult> SolveGncTls(const std::vector<Constraint>& constraints,
                                      const GncOptions& options, const SolveOptions& solve,
                                      Optimizer* optimizer);

}  // namespace adit::backend
