#include "backend/chordal_initializer.h"

#include <cmath>
#include <algorithm>
#include <deque>
#include <numeric>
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

int FindRoot(std::vector<int>& parent, int i) {
  while (parent[i] != i) {
    parent[i] = parent[parent[i]];
    i = parent[i];
  }
  return i;
}

Indexing MakeIndexing(PoseGraph* graph) {
  Indexing ix;
  std::vector<core::SubmapId> ids;
  ids.reserve(graph->nodes.size());
  ix.nodes.reserve(graph->nodes.size());
  for (auto& [id, node] : graph->nodes) {
    ids.push_back(id);
    ix.nodes.push_back(&node);
  }
  auto index_of = [&ids](const core::SubmapId& id) {
    const auto it = std::lower_bound(ids.begin(), ids.end(), id);
    return (it != ids.end() && *it == id) ? static_cast<int>(it - ids.begin()) : -1;
  };
  const int num_nodes = static_cast<int>(ids.size());
  std::vector<int> parent(num_nodes);
  std::iota(parent.begin(), parent.end(), 0);
  ix.edges.reserve(graph->constraints.size());
  for (const Constraint& c : graph->constraints) {
    if (c.status != ConstraintStatus::kActive) continue;
    const int a = index_of(c.from), b = index_of(c.to);
    if (a < 0 || b < 0 || a == b) continue;
    ix.edges.push_back({a, b, &c});
    const int ra = FindRoot(parent, a), rb = FindRoot(parent, b);
    if (ra != rb) parent[std::max(ra, rb)] = std::min(ra, rb);  // root = smallest id
  }
  // Anchors: fixed nodes with a pose; else the component's smallest id (its root).
  std::vector<char> root_anchored(num_nodes, 0);
  ix.unknown.assign(num_nodes, 0);
  for (int i = 0; i < num_nodes; ++i) {
    if (ix.nodes[i]->fixed && ix.nodes[i]->has_pose) {
      ix.unknown[i] = -1;
      root_anchored[FindRoot(parent, i)] = 1;
    }
  }
  for (int i = 0; i < num_nodes; ++i) {
    if (FindRoot(parent, i) == i && !root_anchored[i]) {
      PoseGraphNode* first = ix.nodes[i];
      if (!first->has_pose) first->pose = core::Pose2();
      first->has_pose = true;
      ix.unknown[i] = -1;
    }
  }
  for (int& u : ix.unknown) u = (u == -1) ? -1 : ix.num_unknown++;
  return ix;
}

// Fill-reducing ordering of a matrix made of 2×2 blocks: AMD on the block graph, expanded
// (4× fewer entries for AMD than the scalar pattern, and blocks stay together).
struct BlockAmdOrdering {
  using PermutationType = Eigen::PermutationMatrix<Eigen::Dynamic, Eigen::Dynamic, int>;
  template <typename MatrixType>
  void operator()(const MatrixType& mat, PermutationType& perm) {
    const int n = static_cast<int>(mat.rows()) / 2;
    std::vector<Eigen::Triplet<double>> triplets;
    triplets.reserve(mat.nonZeros() / 4 + n);
    for (int k = 0; k < mat.outerSize(); k += 2) {
      for (typename MatrixType::InnerIterator it(mat, k); it; ++it) {
        if (it.index() % 2 == 0) triplets.emplace_back(static_cast<int>(it.index()) / 2, k / 2, 1.0);
      }
    }
    Eigen::SparseMatrix<double> blocks(n, n);
    blocks.setFromTriplets(triplets.begin(), triplets.end());
    PermutationType block_perm;
    Eigen::AMDOrdering<int>()(blocks, block_perm);
    perm.resize(2 * n);
    for (int i = 0; i < n; ++i) {
      perm.indices()(2 * i) = 2 * block_perm.indices()(i);
      perm.indices()(2 * i + 1) = 2 * block_perm.indices()(i) + 1;
    }
  }
};

