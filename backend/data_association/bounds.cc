#include "backend/data_association/bounds.h"

#include <algorithm>
#include <cmath>
#include <deque>
#include <functional>
#include <queue>
#include <set>
#include <unordered_map>
#include <unordered_set>

#include <Eigen/Cholesky>
#include <Eigen/LU>

#include "backend/pose_graph.h"
#include "core/covariance.h"

namespace adit::backend::association {
namespace {

// The nodes a WindowRefine moves (by dense index, in the order they were added), their values
// during the refinement, and the active edges touching them.
struct RefineWindow {
  RefineWindow(const HypothesisGraph& g, const Estimate& e, int extra_edge)
      : graph(g), estimate(e), extra(extra_edge) {}

  core::Pose2 PoseOf(int n) const {
    const auto it = slot.find(n);
    return it == slot.end() ? estimate.Pose(n) : x[it->second];
  }
  double Cost(bool with_extra) const {
    double sum = 0;
    for (int ei : touching) {
      if (ei == extra && !with_extra) continue;
      sum += Residual(PoseOf(graph.edges[ei].a), PoseOf(graph.edges[ei].b),
                      graph.edges[ei].constraint);
    }
    return sum;
  }
  // The Gauss-Newton normal equations at x (numeric Jacobians).
  void Linearise(Eigen::MatrixXd& h, Eigen::VectorXd& g) const;

