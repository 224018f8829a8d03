#include "backend/data_association/support.h"

#include <cstdlib>

#include <Eigen/Cholesky>

#include "core/covariance.h"

namespace adit::backend::association {

bool Support::Closes(const Constraint& h, const Eigen::Matrix3d& h_cov, const core::SubmapId& from,
                     const core::SubmapId& to, const core::Pose2& from_to,
                     const Eigen::Matrix3d& covariance) const {
  const auto pose = [&](const core::SubmapId& id) {
    return estimate.Pose(graph.node_index.at(id));
  };
  const core::Pose2 p = pose(h.from).between(pose(from));
  const core::Pose2 q = pose(to).between(pose(h.to));
  const Eigen::Vector3d e = (h.from_to.inverse() * p * from_to * q).vector();
  // Covariance of the cycle error: h's own, and g's carried into h's `to` frame (rotation
  // only: the stretch between the two `to` ends is short).
  const Eigen::Matrix3d rg = RotationBlock((h.from_to.inverse() * p * from_to).theta());
  const Eigen::Matrix3d cov = h_cov + rg * covariance * rg.transpose();
  return e.dot(cov.ldlt().solve(e)) < options.partner_chi2;
}

bool Support::HasPartner(const core::ConstraintId& id) const {
  const auto& records = hypotheses.records;
  const HypothesisRecord& self = records.at(id);
  const Constraint& h = self.constraint;
  const int w = options.partner_window;
  const Eigen::Matrix3d h_cov = core::InverseSpd(h.information);
  const auto usable = [&](const core::ConstraintId& other) {
    const HypothesisRecord& r = records.at(other);
    return other != id && r.constraint.status != ConstraintStatus::kRejected &&
           r.level != self.level;  // not an alternative of the same pair
  };
  // Same orientation: g.from near h.from, g.to near h.to.
  for (int64_t to = h.to.index - w; to <= h.to.index + w; ++to) {
    const auto bucket = hypotheses.by_to.find(core::SubmapId{h.to.robot, to});
    if (bucket == hypotheses.by_to.end()) continue;
    for (const core::ConstraintId& other : bucket->second) {
      if (!usable(other)) continue;
      const Constraint& g = records.at(other).constraint;
      if (g.from.robot != h.from.robot || std::abs(g.from.index - h.from.index) > w) continue;
      if (Closes(h, h_cov, g.from, g.to, g.from_to, core::InverseSpd(g.information))) return true;
    }
  }
  if (h.from.robot == h.to.robot) return false;
  // The other orientation: g.to near h.from, g.from near h.to; z' = g⁻¹.
  for (int64_t to = h.from.index - w; to <= h.from.index + w; ++to) {
    const auto bucket = hypotheses.by_to.find(core::SubmapId{h.from.robot, to});
    if (bucket == hypotheses.by_to.end()) continue;
    for (const core::ConstraintId& other : bucket->second) {
      if (!usable(other)) continue;
      const Constraint& g = records.at(other).constraint;
      if (g.from.robot != h.to.robot || std::abs(g.from.index - h.to.index) > w) continue;
      // The covariance of g⁻¹: g's (in its own frame) as a vector covariance in g.from's
      // frame, through the Jacobian of the inverse, back into the frame of g⁻¹.
      const core::Pose2& z = g.from_to;
      const Eigen::Matrix3d j = InverseJacobian(z);
      const Eigen::Matrix3d r = RotationBlock(z.theta());
      const Eigen::Matrix3d vector_cov =
          j * r * core::InverseSpd(g.information) * r.transpose() * j.transpose();
      const Eigen::Matrix3d r_inverse = RotationBlock(-z.theta());
      const Eigen::Matrix3d cov = r_inverse.transpose() * vector_cov * r_inverse;
      if (Closes(h, h_cov, g.to, g.from, z.inverse(), cov)) return true;
    }
  }
  return false;
}

bool Support::Ready(int64_t level, bool recheck_map, bool all, int* rechecks) {
  // Re-checking costs a path search per waiting level: at most this many per update.
  static constexpr int kMaxRechecks = 16;
  static constexpr int64_t kRecheckAfterEdges = 8;
  const std::vector<core::ConstraintId>& ids = hypotheses.level_members.at(level);
  bool join_ready = false;
  if (join_levels.count(level)) {
    const GraphEdge& e = graph.edge(ids.front());
    if (components.SameComponent(e.a, e.b)) {
      join_levels.erase(level);  // joined meanwhile: an ordinary waiting level now
    } else {
      // Still a join: only a real partner decides it (never the end of a batch).
      bool partner = false;
      for (const auto& id : ids) partner = partner || HasPartner(id);
      if (!partner) return false;
      join_ready = true;
    }
  }
  bool partner = all || join_ready;
  // A new partner can only be a hypothesis of this update near both ends.
  bool near = all || recheck_map;
  const Constraint& w = hypotheses.records.at(ids.front()).constraint;
  for (const core::ConstraintId& t : touched) {
    if (near) break;
    const Constraint& n = hypotheses.records.at(t).constraint;
    near = n.from.robot == w.from.robot && n.to.robot == w.to.robot &&
           std::abs(n.from.index - w.from.index) <= options.partner_window &&
           std::abs(n.to.index - w.to.index) <= options.partner_window;
  }
  for (const auto& id : ids) partner = partner || (near && HasPartner(id));
  // Re-check a level only when the map gained constraints since its last check.
  int64_t& checked_at = last_checked[level];
  if (!partner && recheck_map && *rechecks < kMaxRechecks &&
      graph.active_edges >= checked_at + kRecheckAfterEdges) {
    ++*rechecks;
    checked_at = graph.active_edges;
    for (const auto& id : ids) {
      const Bounds b = bounds.Evaluate(graph.edge(id), hypotheses.records.at(id).log_likelihood);
      partner = partner || b.inflation <= options.verified_inflation;
    }
  }
  return partner;
}

std::optional<std::vector<core::ConstraintId>> Support::NextSupported(bool recheck_map, bool all,
                                                                     int* rechecks) {
  for (auto it = waiting.begin(); it != waiting.end(); ++it) {
    if (!Ready(*it, recheck_map, all, rechecks)) continue;
    const std::vector<core::ConstraintId>& ids = hypotheses.level_members.at(*it);
    for (const auto& id : ids) {
      hypotheses.records.at(id).constraint.status = ConstraintStatus::kRejected;
    }
    const std::vector<core::ConstraintId> group = ids;
    waiting.erase(it);
    ++stats.supported;
    return group;
  }
  return std::nullopt;
}

}  // namespace adit::backend::association
