#include "backend/loop_closure/join_evidence.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <functional>
#include <map>
#include <utility>

#include <Eigen/Eigenvalues>
#include <Eigen/LU>

#include "backend/loop_closure/loop_closure_options.h"
#include "backend/types/map_snapshot.h"
#include "core/covariance.h"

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

// Ad_z of an SE(2) pose: z·Exp(δ) = Exp(Ad_z δ)·z.
Eigen::Matrix3d Adjoint(const core::Pose2& z) {
  const double c = std::cos(z.theta()), s = std::sin(z.theta());
  Eigen::Matrix3d ad;
  ad << c, -s, z.y(), s, c, -z.x(), 0, 0, 1;
  return ad;
}

// Cumulative path length along `robot`'s submaps at `index` (clamped), in the snapshot.
double PathAt(const MapSnapshot& snapshot, int32_t robot, int64_t index) {
  double length = 0;
  const core::Pose2* last = nullptr;
  for (auto p = snapshot.submap_poses.lower_bound(core::SubmapId{robot, 0});
       p != snapshot.submap_poses.end() && p->first.robot == robot && p->first.index <= index; ++p) {
    if (last != nullptr) length += (p->second.translation() - last->translation()).norm();
    last = &p->second;
  }
  return length;
}

}  // namespace

JoinMatch OrientedJoinMatch(const Constraint& c, int32_t a_robot, const core::Pose2& map_from_a) {
  const bool forward = c.from.robot == a_robot;
  const Eigen::Matrix3d covariance = core::InverseSpd(c.information);
  JoinMatch m;
  m.a_from_b = forward ? c.from_to : c.from_to.inverse();
  m.covariance = forward ? covariance
                         : Eigen::Matrix3d(Adjoint(c.from_to) * covariance * Adjoint(c.from_to).transpose());
  m.b_heading_in_a = (map_from_a * m.a_from_b).theta();
  return m;
}

const char* ToString(JoinState state) {
  switch (state) {
    case JoinState::kPending: return "pending";
    case JoinState::kAccepted: return "accepted";
    case JoinState::kRevised: return "revised";
  }
  return "unknown";
}

std::vector<JoinSummary> SummarizeJoins(const MapSnapshot& snapshot) {
  // Per robot pair, the inter-robot hypotheses by status.
  std::map<std::pair<int32_t, int32_t>, std::map<ConstraintStatus, std::vector<const Constraint*>>> pairs;
  for (const Constraint& c : snapshot.constraints) {
    // Hypotheses, and an operator's inter-robot constraints while they act or once removed.
    if (c.from.robot == c.to.robot || (c.level < 0 && c.type != ConstraintType::kInterRobot)) continue;
    pairs[std::minmax(c.from.robot, c.to.robot)][c.status].push_back(&c);
  }
  std::vector<JoinSummary> out;
  for (const auto& pair : pairs) {
    const auto& robots = pair.first;  // not a structured binding: the lambda below captures it
    const auto& by_status = pair.second;
    JoinSummary j;
    j.robot_a = robots.first;
    j.robot_b = robots.second;
    j.component_a = snapshot.ComponentOf(j.robot_a);
    j.component_b = snapshot.ComponentOf(j.robot_b);
    const auto of = [&](ConstraintStatus s) {
      const auto it = by_status.find(s);
      return it == by_status.end() ? std::vector<const Constraint*>{} : it->second;
    };
    std::vector<const Constraint*> matches = of(ConstraintStatus::kActive);
    j.state = JoinState::kAccepted;
    if (matches.empty()) {
      matches = of(ConstraintStatus::kCandidate);
      j.state = JoinState::kPending;
    }
    if (matches.empty() && j.component_a != j.component_b) {
      matches = of(ConstraintStatus::kRejected);
      j.state = JoinState::kRevised;
    }
    if (matches.empty()) continue;
    j.matches = static_cast<int>(matches.size());
    std::vector<JoinMatch> oriented;
    double a_lo = 1e300, a_hi = -1e300, b_lo = 1e300, b_hi = -1e300;
    for (const Constraint* c : matches) {
      const core::SubmapId& a = c->from.robot == j.robot_a ? c->from : c->to;
      const core::SubmapId& b = c->from.robot == j.robot_a ? c->to : c->from;
      const auto pose = snapshot.submap_poses.find(a);
      if (pose == snapshot.submap_poses.end()) continue;
      oriented.push_back(OrientedJoinMatch(*c, j.robot_a, pose->second));
      const double pa = PathAt(snapshot, j.robot_a, a.index), pb = PathAt(snapshot, j.robot_b, b.index);
      a_lo = std::min(a_lo, pa), a_hi = std::max(a_hi, pa);
      b_lo = std::min(b_lo, pb), b_hi = std::max(b_hi, pb);
    }
    if (!oriented.empty()) {
      j.spread_a_m = a_hi - a_lo;
      j.spread_b_m = b_hi - b_lo;
      j.structure_ratio = JoinStructureRatio(oriented);
    }
    out.push_back(j);
  }
  return out;
}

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