// Normal equations over 2-vector unknowns with a fixed block pattern (from the graph's edges),
// filled in place: residuals J_a x_a + J_b x_b − c weighted by P; anchored endpoints (unknown
// index −1) move to the right-hand side with their known value.
class NormalEquations {
 public:
  NormalEquations(const Indexing& ix) : n_(ix.num_unknown) {
    // Lower-triangle block pattern: for block column c, rows r ≥ c.
    std::vector<std::vector<int>> rows(n_);
    for (int u = 0; u < n_; ++u) rows[u].push_back(u);
    for (const Indexing::Edge& e : ix.edges) {
      const int ua = ix.unknown[e.a], ub = ix.unknown[e.b];
      if (ua < 0 || ub < 0) continue;
      rows[std::min(ua, ub)].push_back(std::max(ua, ub));
    }
    // Compressed column storage built directly: column 2c+j holds, for each block row r of
    // block column c, rows 2r and 2r+1 (only 2r+1 in the diagonal block's second column).
    std::vector<int> outer(2 * n_ + 1, 0), inner;
    for (int c = 0; c < n_; ++c) {
      std::sort(rows[c].begin(), rows[c].end());
      rows[c].erase(std::unique(rows[c].begin(), rows[c].end()), rows[c].end());
    }
    for (int c = 0; c < n_; ++c) {
      for (int j = 0; j < 2; ++j) {
        for (int r : rows[c]) {
          for (int i = 0; i < 2; ++i) {
            if (r == c && i < j) continue;  // lower triangle of the diagonal block
            inner.push_back(2 * r + i);
          }
        }
        outer[2 * c + j + 1] = static_cast<int>(inner.size());
      }
    }
    std::vector<double> zeros(inner.size(), 0.0);
    a_ = Eigen::Map<const Eigen::SparseMatrix<double>>(2 * n_, 2 * n_, static_cast<int>(inner.size()),
                                                       outer.data(), inner.data(), zeros.data());
    b_ = Eigen::VectorXd::Zero(2 * n_);
  }

  void Reset() {
    std::fill(a_.valuePtr(), a_.valuePtr() + a_.nonZeros(), 0.0);
    b_.setZero();
  }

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
      const Mat2 ab = ja.transpose() * p * jb;  // block (ua, ub)
      if (ua > ub) {
        AddBlock(ua, ub, ab);
      } else {
        AddBlock(ub, ua, ab.transpose());
      }
    }
  }

  const Eigen::SparseMatrix<double>& matrix() const { return a_; }
  const Eigen::VectorXd& rhs() const { return b_; }

 private:
  // Adds m to block (r, c), r ≥ c, of the lower triangle.
  void AddBlock(int r, int c, const Mat2& m) {
    for (int j = 0; j < 2; ++j) {
      const int col = 2 * c + j;
      const int* inner = a_.innerIndexPtr();
      const int begin = a_.outerIndexPtr()[col], end = a_.outerIndexPtr()[col + 1];
      const int row0 = 2 * r;
      int k = static_cast<int>(std::lower_bound(inner + begin, inner + end, row0) - inner);
      for (int i = 0; i < 2; ++i) {
        if (r == c && i < j) continue;
        while (inner[k] != row0 + i) ++k;
        a_.valuePtr()[k] += m(i, j);
      }
    }
  }
  int n_;
  Eigen::SparseMatrix<double> a_;
  Eigen::VectorXd b_;
};

// InvalidArgument naming the first node whose pose is not finite after `method`: measurements
// or information too large for it (the file readers bound them; an in-memory graph may not be).
absl::Status CheckFinitePoses(const PoseGraph& graph, const char* method) {
  for (const auto& [id, node] : graph.nodes) {
    if (!node.pose.IsFinite()) {
      return absl::InvalidArgumentError(
          absl::StrCat(method, ": the pose of node ", id.ToString(),
                       " is not finite (a measurement or information too large?)"));
    }
  }
  return absl::OkStatus();
}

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
  using Solver = Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>, Eigen::Lower, BlockAmdOrdering>;
  Solver solver;
  NormalEquations normal(ix);

  // 1. Rotations: z_b − R(θ_ab) z_a = 0, weight κ = 1 / Σ_θθ.
  NormalEquations& rot = normal;
  for (const Indexing::Edge& e : ix.edges) {
    // Marginal information of θ: Ω_θθ − Ω_θt Ω_tt⁻¹ Ω_tθ (= 1 / Σ_θθ).
    const Eigen::Matrix3d& om = e.c->information;
    const double kappa =
        om(2, 2) - om.block<1, 2>(2, 0) * om.topLeftCorner<2, 2>().ldlt().solve(om.block<2, 1>(0, 2));
    const int ua = ix.unknown[e.a], ub = ix.unknown[e.b];
    const Vec2 za(std::cos(ix.nodes[e.a]->pose.theta()), std::sin(ix.nodes[e.a]->pose.theta()));
    const Vec2 zb(std::cos(ix.nodes[e.b]->pose.theta()), std::sin(ix.nodes[e.b]->pose.theta()));
    rot.Add(ua, ub, -Rot(e.c->from_to.theta()), Mat2::Identity(), kappa * Mat2::Identity(),
            Vec2::Zero(), za, zb);
  }
  solver.analyzePattern(rot.matrix());
  solver.factorize(rot.matrix());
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
  NormalEquations& trans = normal;
  trans.Reset();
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
  solver.factorize(trans.matrix());  // same pattern: the symbolic analysis is reused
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
  return CheckFinitePoses(*graph, "chordal initialisation");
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
  return CheckFinitePoses(*graph, "odometry initialisation");
}

}  // namespace adit::backend