  const HypothesisGraph& graph;
  const Estimate& estimate;
  const int extra;
  std::vector<int> nodes;
  std::unordered_map<int, int> slot;
  std::set<int> touching;
  std::vector<core::Pose2> x;
};

void RefineWindow::Linearise(Eigen::MatrixXd& h, Eigen::VectorXd& g) const {
  for (int ei : touching) {
    const GraphEdge& e = graph.edges[ei];
    const auto sa = slot.find(e.a), sb = slot.find(e.b);
    const core::Pose2 pa = PoseOf(e.a), pb = PoseOf(e.b);
    const Eigen::Vector3d e0 = ConstraintError(pa, pb, e.constraint.from_to);
    Eigen::Matrix<double, 3, 6> j = Eigen::Matrix<double, 3, 6>::Zero();
    for (int k = 0; k < 6; ++k) {
      Eigen::Vector3d va = pa.vector(), vb = pb.vector();
      (k < 3 ? va[k] : vb[k - 3]) += 1e-7;
      const core::Pose2 qa = core::Pose2::FromVector(va), qb = core::Pose2::FromVector(vb);
      Eigen::Vector3d d = ConstraintError(qa, qb, e.constraint.from_to) - e0;
      d[2] = core::NormalizeAngle(d[2]);
      j.col(k) = d / 1e-7;
    }
    const Eigen::Matrix3d& info = e.constraint.information;
    const int ia = sa == slot.end() ? -1 : 3 * sa->second;
    const int ib = sb == slot.end() ? -1 : 3 * sb->second;
    const Eigen::Matrix3d ja = j.leftCols<3>(), jb = j.rightCols<3>();
    if (ia >= 0) {
      h.block<3, 3>(ia, ia) += ja.transpose() * info * ja;
      g.segment<3>(ia) += ja.transpose() * info * e0;
    }
    if (ib >= 0) {
      h.block<3, 3>(ib, ib) += jb.transpose() * info * jb;
      g.segment<3>(ib) += jb.transpose() * info * e0;
    }
    if (ia >= 0 && ib >= 0) {
      h.block<3, 3>(ia, ib) += ja.transpose() * info * jb;
      h.block<3, 3>(ib, ia) += jb.transpose() * info * ja;
    }
  }
}

}  // namespace

Bounds BoundEvaluator::Evaluate(const GraphEdge& e, double ll) const {
  const core::Pose2 a = estimate.Pose(e.a), b = estimate.Pose(e.b);
  const Eigen::Vector3d err = ConstraintError(a, b, e.constraint.from_to);
  Bounds out;
  out.lower = -ll;  // no path: the two nodes are free relative to each other
  if (std::optional<Eigen::Matrix3d> c = PathCovariance(e.a, e.b)) {
    const Eigen::Matrix3d bt = RotationBlock(e.constraint.from_to.theta()).transpose();
    const Eigen::Matrix3d s = bt * *c * bt.transpose() + core::InverseSpd(e.constraint.information);
    out.lower = std::max(0.0, estimate.Half(err.dot(s.ldlt().solve(err)))) - ll;
    out.inflation = std::sqrt(s.determinant() * e.constraint.information.determinant());
  }
  double delta = err.dot(e.constraint.information * err);
  if (out.lower <= options.prune_factor * options.reject_cost) {
    out.local = WindowRefine(graph.edge_of.at(e.constraint.id));
    delta = std::min(delta, out.local.delta_chi2);
  }
  out.upper = estimate.Half(delta + estimate.slack()) - ll;
  return out;
}

std::optional<Eigen::Matrix3d> BoundEvaluator::PathCovariance(int from, int to) const {
  std::unordered_map<int, std::pair<double, int>> best;  // node → (distance, edge reached by)
  using Item = std::pair<double, int>;
  std::priority_queue<Item, std::vector<Item>, std::greater<Item>> queue;
  best[to] = {0.0, -1};
  queue.push({0.0, to});
  int settled = 0;
  bool found = false;
  while (!queue.empty()) {
    const auto [d, u] = queue.top();
    queue.pop();
    if (d > best[u].first) continue;
    if (u == from) {
      found = true;
      break;
    }
    if (++settled > options.path_search_max_nodes) break;
    for (int ei : graph.adjacency[u]) {
      const GraphEdge& e = graph.edges[ei];
      if (!e.active) continue;
      const int v = e.a == u ? e.b : e.a;
      const double nd = d + e.weight;
      auto it = best.find(v);
      if (it == best.end() || nd < it->second.first) {
        best[v] = {nd, ei};
        queue.push({nd, v});
      }
    }
  }
  if (!found) return std::nullopt;
  // Walk from `from` back to `to` (the tree grew from `to`), composing from's frame onwards.
  core::Pose2 t;
  Eigen::Matrix3d c = Eigen::Matrix3d::Zero();
  int u = from;
  while (u != to) {
    const GraphEdge& e = graph.edges[best[u].second];
    const bool forward = e.a == u;
    const core::Pose2& z = e.constraint.from_to;
    core::Pose2 step = z;
    Eigen::Matrix3d step_cov = e.vector_covariance;
    if (!forward) {
      step = z.inverse();
      const Eigen::Matrix3d j = InverseJacobian(z);
      step_cov = j * e.vector_covariance * j.transpose();
    }
    const double ct = std::cos(t.theta()), st = std::sin(t.theta());
    Eigen::Matrix3d ja = Eigen::Matrix3d::Identity();
    ja(0, 2) = -st * step.x() - ct * step.y();
    ja(1, 2) = ct * step.x() - st * step.y();
    const Eigen::Matrix3d jz = RotationBlock(t.theta());
    c = ja * c * ja.transpose() + jz * step_cov * jz.transpose();
    t = t * step;
    u = forward ? e.b : e.a;
  }
  return c;
}

LocalRefinement BoundEvaluator::WindowRefine(int extra) const {
  static constexpr int kWindow = 24;
  const std::vector<core::SubmapId>& node_ids = graph.node_ids;
  const int newest = std::max(graph.edges[extra].a, graph.edges[extra].b);
  RefineWindow w(graph, estimate, extra);
  // A robot's first node is never moved (it may hold its component's gauge).
  for (int n = newest; n >= 0 && static_cast<int>(w.nodes.size()) < kWindow; --n) {
    if (node_ids[n].robot != node_ids[newest].robot || node_ids[n].index == 0 ||
        graph.fixed_nodes.count(n)) {
      continue;
    }
    w.slot[n] = static_cast<int>(w.nodes.size());
    w.nodes.push_back(n);
  }
  const int other = graph.edges[extra].a == newest ? graph.edges[extra].b : graph.edges[extra].a;
  if (!w.slot.count(other) && node_ids[other].index != 0 && !graph.fixed_nodes.count(other) &&
      static_cast<int>(w.nodes.size()) < kWindow + 1) {
    w.slot[other] = static_cast<int>(w.nodes.size());  // the older endpoint may move too
    w.nodes.push_back(other);
  }
  w.touching = {extra};
  for (int n : w.nodes) {
    for (int ei : graph.adjacency[n]) {
      if (graph.edges[ei].active) w.touching.insert(ei);
    }
  }
  w.x.resize(w.nodes.size());
  for (size_t k = 0; k < w.nodes.size(); ++k) w.x[k] = estimate.Pose(w.nodes[k]);
  const double before = w.Cost(false);
  double current = w.Cost(true);
  const int dim = 3 * static_cast<int>(w.nodes.size());
  for (int iteration = 0; iteration < 4; ++iteration) {
    Eigen::MatrixXd h = Eigen::MatrixXd::Zero(dim, dim);
    Eigen::VectorXd g = Eigen::VectorXd::Zero(dim);
    w.Linearise(h, g);
    h.diagonal().array() += 1e-9 * (1.0 + h.diagonal().array());
    const Eigen::VectorXd step = h.ldlt().solve(-g);
    if (!step.allFinite()) break;
    const std::vector<core::Pose2> keep = w.x;
    for (size_t k = 0; k < w.nodes.size(); ++k) {
      w.x[k] = core::Pose2::FromVector(w.x[k].vector() + step.segment<3>(3 * k));
    }
    const double c = w.Cost(true);
    if (!(c < current)) {
      w.x = keep;
      break;
    }
    const bool small = current - c < 1e-6 * current;
    current = c;
    if (small) break;
  }
  LocalRefinement out;
  out.delta_chi2 = current - before;
  for (size_t k = 0; k < w.nodes.size(); ++k) out.poses.push_back({w.nodes[k], w.x[k]});
  return out;
}

std::vector<core::SubmapId> BoundEvaluator::LocalWindow(const GraphEdge& e, int max_nodes) const {
  std::vector<core::SubmapId> window;
  std::unordered_set<int> seen = {e.a, e.b};
  std::deque<int> queue = {e.a, e.b};
  while (!queue.empty() && static_cast<int>(window.size()) < max_nodes) {
    const int u = queue.front();
    queue.pop_front();
    if (!graph.fixed_nodes.count(u)) window.push_back(graph.node_ids[u]);
    for (int ei : graph.adjacency[u]) {
      const GraphEdge& next = graph.edges[ei];
      if (!next.active) continue;
      const int v = next.a == u ? next.b : next.a;
      if (seen.insert(v).second) queue.push_back(v);
    }
  }
  return window;
}

}  // namespace adit::backend::association
