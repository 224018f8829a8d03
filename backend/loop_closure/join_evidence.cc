#include "backend/loop_closure/join_evidence.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <functional>

#include <Eigen/Eigenvalues>
#include <Eigen/LU>

#include "backend/loop_closure/loop_closure_options.h"

namespace adit::backend {
namespace {

constexpr double kDegToRad = 3.14159265358979323846 / 180.0;

Eigen::Vector3d Log(const core::Pose2& p) {
  return {p.x(), p.y(), std::remainder(p.theta(), 2 * 3.14159265358979323846)};
}

core::Pose2 Perturbed(const core::Pose2& p, const Eigen::Vector3d& d) {
  return p * core::Pose2(d.x(), d.y(), d.z());
}

// Exact maximum clique by branch and bound over the vertices in order (Carraghan-Pardalos):
// extends `current` by vertices of `candidates`, keeping the largest clique in `best`.
void ExtendClique(const std::vector<std::vector<bool>>& adjacent, std::vector<int>* current,
                  const std::vector<int>& candidates, std::vector<int>* best) {
  if (candidates.empty()) {
    if (current->size() > best->size()) *best = *current;
    return;
  }
  for (size_t c = 0; c < candidates.size(); ++c) {
    if (current->size() + (candidates.size() - c) <= best->size()) return;  // cannot beat it
    const int v = candidates[c];
    std::vector<int> next;
    for (size_t d = c + 1; d < candidates.size(); ++d) {
      if (adjacent[size_t(v)][size_t(candidates[d])]) next.push_back(candidates[d]);
    }
    current->push_back(v);
    ExtendClique(adjacent, current, next, best);
    current->pop_back();
  }
}

Eigen::Matrix2d TranslationInformationInA(const JoinMatch& m) {
  const Eigen::Matrix3d information = m.covariance.inverse();
  const Eigen::Matrix2d block = 0.5 * (information.topLeftCorner<2, 2>() +
                                       information.topLeftCorner<2, 2>().transpose());
  const double c = std::cos(m.b_heading_in_a), s = std::sin(m.b_heading_in_a);
  Eigen::Matrix2d r;
  r << c, -s, s, c;
  return r * block * r.transpose();
}

double EigenRatio(const Eigen::Matrix2d& m) {
  if (!m.allFinite()) return 0;
  const Eigen::Vector2d e = Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d>(m).eigenvalues();
  return e(1) > 0 ? std::max(0.0, e(0)) / e(1) : 0;
}

}  // namespace

Eigen::Matrix3d JoinChainCovariance(const JoinSearchOptions& o, double path_m) {
  const double d = std::max(0.0, path_m);
  const double r = o.chain_rot_var_deg2_per_m * kDegToRad * kDegToRad;
  const double r0 = o.chain_min_sigma_deg * o.chain_min_sigma_deg * kDegToRad * kDegToRad;
  const double t0 = o.chain_min_sigma_m * o.chain_min_sigma_m;
  return Eigen::Vector3d(t0 + o.chain_trans_var_m2_per_m * d, t0 + o.chain_trans_var_m2_per_m * d,
                         r0 + r * d)
      .asDiagonal();
}

double JoinCycleChi2(const JoinSearchOptions& o, const JoinMatch& i, const JoinMatch& j,
                     const JoinChain& chain_a, const JoinChain& chain_b) {
  // The four poses of the cycle and their covariances, in the order of the composition.
  const std::array<core::Pose2, 4> poses = {i.a_from_b.inverse(), chain_a.from_to, j.a_from_b,
                                            chain_b.from_to.inverse()};
  // z_i⁻¹ and c_B⁻¹ are perturbed through their inverses: Log((z·Exp(δ))⁻¹) = Exp(-δ)·z⁻¹.
  const auto cycle = [&](int which, const Eigen::Vector3d& d) {
    core::Pose2 e;
    for (int k = 0; k < 4; ++k) {
      core::Pose2 p = poses[size_t(k)];
      if (k == which) {
        p = (k == 0 || k == 3) ? Perturbed(p.inverse(), d).inverse() : Perturbed(p, d);
      }
      e = e * p;
    }
    return Log(e);
  };
  const std::array<Eigen::Matrix3d, 4> covariances = {
      i.covariance, JoinChainCovariance(o, chain_a.path_m), j.covariance,
      JoinChainCovariance(o, chain_b.path_m)};
  const Eigen::Vector3d e = cycle(-1, Eigen::Vector3d::Zero());
  Eigen::Matrix3d sigma = Eigen::Matrix3d::Zero();
  constexpr double kStep = 1e-6;
  for (int k = 0; k < 4; ++k) {
    Eigen::Matrix3d jacobian;
    for (int c = 0; c < 3; ++c) {
      Eigen::Vector3d d = Eigen::Vector3d::Zero();
      d(c) = kStep;
      Eigen::Vector3d diff = cycle(k, d) - cycle(k, -d);
      diff.z() = std::remainder(diff.z(), 2 * 3.14159265358979323846);
      jacobian.col(c) = diff / (2 * kStep);
    }
    sigma += jacobian * covariances[size_t(k)] * jacobian.transpose();
  }
  const Eigen::Matrix3d symmetric = 0.5 * (sigma + sigma.transpose());
  Eigen::FullPivLU<Eigen::Matrix3d> lu(symmetric);
  if (!lu.isInvertible()) return std::numeric_limits<double>::infinity();
  return e.dot(lu.solve(e));
}

std::vector<int> MaximumClique(const std::vector<std::vector<bool>>& adjacent) {
  std::vector<int> all(adjacent.size()), current, best;
  for (size_t v = 0; v < all.size(); ++v) all[v] = int(v);
  ExtendClique(adjacent, &current, all, &best);
  return best;
}

double JoinStructureRatio(const std::vector<JoinMatch>& matches) {
  Eigen::Matrix2d sum = Eigen::Matrix2d::Zero();
  for (const JoinMatch& m : matches) {
    const Eigen::Matrix2d block = TranslationInformationInA(m);
    const double largest = Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d>(block).eigenvalues()(1);
    if (!(largest > 0) || !block.allFinite()) continue;
    sum += block / largest;
  }
  return EigenRatio(sum);
}

bool JoinGroupHasStructure(const JoinSearchOptions& o, const std::vector<JoinMatch>& group) {
  for (const JoinMatch& m : group) {
    if (JoinStructureRatio({m}) >= o.min_structure_ratio) return true;
  }
  return !group.empty() && JoinStructureRatio(group) >= o.min_structure_ratio;
}

}  // namespace adit::backend
