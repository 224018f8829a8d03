#include "backend/data_association/hypothesis_graph.h"

#include <cmath>
#include <utility>

#include "absl/strings/str_cat.h"
#include "backend/pose_graph.h"
#include "core/covariance.h"

namespace adit::backend::association {

Eigen::Matrix3d RotationBlock(double theta) {
  const double c = std::cos(theta), s = std::sin(theta);
  Eigen::Matrix3d r;
  r << c, -s, 0, s, c, 0, 0, 0, 1;
  return r;
}

double Residual(const core::Pose2& a, const core::Pose2& b, const Constraint& c) {
  const Eigen::Vector3d e = ConstraintError(a, b, c.from_to);
  return e.dot(c.information * e);
}

Eigen::Matrix3d InverseJacobian(const core::Pose2& z) {
  const double cz = std::cos(z.theta()), sz = std::sin(z.theta());
  Eigen::Matrix3d j;
  j << -cz, -sz, sz * z.x() - cz * z.y(), sz, -cz, cz * z.x() + sz * z.y(), 0, 0, -1;
  return j;
}

bool HypothesisGraph::AddNode(const core::SubmapId& id) {
  if (node_index.count(id)) return false;
  node_index[id] = static_cast<int>(node_ids.size());
  node_ids.push_back(id);
  adjacency.emplace_back();
  return true;
}

absl::StatusOr<int> HypothesisGraph::AddEdge(const Constraint& c) {
  const auto a = node_index.find(c.from), b = node_index.find(c.to);
  if (a == node_index.end() || b == node_index.end()) {
    return absl::NotFoundError(absl::StrCat("constraint ", c.id.value, ": node ",
                                            (a == node_index.end() ? c.from : c.to).ToString(),
                                            " not added"));
  }
  if (a->second == b->second) {
    return absl::InvalidArgumentError(absl::StrCat("constraint ", c.id.value, ": self-loop"));
  }
  if (!core::IsSymmetricPositiveDefinite(c.information) || !c.from_to.IsFinite()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "constraint ", c.id.value, ": information not SPD or measurement not finite"));
  }
  if (edge_of.count(c.id)) {
    return absl::AlreadyExistsError(absl::StrCat("constraint ", c.id.value, " already present"));
  }
  GraphEdge e;
  e.a = a->second;
  e.b = b->second;
  e.constraint = c;
  const Eigen::Matrix3d r = RotationBlock(c.from_to.theta());
  e.vector_covariance = r * core::InverseSpd(c.information) * r.transpose();
  e.weight = e.vector_covariance.trace();
  edges.push_back(std::move(e));
  const int index = static_cast<int>(edges.size()) - 1;
  adjacency[a->second].push_back(index);
  adjacency[b->second].push_back(index);
  edge_of[c.id] = index;
  if (c.from.robot != c.to.robot) cross_robot_edges.push_back(index);
  return index;
}

void HypothesisGraph::Forget(const std::vector<int>& added) {
  for (int e : added) edge_of.erase(edges[e].constraint.id);
}

void Hypotheses::AddLevel(AssociationStats* stats) {
  level_active.push_back(0);
  ++rejected_levels;
  ++stats->levels;
}

void Hypotheses::Add(HypothesisRecord r, AssociationStats* stats) {
  const core::ConstraintId id = r.constraint.id;
  r.constraint.status = ConstraintStatus::kRejected;
  by_to[r.constraint.to].push_back(id);
  level_members[r.level].push_back(id);
  records[id] = std::move(r);
  ++stats->hypotheses;
  ++stats->rejected;
}

void Hypotheses::SetActive(HypothesisRecord& r, bool active, AssociationStats* stats) {
  const bool was = r.constraint.status == ConstraintStatus::kActive;
  r.constraint.status = active ? ConstraintStatus::kActive : ConstraintStatus::kRejected;
  if (was == active) return;
  int& n = level_active[r.level];
  if (active) {
    if (n++ == 0) --rejected_levels;
    ll_sum += r.log_likelihood;
    ++stats->accepted;
    --stats->rejected;
  } else {
    if (--n == 0) ++rejected_levels;
    ll_sum -= r.log_likelihood;
    --stats->accepted;
    ++stats->rejected;
  }
}

}  // namespace adit::backend::association
