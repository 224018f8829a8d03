#include "backend/chordal_initializer.h"

#include <cmath>
#include <deque>
#include <vector>

#include <Eigen/Dense>
#include <Eigen/SparseCholesky>
#include <Eigen/SparseCore>

#include "absl/strings/str_cat.h"

namespace adit::backend {
namespace {

using Mat2 = Eigen::Matrix2d;
using Vec2 = Eigen::Vector2d;

Mat2 Rot(double theta) {
  const double c = std::cos(theta), s = std::sin(theta);
  Mat2 r;
  r << c, -s, s, c;
  return r;
}

// Dense indices of nodes and the anchors that fix each component's gauge.
struct Indexing {
  std::vector<PoseGraphNode*> nodes;   // by dense index, id order
  std::vector<int> unknown;            // dense index -> unknown block, -1 when anchored
  int num_unknown = 0;
  struct Edge {
    int a, b;
    const Constraint* c;
  };
  std::vector<Edge> edges;             // active constraints with both endpoints present
};

Indexing MakeIndexing(PoseGraph* graph) {
  Indexing ix;
  std::map<core::SubmapId, int> index;
  for (auto& [id, node] : graph->nodes) {
    index.emplace(id, static_cast<int>(ix.nodes.size()));
    ix.nodes.push_back(&node);
  }
  ix.unknown.assign(ix.nodes.size(), 0);
  for (const std::vector<core::SubmapId>& component : graph->ConnectedComponents()) {
    bool anchored = false;
    for (const core::SubmapId& id : component) {
      PoseGraphNode& node = graph->nodes.at(id);
      if (node.fixed && node.has_pose) {
        ix.unknown[index.at(id)] = -1;
        anchored = true;
      }
    }
    if (!anchored) {
      PoseGraphNode& first = graph->nodes.at(component.front());
      if (!first.has_pose) first.pose = core::Pose2();
      first.has_pose = true;
      ix.unknown[index.at(component.front())] = -1;
    }
  }
  for (int& u : ix.unknown) u = (u == -1) ? -1 : ix.num_unknown++;
  for (const Constraint& c : graph->constraints) {
    if (c.status != ConstraintStatus::kActive) continue;
    const auto a = index.find(c.from), b = index.find(c.to);
    if (a == index.end() || b == index.end()) continue;
    ix.edges.push_back({a->second, b->second, &c});
  }
  return ix;
}

// Accumulates the normal equations of residuals J_a x_a + J_b x_b − c weighted by P, over 2-vector
// unknowns; anchored endpoints (unknown index −1) move to the right-hand side with value x_known.
class NormalEquations {
 public:
  explicit NormalEquations(int num_unknown) : b_(Eigen::VectorXd::Zero(2 * num_unknown)), n_(num_unknown) {}

  void Add(int ua, int ub, const Mat2& ja, const Mat2& jb, const Mat2& p, const Vec2& c,
           const Vec2& xa_known, const Vec2& xb_known) {
    Vec2 rhs_c = c;
    if (ua < 0) rhs_c -= ja * xa_known;
    if (ub < 0) rhs_c -= jb * xb_known;
    if (ua >= 0) {
      AddBlock(ua, ua, ja.transpose() * p * ja);
      b_.segment<2>(2 * ua) += ja.transpose() * p * rhs_c;
    }
    if (ub >= 0) {
      AddBlock(ub, ub, jb.transpose() * p * jb);
      b_.segment<2>(2 * ub) += jb.transpose() * p * rhs_c;
    }
    if (ua >= 0 && ub >= 0) {
      const Mat2 ab = ja.transpose() * p * jb;
      AddBlock(ua, ub, ab);
      AddBlock(ub, ua, ab.transpose());
    }
  }

  Eigen::SparseMatrix<double> Matrix() const {
    Eigen::SparseMatrix<double> a(2 * n_, 2 * n_);
    a.setFromTriplets(triplets_.begin(), triplets_.end());
    return a;
  }
  const Eigen::VectorXd& rhs() const { return b_; }

