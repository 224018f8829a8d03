#include "backend/robust_baselines.h"

#include <algorithm>
#include <cmath>

#include <ceres/loss_function.h>

#include "absl/strings/str_cat.h"
#include "backend/pose_graph.h"

namespace adit::backend {
namespace {

// ρ(s) = s for s ≤ Φ, Φ(3s − Φ)/(Φ + s) above: ρ'(s) = (2Φ/(Φ + s))² = DCS's s², so the
// M-estimator's normal equations are DCS's scaled ones.
class DcsLoss final : public ceres::LossFunction {
 public:
  explicit DcsLoss(double phi) : phi_(phi) {}
  void Evaluate(double s, double rho[3]) const override {
    if (s <= phi_) {
      rho[0] = s;
      rho[1] = 1.0;
      rho[2] = 0.0;
      return;
    }
    const double d = phi_ + s;
    rho[0] = phi_ * (3.0 * s - phi_) / d;
    rho[1] = 4.0 * phi_ * phi_ / (d * d);
    rho[2] = -8.0 * phi_ * phi_ / (d * d * d);
  }

 private:
  const double phi_;
};

bool Weighted(const Constraint& c) {
  return c.type != ConstraintType::kSequential && c.type != ConstraintType::kPrior;
}

// Whitened χ² of every constraint at the optimizer's estimate.
std::vector<double> Chi2s(const std::vector<Constraint>& constraints, const Optimizer& optimizer) {
  const std::map<core::SubmapId, core::Pose2> poses = optimizer.Poses();
  std::vector<double> chi2(constraints.size(), 0.0);
  for (size_t i = 0; i < constraints.size(); ++i) {
    const Constraint& c = constraints[i];
    const Eigen::Vector3d e = ConstraintError(poses.at(c.from), poses.at(c.to), c.from_to);
    chi2[i] = e.dot(c.information * e);
  }
  return chi2;
}

// Puts constraint i in the problem with weight w (out of it at w = 0).
absl::Status SetWeight(const Constraint& c, double w, double* current, Optimizer* optimizer) {
  if (w == *current) return absl::OkStatus();
  if (*current > 0) {
    if (absl::Status s = optimizer->RemoveConstraint(c.id); !s.ok()) return s;
  }
  *current = w;
  if (w <= 0) return absl::OkStatus();
  Constraint weighted = c;
  weighted.information *= w;
  return optimizer->AddConstraint(weighted);
}

}  // namespace

ceres::LossFunction* NewDcsLoss(double phi) { return new DcsLoss(phi); }

double DcsScale(double chi2, double phi) { return std::min(1.0, 2.0 * phi / (phi + chi2)); }

absl::Status GncOptions::Validate() const {
  if (!(chi2_threshold > 0)) {
    return absl::InvalidArgumentError(
        absl::StrCat("gnc chi2_threshold must be > 0, got ", chi2_threshold));
  }
  if (!(mu_factor > 1)) {
    return absl::InvalidArgumentError(absl::StrCat("gnc mu_factor must be > 1, got ", mu_factor));
  }
  if (max_rounds < 1) {
    return absl::InvalidArgumentError(absl::StrCat("gnc max_rounds must be >= 1, got ", max_rounds));
  }
  if (!(weight_tolerance >= 0 && weight_tolerance < 0.5)) {
    return absl::InvalidArgumentError(
        absl::StrCat("gnc weight_tolerance must be in [0, 0.5), got ", weight_tolerance));
  }
  if (round_max_iterations < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("gnc round_max_iterations must be >= 1, got ", round_max_iterations));
  }
  return absl::OkStatus();
}

double GncTlsWeight(double chi2, double mu, double chi2_threshold) {
  if (chi2 <= mu / (mu + 1.0) * chi2_threshold) return 1.0;
  if (chi2 >= (mu + 1.0) / mu * chi2_threshold) return 0.0;
  const double w = std::sqrt(chi2_threshold * mu * (mu + 1.0) / chi2) - mu;
  return std::clamp(w, 0.0, 1.0);
}

absl::StatusOr<GncResult> SolveGncTls(const std::vector<Constraint>& constraints,
                                      const GncOptions& options, const SolveOptions& solve,
                                      Optimizer* optimizer) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  GncResult result;
  result.weights.assign(constraints.size(), 0.0);
  for (size_t i = 0; i < constraints.size(); ++i) {
    if (absl::Status s = SetWeight(constraints[i], 1.0, &result.weights[i], optimizer); !s.ok()) {
      return s;
    }
  }
  absl::StatusOr<SolveSummary> summary = optimizer->Solve(solve);
  if (!summary.ok()) return summary.status();
  result.first = *summary;
  const double c2 = options.chi2_threshold;
  std::vector<double> chi2 = Chi2s(constraints, *optimizer);
  double max_chi2 = 0;
  for (size_t i = 0; i < constraints.size(); ++i) {
    if (Weighted(constraints[i])) max_chi2 = std::max(max_chi2, chi2[i]);
  }
  result.converged = max_chi2 <= c2;  // every loop closure fits: the weights stay 1
  double mu = max_chi2 > c2 ? c2 / std::max(2.0 * max_chi2 - c2, 1e-12) : 0.0;
  SolveOptions round = solve;
  round.max_iterations = options.round_max_iterations;
  while (!result.converged && result.rounds < options.max_rounds) {
    ++result.rounds;
    bool binary = true;
    for (size_t i = 0; i < constraints.size(); ++i) {
      if (!Weighted(constraints[i])) continue;
      const double w = GncTlsWeight(chi2[i], mu, c2);
      if (w > options.weight_tolerance && w < 1.0 - options.weight_tolerance) binary = false;
      if (absl::Status s = SetWeight(constraints[i], w, &result.weights[i], optimizer); !s.ok()) {
        return s;
      }
    }
    result.mu = mu;
    if (binary) {
      result.converged = true;
      break;
    }
    summary = optimizer->Solve(round);
    if (!summary.ok()) return summary.status();
    chi2 = Chi2s(constraints, *optimizer);
    mu *= options.mu_factor;
  }
  for (size_t i = 0; i < constraints.size(); ++i) {  // binary weights, own information
    const double w = result.weights[i] > 0.5 ? 1.0 : 0.0;
    if (absl::Status s = SetWeight(constraints[i], w, &result.weights[i], optimizer); !s.ok()) {
      return s;
    }
  }
  summary = optimizer->Solve(solve);
  if (!summary.ok()) return summary.status();
  result.last = *summary;
  return result;
}

}  // namespace adit::backend