 private:
  void AddBlock(int r, int c, const Mat2& m) {
    for (int i = 0; i < 2; ++i) {
      for (int j = 0; j < 2; ++j) triplets_.emplace_back(2 * r + i, 2 * c + j, m(i, j));
    }
  }
  std::vector<Eigen::Triplet<double>> triplets_;
  Eigen::VectorXd b_;
  int n_;
};

}  // namespace

absl::Status ChordalInitialize(PoseGraph* graph) {
  Indexing ix = MakeIndexing(graph);
  const int n = ix.num_unknown;
  for (PoseGraphNode* node : ix.nodes) {
    if (!node->has_pose) node->pose = core::Pose2();
  }
  if (n == 0) {
    for (PoseGraphNode* node : ix.nodes) node->has_pose = true;
    return absl::OkStatus();
  }
  using Solver = Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>, Eigen::Lower,
                                       Eigen::AMDOrdering<int>>;
  Solver solver;

  // 1. Rotations: z_b − R(θ_ab) z_a = 0, weight κ = 1 / Σ_θθ.
  NormalEquations rot(n);
  for (const Indexing::Edge& e : ix.edges) {
    const Eigen::Matrix3d cov = e.c->information.inverse();
    const double kappa = 1.0 / cov(2, 2);
    const int ua = ix.unknown[e.a], ub = ix.unknown[e.b];
    const Vec2 za(std::cos(ix.nodes[e.a]->pose.theta()), std::sin(ix.nodes[e.a]->pose.theta()));
    const Vec2 zb(std::cos(ix.nodes[e.b]->pose.theta()), std::sin(ix.nodes[e.b]->pose.theta()));
    rot.Add(ua, ub, -Rot(e.c->from_to.theta()), Mat2::Identity(), kappa * Mat2::Identity(),
            Vec2::Zero(), za, zb);
  }
  const Eigen::SparseMatrix<double> a_rot = rot.Matrix();
  solver.analyzePattern(a_rot);
  solver.factorize(a_rot);
  if (solver.info() != Eigen::Success) {
    return absl::InternalError("chordal initialisation: rotation system is singular");
  }
  const Eigen::VectorXd z = solver.solve(rot.rhs());
  // 2. Projection to SO(2).
  for (size_t i = 0; i < ix.nodes.size(); ++i) {
    const int u = ix.unknown[i];
    if (u < 0) continue;
    const double c = z(2 * u), s = z(2 * u + 1);
    const double theta = (std::abs(c) + std::abs(s) > 0) ? std::atan2(s, c) : 0.0;
    ix.nodes[i]->pose = core::Pose2(0, 0, theta);
  }

  // 3. Translations with rotations fixed: e_t = Bᵀ(t_b − t_a) − g, B = R(θ_a + θ_z), g = R_zᵀ t_z;
  // χ² = e_tᵀ W e_t + 2 e_tᵀ h + const with W = Ω_tt, h = Ω_tθ e_θ, i.e. the residual
  // Bᵀ(t_b − t_a) − (g − W⁻¹h) weighted by W.
  NormalEquations trans(n);
  for (const Indexing::Edge& e : ix.edges) {
    const core::Pose2& pa = ix.nodes[e.a]->pose;
    const core::Pose2& pb = ix.nodes[e.b]->pose;
    const core::Pose2& zm = e.c->from_to;
    const Eigen::Matrix3d& omega = e.c->information;
    const Mat2 w = omega.topLeftCorner<2, 2>();
    const double e_theta = core::NormalizeAngle(pb.theta() - pa.theta() - zm.theta());
    const Vec2 h = omega.block<2, 1>(0, 2) * e_theta;
    const Mat2 bt = Rot(pa.theta() + zm.theta()).transpose();
    const Vec2 g = Rot(zm.theta()).transpose() * zm.translation() - w.ldlt().solve(h);
    trans.Add(ix.unknown[e.a], ix.unknown[e.b], -bt, bt, w, g, pa.translation(), pb.translation());
  }
  const Eigen::SparseMatrix<double> a_trans = trans.Matrix();
  solver.factorize(a_trans);  // same pattern as the rotation system
  if (solver.info() != Eigen::Success) {
    return absl::InternalError("chordal initialisation: translation system is singular");
  }
  const Eigen::VectorXd t = solver.solve(trans.rhs());
  for (size_t i = 0; i < ix.nodes.size(); ++i) {
    PoseGraphNode* node = ix.nodes[i];
    const int u = ix.unknown[i];
    if (u >= 0) node->pose = core::Pose2(t(2 * u), t(2 * u + 1), node->pose.theta());
    node->has_pose = true;
  }
  return absl::OkStatus();
}

absl::Status SpanningTreeInitialize(PoseGraph* graph) {
  Indexing ix = MakeIndexing(graph);
  const int num_nodes = static_cast<int>(ix.nodes.size());
  // Adjacency in constraint order: (neighbour, edge, forward?).
  std::vector<std::vector<std::pair<int, int>>> adjacency(num_nodes);
  for (int k = 0; k < static_cast<int>(ix.edges.size()); ++k) {
    adjacency[ix.edges[k].a].push_back({ix.edges[k].b, k});
    adjacency[ix.edges[k].b].push_back({ix.edges[k].a, k});
  }
  std::vector<char> done(num_nodes, 0);
  std::deque<int> queue;
  for (int i = 0; i < num_nodes; ++i) {
    if (ix.unknown[i] < 0) {
      done[i] = 1;
      queue.push_back(i);
    }
  }
  while (!queue.empty()) {
    const int i = queue.front();
    queue.pop_front();
    for (const auto& [j, k] : adjacency[i]) {
      if (done[j]) continue;
      const Indexing::Edge& e = ix.edges[k];
      const core::Pose2& xi = ix.nodes[i]->pose;
      ix.nodes[j]->pose = (e.a == i) ? xi * e.c->from_to : xi * e.c->from_to.inverse();
      ix.nodes[j]->has_pose = true;
      done[j] = 1;
      queue.push_back(j);
    }
  }
  for (PoseGraphNode* node : ix.nodes) node->has_pose = true;
  return absl::OkStatus();
}

}  // namespace adit::backend
