#include "backend/data_association.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <deque>
#include <limits>
#include <optional>
#include <queue>
#include <set>
#include <unordered_set>

#include <Eigen/Cholesky>
#include <Eigen/LU>

#include "absl/strings/str_cat.h"
#include "backend/pose_graph.h"
#include "core/covariance.h"

namespace adit::backend {
namespace {

using Clock = std::chrono::steady_clock;
double SecondsSince(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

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

}  // namespace

struct DataAssociation::Impl {
  // One edge of the graph as the path search sees it.
  struct Edge {
    int a = 0, b = 0;
    Constraint constraint;
    Eigen::Matrix3d vector_covariance;  // covariance of the measurement as an (x, y, θ) vector
    double weight = 0;                  // its trace: the path search's length
    bool active = false;
  };
  struct Conflict {
    core::ConstraintId hypothesis;
    double gain = 0;  // reject cost saved if it could be accepted at its lower-bound cost
    std::vector<core::ConstraintId> suspects;
    int64_t seq = 0;
    bool resolved = false;
  };
  // Exact state of the problem, to put it back after a trial.
  struct Saved {
    std::map<core::SubmapId, core::Pose2> poses;
    double chi2 = 0, chi2_optimum = 0;
    bool dirty = false;
    double scale = 1;
  };

  Impl(Optimizer* o, const DataAssociationOptions& opt) : optimizer(o), options(opt) {}

  Optimizer* optimizer;
  DataAssociationOptions options;
  AssociationStats stats;
  std::unordered_map<core::SubmapId, int> node_index;
  std::vector<core::SubmapId> node_ids;
  std::vector<std::vector<int>> adjacency;  // edge indices per node
  std::vector<Edge> edges;
  std::unordered_map<core::ConstraintId, int> edge_of;  // hypotheses and fixed constraints
  std::map<core::ConstraintId, HypothesisRecord> records;
  std::vector<int> level_active;  // active hypotheses per level
  int64_t rejected_levels = 0;
  double ll_sum = 0;  // Σ log-likelihood of active hypotheses
  // χ² at the estimate, and the optimum of the active set at the last solve (a lower bound of the
  // current optimum, since only additions happened since): their difference is the slack.
  double chi2 = 0, chi2_optimum = 0;
  // The estimate is not known to be at the optimum of the active set (a decision by a bound, a
  // restore, a constraint that did not fit the estimate): the next Settle solves.
  bool dirty = false;
  double scale = 1.0;         // the variance factor σ̂² (see Half)
  int64_t active_edges = 0;
  std::vector<Conflict> conflicts;
  int64_t conflict_seq = 0;
  std::set<int64_t> waiting;                       // levels waiting for support
  std::set<int64_t> join_levels;                   // of which levels that would join components
  std::map<int64_t, int64_t> last_checked;         // waiting level → active edges at its last check
  std::vector<core::ConstraintId> touched;         // hypotheses added by the current update
  int local_solve_nodes = 0;  // set_local_solve_nodes: 0 = no local solves
  std::map<int64_t, std::vector<core::ConstraintId>> level_members;
  std::unordered_map<core::SubmapId, std::vector<core::ConstraintId>> by_to;  // hypotheses by `to`
  std::unordered_set<int> fixed_nodes;  // held by the optimiser: never moved by a local step
  std::vector<int> cross_robot_edges;   // edges between two robots' nodes (joins)
  std::map<std::vector<int64_t>, int64_t> expanded_up_to;  // frontier node → last conflict seen
  // Per-update budget.
  Clock::time_point update_start;
  int update_solves = 0;

  core::Pose2 Pose(int node) const { return *optimizer->Pose(node_ids[node]); }

  double EdgeResidual(const Edge& e) const { return Residual(Pose(e.a), Pose(e.b), e.constraint); }

  absl::StatusOr<int> AddEdge(const Constraint& c) {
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
    Edge e;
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

  // Components at robot granularity (a robot's nodes are always tied by its sequential
  // constraints): robot → the smallest robot id joined to it by active edges.
  std::map<int32_t, int32_t> RobotRoots() const {
    std::map<int32_t, int32_t> parent;
    const auto find = [&](int32_t r) {
      auto it = parent.try_emplace(r, r).first;
      while (it->second != r) {
        r = it->second;
        it = parent.try_emplace(r, r).first;
      }
      return r;
    };
    for (int ei : cross_robot_edges) {
      const Edge& e = edges[ei];
      if (!e.active) continue;
      const int32_t a = find(node_ids[e.a].robot), b = find(node_ids[e.b].robot);
      if (a != b) parent[std::max(a, b)] = std::min(a, b);
    }
    for (auto& [robot, root] : parent) root = find(robot);
    return parent;
  }
  static int32_t RootOf(const std::map<int32_t, int32_t>& roots, int32_t robot) {
    const auto it = roots.find(robot);
    return it == roots.end() ? robot : it->second;
  }
  bool SameComponent(int node_a, int node_b) const {
    const int32_t ra = node_ids[node_a].robot, rb = node_ids[node_b].robot;
    if (ra == rb) return true;
    const std::map<int32_t, int32_t> roots = RobotRoots();
    return RootOf(roots, ra) == RootOf(roots, rb);
  }

  // Activates an edge that joins two components: the component without the smaller root (its
  // frame is about to give way: the optimiser's gauge is the smallest id) is first moved rigidly
  // so that the edge holds exactly. Within a component every residual is unchanged, so the join
  // costs no χ² and the solve starts at the joined optimum. A component holding a fixed node is
  // not moved.
  absl::Status ActivateJoining(int edge) {
    const Edge& e = edges[edge];
    const int32_t robot_a = node_ids[e.a].robot, robot_b = node_ids[e.b].robot;
    if (!e.active && robot_a != robot_b) {
      const std::map<int32_t, int32_t> roots = RobotRoots();
      const int32_t root_a = RootOf(roots, robot_a), root_b = RootOf(roots, robot_b);
      if (root_a != root_b) {
        const auto holds_fixed = [&](int32_t r) {
          return std::any_of(fixed_nodes.begin(), fixed_nodes.end(),
                             [&](int n) { return RootOf(roots, node_ids[n].robot) == r; });
        };
        const bool fixed_a = holds_fixed(root_a), fixed_b = holds_fixed(root_b);
        const bool move_b = fixed_b ? false : (fixed_a || root_b > root_a);
        if (!(move_b ? fixed_b : fixed_a)) {
          const int32_t moving = move_b ? root_b : root_a;
          const core::Pose2& z = e.constraint.from_to;  // x_b = x_a · z
          const core::Pose2 t = move_b ? Pose(e.a) * z * Pose(e.b).inverse()
                                       : Pose(e.b) * z.inverse() * Pose(e.a).inverse();
          for (size_t n = 0; n < node_ids.size(); ++n) {
            if (RootOf(roots, node_ids[n].robot) == moving) {
              optimizer->SetPose(node_ids[n], t * Pose(int(n)));
            }
          }
          ++stats.joins;
        }
      }
    }
    return Activate(edge);
  }

  absl::Status Activate(int edge) {
    Edge& e = edges[edge];
    if (e.active) return absl::OkStatus();
    Constraint c = e.constraint;
    c.status = ConstraintStatus::kActive;
    if (absl::Status s = optimizer->AddConstraint(c); !s.ok()) return s;
    e.active = true;
    ++active_edges;
    const double r = EdgeResidual(e);
    chi2 += r;
    if (r > 1e-12) dirty = true;
    return absl::OkStatus();
  }

  absl::Status Deactivate(int edge) {
    Edge& e = edges[edge];
    if (!e.active) return absl::OkStatus();
    const double r = EdgeResidual(e);
    chi2 -= r;
    if (r > 1e-12) dirty = true;  // the optimum moved
    if (absl::Status s = optimizer->RemoveConstraint(e.constraint.id); !s.ok()) return s;
    e.active = false;
    --active_edges;
    return absl::OkStatus();
  }

  // Status bookkeeping of a hypothesis (its edge must already be (de)activated).
  void SetActive(HypothesisRecord& r, bool active) {
    const bool was = r.constraint.status == ConstraintStatus::kActive;
    r.constraint.status = active ? ConstraintStatus::kActive : ConstraintStatus::kRejected;
    if (was == active) return;
    int& n = level_active[r.level];
    if (active) {
      if (n++ == 0) --rejected_levels;
      ll_sum += r.log_likelihood;
      ++stats.accepted;
      --stats.rejected;
    } else {
      if (--n == 0) ++rejected_levels;
      ll_sum -= r.log_likelihood;
      --stats.accepted;
      ++stats.rejected;
    }
  }

  double slack() const { return std::max(0.0, chi2 - chi2_optimum); }
  // ½χ² in the graph's own noise scale: the information matrices of a graph are often off by a
  // common factor (sesync's intel and city10000 end at χ²/redundancy ≈ 0.02, manhattan ≈ 0.6), so
  // χ² is divided by the variance factor σ̂² estimated from the accepted graph after each solve:
  // (χ²_opt + ν₀) / (redundant dof + ν₀), a prior of ν₀ dof at scale 1.
  double Half(double chi2_value) const { return 0.5 * chi2_value / scale; }
  void UpdateScale() {
    std::set<int32_t> robots;
    for (const core::SubmapId& id : node_ids) robots.insert(id.robot);
    const double redundant =
        3.0 * std::max<int64_t>(0, active_edges - (static_cast<int64_t>(node_ids.size()) -
                                                    static_cast<int64_t>(robots.size())));
    const double prior = options.scale_prior_dof;
    scale = std::clamp((chi2_optimum + prior) / (redundant + prior), 1e-4, 1e4);
    stats.variance_factor = scale;
  }
  double LeafScore() const {
    return -Half(chi2) + ll_sum - options.reject_cost * static_cast<double>(rejected_levels);
  }

  // Per-update bookkeeping around Decide / DecideWaiting.
  void BeginUpdate(Clock::time_point start) {
    update_start = start;
    update_solves = 0;
  }
  void EndUpdate(DecideReport* report, Clock::time_point start) {
    report->solves = update_solves;
    report->seconds = SecondsSince(start);
    stats.seconds += report->seconds;
    stats.leaf_score = LeafScore();
  }

  bool BudgetLeft() const {
    return update_solves < options.max_solves_per_update &&
           SecondsSince(update_start) < options.max_seconds_per_update;
  }

  absl::Status Solve(int max_iterations) {
    SolveOptions o;
    o.max_iterations = max_iterations;
    o.function_tolerance = options.solve_function_tolerance;
    o.sparse_library = options.sparse_library;
    absl::StatusOr<SolveSummary> summary = optimizer->Solve(o);
    if (!summary.ok()) return summary.status();
    ++stats.solves;
    ++update_solves;
    chi2 = chi2_optimum = summary->final_chi2;
    dirty = !summary->converged;
    if (options.estimate_scale) UpdateScale();
    return absl::OkStatus();
  }

  absl::Status Settle(int max_iterations) {
    if (!dirty && slack() <= 1e-9 * std::max(1.0, chi2)) return absl::OkStatus();
    return Solve(max_iterations);
  }

  Saved Save() const { return Saved{optimizer->Poses(), chi2, chi2_optimum, dirty, scale}; }
  void Restore(const Saved& s) {
    for (const auto& [id, pose] : s.poses) optimizer->SetPose(id, pose);
    chi2 = s.chi2;
    chi2_optimum = s.chi2_optimum;
    dirty = s.dirty;
    scale = s.scale;
  }

  // Covariance of the relative pose X_from⁻¹·X_to composed along the cheapest path of active
  // edges (Dijkstra on the covariance trace); nullopt when none within the search budget.
  std::optional<Eigen::Matrix3d> PathCovariance(int from, int to) const {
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
      for (int ei : adjacency[u]) {
        const Edge& e = edges[ei];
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
      const Edge& e = edges[best[u].second];
      const bool forward = e.a == u;
      const core::Pose2& z = e.constraint.from_to;
      core::Pose2 step = z;
      Eigen::Matrix3d step_cov = e.vector_covariance;
      if (!forward) {
        step = z.inverse();
        const double cz = std::cos(z.theta()), sz = std::sin(z.theta());
        Eigen::Matrix3d j;
        j << -cz, -sz, sz * z.x() - cz * z.y(), sz, -cz, cz * z.x() + sz * z.y(), 0, 0, -1;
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

  struct Local {
    double delta_chi2 = std::numeric_limits<double>::infinity();
    std::vector<std::pair<int, core::Pose2>> poses;
  };

  struct Bounds {
    double upper = 0;  // accept cost ½Δχ² − ll, upper bound
    double lower = 0;  // linearised lower bound
    // √(det(map + own covariance) / det(own)): how much the map's uncertainty widens the gate.
    double inflation = std::numeric_limits<double>::infinity();
    Local local;       // the local optimisation behind the upper bound
  };

  Bounds Evaluate(const Edge& e, double ll) const {
    const core::Pose2 a = Pose(e.a), b = Pose(e.b);
    const Eigen::Vector3d err = ConstraintError(a, b, e.constraint.from_to);
    Bounds out;
    out.lower = -ll;  // no path: the two nodes are free relative to each other
    if (std::optional<Eigen::Matrix3d> c = PathCovariance(e.a, e.b)) {
      const Eigen::Matrix3d bt = RotationBlock(e.constraint.from_to.theta()).transpose();
      const Eigen::Matrix3d s = bt * *c * bt.transpose() + core::InverseSpd(e.constraint.information);
      out.lower = std::max(0.0, Half(err.dot(s.ldlt().solve(err)))) - ll;
      out.inflation = std::sqrt(s.determinant() * e.constraint.information.determinant());
    }
    double delta = err.dot(e.constraint.information * err);
    if (out.lower <= options.prune_factor * options.reject_cost) {
      out.local = WindowRefine(edge_of.at(e.constraint.id));
      delta = std::min(delta, out.local.delta_chi2);
    }
    out.upper = Half(delta + slack()) - ll;
    return out;
  }

  // The whitened χ² of every active hypothesis (for suspects).
  std::map<core::ConstraintId, double> ActiveResiduals() const {
    std::map<core::ConstraintId, double> out;
    for (const auto& [id, r] : records) {
      if (r.constraint.status != ConstraintStatus::kActive) continue;
      out[id] = EdgeResidual(edges[edge_of.at(id)]);
    }
    return out;
  }

  // Accept cost of hypothesis `id` by re-optimisation. One warm solve with it active bounds the
  // cost from above (the optimum without it is at least the last solve's); when that bound
  // accepts and `keep_if_cheaper`, it stays active. Otherwise the cost is made exact by a second
  // solve without it (needed only when the estimate had slack), which leaves the problem settled
  // without it. Suspects of a failure are returned through `suspects`.
  absl::StatusOr<double> ExactCost(const core::ConstraintId& id, bool keep_if_cheaper,
                                   std::vector<core::ConstraintId>* suspects) {
    HypothesisRecord& r = records.at(id);
    const int edge = edge_of.at(id);
    const Saved saved = Save();
    const bool saved_unsettled = saved.dirty || slack() > 1e-9 * std::max(1.0, saved.chi2);
    std::map<core::ConstraintId, double> before;
    if (suspects != nullptr) before = ActiveResiduals();
    if (absl::Status s = Activate(edge); !s.ok()) return s;
    if (absl::Status s = Solve(options.solve_max_iterations); !s.ok()) return s;
    ++stats.exact_evaluations;
    const double with = chi2;
    double cost = Half(with - saved.chi2_optimum) - r.log_likelihood;
    if (keep_if_cheaper && cost < options.reject_cost) return cost;
    if (suspects != nullptr) {
      std::vector<std::pair<double, core::ConstraintId>> rises;
      for (const auto& [other, value] : before) {
        const double rise = EdgeResidual(edges[edge_of.at(other)]) - value;
        if (rise >= options.suspect_min_rise) rises.push_back({rise, other});
      }
      std::sort(rises.begin(), rises.end(), std::greater<>());
      for (size_t k = 0; k < rises.size() && k < size_t(options.suspects_per_conflict); ++k) {
        suspects->push_back(rises[k].second);
      }
    }
    if (absl::Status s = Deactivate(edge); !s.ok()) return s;
    if (saved_unsettled) {
      chi2 = 0;  // re-optimise without it, warm from the trial's estimate
      if (absl::Status s = Solve(options.solve_max_iterations); !s.ok()) return s;
      cost = Half(with - chi2) - r.log_likelihood;
      if (keep_if_cheaper && cost < options.reject_cost) {
        if (absl::Status s = Activate(edge); !s.ok()) return s;
        if (absl::Status s = Solve(options.solve_max_iterations); !s.ok()) return s;
      }
    } else {
      Restore(saved);
    }
    return cost;
  }

  // The nodes nearest the edge's two ends through active edges (breadth first from both, in
  // turn), at most `max_nodes`, fixed nodes left out: the window of a local solve.
  std::vector<core::SubmapId> LocalWindow(const Edge& e, int max_nodes) const {
    std::vector<core::SubmapId> window;
    std::unordered_set<int> seen = {e.a, e.b};
    std::deque<int> queue = {e.a, e.b};
    while (!queue.empty() && static_cast<int>(window.size()) < max_nodes) {
      const int u = queue.front();
      queue.pop_front();
      if (!fixed_nodes.count(u)) window.push_back(node_ids[u]);
      for (int ei : adjacency[u]) {
        const Edge& next = edges[ei];
        if (!next.active) continue;
        const int v = next.a == u ? next.b : next.a;
        if (seen.insert(v).second) queue.push_back(v);
      }
    }
    return window;
  }

  // Accepts the option `id` of a level by a local solve when that proves it: with it active, a
  // solve over LocalWindow (the rest of the graph held) reaches a feasible χ², so ½(χ² −
  // χ²_opt) − ll bounds its accept cost from above, as WindowRefine's does, over a window large
  // enough for a loop's correction to spread. It proves the accept when that bound is below the
  // reject cost and below every alternative's lower bound (`rival_lower`); then the hypothesis
  // stays active at the local solve's estimate (unsettled, like an accept by the upper bound).
  // Otherwise the problem is put back exactly and false is returned.
  absl::StatusOr<bool> AcceptByLocalSolve(const core::ConstraintId& id, double lower,
                                          double rival_lower, DecideReport* report) {
    HypothesisRecord& r = records.at(id);
    const int edge = edge_of.at(id);
    const Saved saved = Save();
    if (absl::Status s = Activate(edge); !s.ok()) return s;
    SolveOptions o;
    o.max_iterations = options.solve_max_iterations;
    o.function_tolerance = options.solve_function_tolerance;
    o.sparse_library = options.sparse_library;
    o.variable_nodes = LocalWindow(edges[edge], local_solve_nodes);
    absl::StatusOr<SolveSummary> summary = optimizer->Solve(o);
    if (!summary.ok()) return summary.status();
    ++stats.local_solves;
    const double with = summary->final_chi2;
    const double cost = Half(with - saved.chi2_optimum) - r.log_likelihood;
    if (cost < options.reject_cost && cost <= rival_lower) {
      SetActive(r, true);
      r.accept_cost = cost;
      chi2 = with;
      chi2_optimum = std::min(chi2, saved.chi2_optimum + std::max(0.0, lower + r.log_likelihood));
      dirty = true;
      ++stats.accepted_by_local_solve;
      ++report->accepted;
      report->changed_active_set = true;
      return true;
    }
    if (absl::Status s = Deactivate(edge); !s.ok()) return s;
    Restore(saved);
    return false;
  }

  // Upper bound by a local optimisation: the newest `window` nodes around the hypothesis' newer
  // endpoint re-optimised (Gauss-Newton, everything else held) with `extra` active. The χ² change
  // of the edges they touch bounds the change of the optimum from above (the refined estimate is
  // feasible). Returns that change and the refined poses.
  Local WindowRefine(int extra) const {
    static constexpr int kWindow = 24;
    const int newest = std::max(edges[extra].a, edges[extra].b);
    std::vector<int> nodes;  // window nodes, by dense index (the order they were added)
    std::unordered_map<int, int> slot;
    // A robot's first node is never moved (it may hold its component's gauge).
    for (int n = newest; n >= 0 && static_cast<int>(nodes.size()) < kWindow; --n) {
      if (node_ids[n].robot != node_ids[newest].robot || node_ids[n].index == 0 ||
          fixed_nodes.count(n)) {
        continue;
      }
      slot[n] = static_cast<int>(nodes.size());
      nodes.push_back(n);
    }
    const int other = edges[extra].a == newest ? edges[extra].b : edges[extra].a;
    if (!slot.count(other) && node_ids[other].index != 0 && !fixed_nodes.count(other) &&
        static_cast<int>(nodes.size()) < kWindow + 1) {
      slot[other] = static_cast<int>(nodes.size());  // the older endpoint may move too
      nodes.push_back(other);
    }
    std::set<int> touching = {extra};
    for (int n : nodes) {
      for (int ei : adjacency[n]) {
        if (edges[ei].active) touching.insert(ei);
      }
    }
    std::vector<core::Pose2> x(nodes.size());
    for (size_t k = 0; k < nodes.size(); ++k) x[k] = Pose(nodes[k]);
    auto pose_of = [&](int n) { const auto it = slot.find(n); return it == slot.end() ? Pose(n) : x[it->second]; };
    auto cost = [&](bool with_extra) {
      double sum = 0;
      for (int ei : touching) {
        if (ei == extra && !with_extra) continue;
        sum += Residual(pose_of(edges[ei].a), pose_of(edges[ei].b), edges[ei].constraint);
      }
      return sum;
    };
    const double before = cost(false);
    double current = cost(true);
    const int dim = 3 * static_cast<int>(nodes.size());
    for (int iteration = 0; iteration < 4; ++iteration) {
      Eigen::MatrixXd h = Eigen::MatrixXd::Zero(dim, dim);
      Eigen::VectorXd g = Eigen::VectorXd::Zero(dim);
      for (int ei : touching) {
        const Edge& e = edges[ei];
        const auto sa = slot.find(e.a), sb = slot.find(e.b);
        const core::Pose2 pa = pose_of(e.a), pb = pose_of(e.b);
        const Eigen::Vector3d e0 = ConstraintError(pa, pb, e.constraint.from_to);
        Eigen::Matrix<double, 3, 6> j = Eigen::Matrix<double, 3, 6>::Zero();
        for (int k = 0; k < 6; ++k) {
          Eigen::Vector3d va = pa.vector(), vb = pb.vector();
          (k < 3 ? va[k] : vb[k - 3]) += 1e-7;
          Eigen::Vector3d d =
              ConstraintError(core::Pose2::FromVector(va), core::Pose2::FromVector(vb), e.constraint.from_to) - e0;
          d[2] = core::NormalizeAngle(d[2]);
          j.col(k) = d / 1e-7;
        }
        const Eigen::Matrix3d& info = e.constraint.information;
        const int ia = sa == slot.end() ? -1 : 3 * sa->second, ib = sb == slot.end() ? -1 : 3 * sb->second;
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
      h.diagonal().array() += 1e-9 * (1.0 + h.diagonal().array());
      const Eigen::VectorXd step = h.ldlt().solve(-g);
      if (!step.allFinite()) break;
      const std::vector<core::Pose2> keep = x;
      for (size_t k = 0; k < nodes.size(); ++k) {
        x[k] = core::Pose2::FromVector(x[k].vector() + step.segment<3>(3 * k));
      }
      const double c = cost(true);
      if (!(c < current)) {
        x = keep;
        break;
      }
      const bool small = current - c < 1e-6 * current;
      current = c;
      if (small) break;
    }
    Local out;
    out.delta_chi2 = current - before;
    for (size_t k = 0; k < nodes.size(); ++k) out.poses.push_back({nodes[k], x[k]});
    return out;
  }

  // A consistent partner of hypothesis `id` among the active and waiting ones: both ends within
  // the window on the same robots, in either orientation (robot a's submap seeing robot b's, or
  // b's seeing a's: the join searches of both robots' new submaps propose both), and the cycle
  // z⁻¹ · (x_i⁻¹x_i') · z' · (x_j'⁻¹x_j) closes under the two hypotheses' covariances (the short
  // stretches of trajectory between their ends are taken from the estimate, whose local drift
  // is small).
  bool HasPartner(const core::ConstraintId& id) const {
    const HypothesisRecord& self = records.at(id);
    const Constraint& h = self.constraint;
    const int w = options.partner_window;
    const Eigen::Matrix3d h_cov = core::InverseSpd(h.information);
    // Whether g, taken from `from` to `to` (g itself, or g reversed: z' = g⁻¹ with its
    // covariance carried through the inverse), closes the cycle with h.
    const auto closes = [&](const core::SubmapId& from, const core::SubmapId& to,
                            const core::Pose2& from_to, const Eigen::Matrix3d& covariance) {
      const core::Pose2 p = Pose(node_index.at(h.from)).between(Pose(node_index.at(from)));
      const core::Pose2 q = Pose(node_index.at(to)).between(Pose(node_index.at(h.to)));
      const Eigen::Vector3d e = (h.from_to.inverse() * p * from_to * q).vector();
      // Covariance of the cycle error: h's own, and g's carried into h's `to` frame (rotation
      // only: the stretch between the two `to` ends is short).
      const Eigen::Matrix3d rg = RotationBlock((h.from_to.inverse() * p * from_to).theta());
      const Eigen::Matrix3d cov = h_cov + rg * covariance * rg.transpose();
      return e.dot(cov.ldlt().solve(e)) < options.partner_chi2;
    };
    const auto usable = [&](const core::ConstraintId& other) {
      const HypothesisRecord& r = records.at(other);
      return other != id && r.constraint.status != ConstraintStatus::kRejected &&
             r.level != self.level;  // not an alternative of the same pair
    };
    // Same orientation: g.from near h.from, g.to near h.to.
    for (int64_t to = h.to.index - w; to <= h.to.index + w; ++to) {
      const auto bucket = by_to.find(core::SubmapId{h.to.robot, to});
      if (bucket == by_to.end()) continue;
      for (const core::ConstraintId& other : bucket->second) {
        if (!usable(other)) continue;
        const Constraint& g = records.at(other).constraint;
        if (g.from.robot != h.from.robot || std::abs(g.from.index - h.from.index) > w) continue;
        if (closes(g.from, g.to, g.from_to, core::InverseSpd(g.information))) return true;
      }
    }
    if (h.from.robot == h.to.robot) return false;
    // The other orientation: g.to near h.from, g.from near h.to; z' = g⁻¹.
    for (int64_t to = h.from.index - w; to <= h.from.index + w; ++to) {
      const auto bucket = by_to.find(core::SubmapId{h.from.robot, to});
      if (bucket == by_to.end()) continue;
      for (const core::ConstraintId& other : bucket->second) {
        if (!usable(other)) continue;
        const Constraint& g = records.at(other).constraint;
        if (g.from.robot != h.to.robot || std::abs(g.from.index - h.to.index) > w) continue;
        // The covariance of g⁻¹: g's (in its own frame) as a vector covariance in g.from's
        // frame, through the Jacobian of the inverse, back into the frame of g⁻¹.
        const core::Pose2& z = g.from_to;
        const double cz = std::cos(z.theta()), sz = std::sin(z.theta());
        Eigen::Matrix3d j;
        j << -cz, -sz, sz * z.x() - cz * z.y(), sz, -cz, cz * z.x() + sz * z.y(), 0, 0, -1;
        const Eigen::Matrix3d r = RotationBlock(z.theta());
        const Eigen::Matrix3d vector_cov =
            j * r * core::InverseSpd(g.information) * r.transpose() * j.transpose();
        const Eigen::Matrix3d r_inverse = RotationBlock(-z.theta());
        const Eigen::Matrix3d cov = r_inverse.transpose() * vector_cov * r_inverse;
        if (closes(g.to, g.from, z.inverse(), cov)) return true;
      }
    }
    return false;
  }

  // A level whose pair lies in two components (robots with unrelated frames): the riskiest
  // decision (a wrong join destroys two maps) and one the map cannot check (no path: any
  // alignment fits). So it is never taken on the match alone: it waits until a consistent partner
  // exists (HasPartner: another alignment between the same two stretches of trajectory whose cycle
  // closes), whatever require_support says. Then the best-matching alternative with a partner joins
  // the components (ActivateJoining: χ²-free), and the partner, now a hypothesis within one
  // component, is decided by the ordinary test. Backtracking may reject a join later: the
  // components split again (their poses stay where they are).
  absl::Status DecideJoin(const std::vector<core::ConstraintId>& group, DecideReport* report) {
    std::optional<core::ConstraintId> best;
    for (const core::ConstraintId& id : group) {
      if (!HasPartner(id)) continue;
      if (!best || records.at(id).log_likelihood > records.at(*best).log_likelihood) best = id;
    }
    const int64_t level = records.at(group.front()).level;
    if (!best) {
      for (const core::ConstraintId& id : group) {
        HypothesisRecord& r = records.at(id);
        r.constraint.status = ConstraintStatus::kCandidate;
        r.accept_cost = -r.log_likelihood;
        r.cost_exact = false;
      }
      waiting.insert(level);
      join_levels.insert(level);
      ++report->rejected;
      return absl::OkStatus();
    }
    HypothesisRecord& r = records.at(*best);
    if (absl::Status s = ActivateJoining(edge_of.at(*best)); !s.ok()) return s;
    SetActive(r, true);
    r.verified = true;
    r.accept_cost = -r.log_likelihood;
    r.cost_exact = false;
    waiting.erase(level);
    ++report->accepted;
    report->changed_active_set = true;
    return absl::OkStatus();
  }

  // One greedy level.
  absl::Status DecideLevel(std::vector<core::ConstraintId> group, DecideReport* report,
                           bool force_verified = false) {
    struct Option {
      core::ConstraintId id;
      Bounds bounds;
    };
    {
      const Edge& e = edges[edge_of.at(group.front())];
      if (!SameComponent(e.a, e.b)) return DecideJoin(group, report);
    }
    std::vector<Option> options_;
    for (const core::ConstraintId& id : group) {
      options_.push_back({id, Evaluate(edges[edge_of.at(id)], records.at(id).log_likelihood)});
    }
    const double c = options.reject_cost;
    bool verified = force_verified || !options.require_support;
    bool plausible = false;
    for (const Option& o : options_) {
      HypothesisRecord& r = records.at(o.id);
      r.accept_cost = o.bounds.lower;
      r.cost_exact = false;
      verified = verified || o.bounds.inflation <= options.verified_inflation;
      plausible = plausible || o.bounds.lower <= options.prune_factor * c;
    }
    if (!verified && plausible) {
      for (const Option& o : options_) verified = verified || HasPartner(o.id);
    }
    if (!verified && plausible) {  // wait for support: a candidate, not acting
      for (const Option& o : options_) {
        records.at(o.id).constraint.status = ConstraintStatus::kCandidate;
      }
      waiting.insert(records.at(group.front()).level);
      ++report->rejected;
      return absl::OkStatus();
    }
    for (const Option& o : options_) records.at(o.id).verified = verified;
    // 1. Accept by the upper bound when it also beats every alternative's lower bound.
    std::sort(options_.begin(), options_.end(),
              [](const Option& a, const Option& b) { return a.bounds.upper < b.bounds.upper; });
    const Option& cheapest = options_.front();
    bool dominates = cheapest.bounds.upper < c;
    for (size_t k = 1; k < options_.size(); ++k) {
      dominates = dominates && cheapest.bounds.upper <= options_[k].bounds.lower;
    }
    if (dominates) {
      HypothesisRecord& r = records.at(cheapest.id);
      const double before = chi2;
      if (absl::Status s = Activate(edge_of.at(cheapest.id)); !s.ok()) return s;
      SetActive(r, true);
      r.accept_cost = cheapest.bounds.upper;
      // The locally re-optimised poses when they beat the estimate (χ² only drops); the optimum's
      // lower bound rises by the hypothesis' linearised lower bound (information only adds).
      const Local& local = cheapest.bounds.local;
      if (std::isfinite(local.delta_chi2) && before + local.delta_chi2 < chi2) {
        for (const auto& [node, pose] : local.poses) optimizer->SetPose(node_ids[node], pose);
        chi2 = before + local.delta_chi2;
      }
      // Half the linearised bound: it is not a bound when the residual is far from linear.
      chi2_optimum = std::min(chi2, chi2_optimum + std::max(0.0, cheapest.bounds.lower + r.log_likelihood));
      dirty = true;
      ++stats.accepted_by_upper_bound;
      ++report->accepted;
      report->changed_active_set = true;
      return absl::OkStatus();
    }
    // 2. Exact evaluation of every alternative the lower bound does not rule out.
    std::sort(options_.begin(), options_.end(),
              [](const Option& a, const Option& b) { return a.bounds.lower < b.bounds.lower; });
    // 1b. Behind a backlog, first a local solve for the likeliest alternative (one per level).
    if (local_solve_nodes > 0 && options_.front().bounds.lower <= options.prune_factor * c) {
      double rival_lower = std::numeric_limits<double>::infinity();
      for (size_t k = 1; k < options_.size(); ++k) {
        rival_lower = std::min(rival_lower, options_[k].bounds.lower);
      }
      absl::StatusOr<bool> accepted = AcceptByLocalSolve(
          options_.front().id, options_.front().bounds.lower, rival_lower, report);
      if (!accepted.ok()) return accepted.status();
      if (*accepted) return absl::OkStatus();
    }
    std::vector<std::pair<double, core::ConstraintId>> exact;
    for (const Option& o : options_) {
      if (o.bounds.lower > options.prune_factor * c) {
        ++stats.rejected_by_lower_bound;
        continue;
      }
      const bool only = options_.size() == 1;
      std::vector<core::ConstraintId> suspects;
      absl::StatusOr<double> cost = ExactCost(o.id, only, &suspects);
      if (!cost.ok()) return cost.status();
      HypothesisRecord& r = records.at(o.id);
      r.accept_cost = *cost;
      r.cost_exact = true;
      if (only && *cost < c) {
        SetActive(r, true);
        ++report->accepted;
        report->changed_active_set = true;
        return absl::OkStatus();
      }
      if (*cost >= c) {
        r.conflict = true;
        ++stats.conflicts;
        const double gain = std::max(0.0, c - std::max(0.0, o.bounds.lower));
        conflicts.push_back(Conflict{o.id, gain, std::move(suspects), ++conflict_seq, false});
      }
      exact.push_back({*cost, o.id});
    }
    std::sort(exact.begin(), exact.end());
    if (!exact.empty() && exact.front().first < c) {
      const core::ConstraintId id = exact.front().second;
      if (absl::Status s = Activate(edge_of.at(id)); !s.ok()) return s;
      if (absl::Status s = Solve(options.solve_max_iterations); !s.ok()) return s;
      SetActive(records.at(id), true);
      ++report->accepted;
      report->changed_active_set = true;
      return absl::OkStatus();
    }
    ++report->rejected;
    return absl::OkStatus();
  }

  // Waiting levels that have found a consistent partner are decided now (in level order).
  // With `recheck_map`, also those the map can now check (it tightened: a solve happened); with
  // `all`, every waiting level (the end of a batch: the map is as tight as it gets).
  absl::Status DecideSupported(DecideReport* report, bool recheck_map = false, bool all = false) {
    // Re-checking costs a path search per waiting level: at most this many per update.
    static constexpr int kMaxRechecks = 16;
    static constexpr int64_t kRecheckAfterEdges = 8;
    int rechecks = 0;
    for (bool again = true; again;) {
      again = false;
      for (auto it = waiting.begin(); it != waiting.end(); ++it) {
        const std::vector<core::ConstraintId>& ids = level_members.at(*it);
        bool join_ready = false;
        if (join_levels.count(*it)) {
          const Edge& e = edges[edge_of.at(ids.front())];
          if (SameComponent(e.a, e.b)) {
            join_levels.erase(*it);  // joined meanwhile: an ordinary waiting level now
          } else {
            // Still a join: only a real partner decides it (never the end of a batch).
            bool partner = false;
            for (const auto& id : ids) partner = partner || HasPartner(id);
            if (!partner) continue;
            join_ready = true;
          }
        }
        bool partner = all || join_ready;
        // A new partner can only be a hypothesis of this update near both ends.
        bool near = all || recheck_map;
        const Constraint& w = records.at(ids.front()).constraint;
        for (const core::ConstraintId& t : touched) {
          if (near) break;
          const Constraint& n = records.at(t).constraint;
          near = n.from.robot == w.from.robot && n.to.robot == w.to.robot &&
                 std::abs(n.from.index - w.from.index) <= options.partner_window &&
                 std::abs(n.to.index - w.to.index) <= options.partner_window;
        }
        for (const auto& id : ids) partner = partner || (near && HasPartner(id));
        // Re-check a level only when the map gained constraints since its last check.
        int64_t& checked_at = last_checked[*it];
        if (!partner && recheck_map && rechecks < kMaxRechecks &&
            active_edges >= checked_at + kRecheckAfterEdges) {
          ++rechecks;
          checked_at = active_edges;
          for (const auto& id : ids) {
            const Bounds b = Evaluate(edges[edge_of.at(id)], records.at(id).log_likelihood);
            partner = partner || b.inflation <= options.verified_inflation;
          }
        }
        if (!partner) continue;
        for (const auto& id : ids) records.at(id).constraint.status = ConstraintStatus::kRejected;
        const std::vector<core::ConstraintId> group = ids;
        waiting.erase(it);
        ++stats.supported;
        if (absl::Status s = DecideLevel(group, report, /*force_verified=*/true); !s.ok()) return s;
        again = true;
        break;
      }
    }
    stats.waiting = static_cast<int64_t>(waiting.size());
    return absl::OkStatus();
  }

  // Frontier node = a set of accepted suspects to reject; its optimistic score over the leaf.
  struct Candidate {
    std::vector<core::ConstraintId> reject;
    std::vector<int> conflicts;  // unresolved conflicts it would re-try
    double optimism = 0;         // optimistic score − leaf score
  };

  // Frontier nodes worth expanding, best first. Two kinds:
  //  * rejecting accepted hypotheses whose residual is now large: χ²_opt without them is at most
  //    the current χ² minus their residual, so rejecting s gains at least ½r_s − ll_s − c (a
  //    guaranteed improvement when positive); a cluster of the largest residuals together, which
  //    catches groups of mutually consistent false closures that share the load;
  //  * rejecting the suspects of conflicts: optimistic gain = the reject cost the conflicts would
  //    save (at their lower-bound cost) minus what rejecting the suspects costs now.
  std::vector<Candidate> Candidates() const {
    const double c = options.reject_cost;
    std::map<core::ConstraintId, double> gain_of;  // ½r − ll − c of every active hypothesis
    for (const auto& [id, r] : ActiveResiduals()) {
      gain_of[id] = Half(r) - records.at(id).log_likelihood - c;
    }
    std::set<std::vector<core::ConstraintId>> sets;
    std::vector<std::pair<double, core::ConstraintId>> large;
    for (const auto& [id, g] : gain_of) {
      if (g > 0) sets.insert({id});
      if (g > -0.75 * c) large.push_back({g, id});
    }
    std::sort(large.begin(), large.end(), std::greater<>());
    if (large.size() > 1) {
      std::vector<core::ConstraintId> cluster;
      double sum = 0;
      for (size_t k = 0; k < large.size() && k < size_t(2 * options.suspects_per_conflict); ++k) {
        cluster.push_back(large[k].second);
        sum += large[k].first;
      }
      std::sort(cluster.begin(), cluster.end());
      if (sum > 0) sets.insert(cluster);
    }
    for (const Conflict& k : conflicts) {
      if (k.resolved) continue;
      std::vector<core::ConstraintId> active;
      for (const core::ConstraintId& s : k.suspects) {
        if (gain_of.count(s)) active.push_back(s);
      }
      for (const core::ConstraintId& s : active) sets.insert({s});
      if (active.size() > 1) {
        std::sort(active.begin(), active.end());
        sets.insert(active);
      }
    }
    std::vector<Candidate> out;
    for (const auto& set : sets) {
      std::vector<int64_t> key;
      for (const auto& id : set) key.push_back(id.value);
      const auto memo = expanded_up_to.find(key);
      if (memo != expanded_up_to.end() && memo->second == stats.levels + conflict_seq) continue;
      Candidate cand;
      cand.reject = set;
      double gain = 0;
      for (size_t k = 0; k < conflicts.size(); ++k) {
        const Conflict& conflict = conflicts[k];
        if (conflict.resolved) continue;
        bool names = false;
        for (const auto& s : conflict.suspects) {
          names = names || std::binary_search(set.begin(), set.end(), s);
        }
        if (!names) continue;
        gain += conflict.gain;
        cand.conflicts.push_back(static_cast<int>(k));
      }
      for (const auto& s : set) gain += gain_of.at(s);
      cand.optimism = gain;
      if (cand.optimism > 0) out.push_back(std::move(cand));
    }
    std::sort(out.begin(), out.end(),
              [](const Candidate& a, const Candidate& b) { return a.optimism > b.optimism; });
    return out;
  }

  // Expands one frontier node; returns true when it switched to the new leaf.
  absl::StatusOr<bool> Expand(const Candidate& cand) {
    if (absl::Status s = Settle(options.solve_max_iterations); !s.ok()) return s;
    const double old_leaf = LeafScore();
    const Saved saved = Save();
    std::vector<int64_t> key;
    for (const auto& id : cand.reject) key.push_back(id.value);
    expanded_up_to[key] = stats.levels + conflict_seq;
    ++stats.expansions;
    for (const auto& id : cand.reject) {
      if (absl::Status s = Deactivate(edge_of.at(id)); !s.ok()) return s;
      SetActive(records.at(id), false);
    }
    std::vector<core::ConstraintId> retried;
    for (int k : cand.conflicts) {
      const core::ConstraintId id = conflicts[k].hypothesis;
      HypothesisRecord& r = records.at(id);
      if (r.constraint.status == ConstraintStatus::kActive) continue;
      if (level_active[r.level] > 0) continue;  // another alignment of its pair is active
      if (absl::Status s = Activate(edge_of.at(id)); !s.ok()) return s;
      SetActive(r, true);
      retried.push_back(id);
    }
    // A level the rejection empties re-tries its best other alignment.
    for (const auto& id : cand.reject) {
      const int64_t level = records.at(id).level;
      if (level_active[level] > 0) continue;
      const core::ConstraintId* best = nullptr;
      for (const core::ConstraintId& other : level_members.at(level)) {
        if (std::find(cand.reject.begin(), cand.reject.end(), other) != cand.reject.end()) continue;
        if (best == nullptr || records.at(other).log_likelihood > records.at(*best).log_likelihood) {
          best = &other;
        }
      }
      if (best == nullptr) continue;
      if (absl::Status s = Activate(edge_of.at(*best)); !s.ok()) return s;
      SetActive(records.at(*best), true);
      retried.push_back(*best);
    }
    if (absl::Status s = Solve(2 * options.solve_max_iterations); !s.ok()) return s;
    // A re-tried hypothesis that still does not fit goes back out (the estimate stays feasible,
    // so the χ² only drops by its residual).
    for (auto it = retried.begin(); it != retried.end();) {
      HypothesisRecord& r = records.at(*it);
      if (Half(EdgeResidual(edges[edge_of.at(*it)])) - r.log_likelihood < options.reject_cost) {
        ++it;
        continue;
      }
      if (absl::Status s = Deactivate(edge_of.at(*it)); !s.ok()) return s;
      SetActive(r, false);
      it = retried.erase(it);
    }
    chi2_optimum = std::min(chi2_optimum, chi2);
    const double new_leaf = LeafScore();
    if (new_leaf > old_leaf + 1e-9) {
      ++stats.switches;
      for (int k : cand.conflicts) conflicts[k].resolved = true;
      for (const auto& id : retried) {
        HypothesisRecord& r = records.at(id);
        r.accept_cost = Half(EdgeResidual(edges[edge_of.at(id)])) - r.log_likelihood;
        r.conflict = false;
      }
      return true;
    }
    for (const auto& id : retried) {
      if (absl::Status s = Deactivate(edge_of.at(id)); !s.ok()) return s;
      SetActive(records.at(id), false);
    }
    for (const auto& id : cand.reject) {
      if (absl::Status s = Activate(edge_of.at(id)); !s.ok()) return s;
      SetActive(records.at(id), true);
    }
    Restore(saved);
    return false;
  }

  // Rejected hypotheses that fit the current estimate: accepting h gains at least
  // c − (½r_h − ll_h) (the estimate stays feasible with χ² + r_h), so they are accepted at once.
  absl::Status ReacceptFitting(DecideReport* report) {
    for (auto& [id, r] : records) {
      if (r.constraint.status != ConstraintStatus::kRejected || level_active[r.level] > 0) continue;
      if (!r.verified) continue;  // the map never checked it: it needs support first
      const int edge = edge_of.at(id);
      const double cost = Half(EdgeResidual(edges[edge])) - r.log_likelihood;
      if (cost >= options.reject_cost) continue;
      if (absl::Status s = Activate(edge); !s.ok()) return s;
      SetActive(r, true);
      r.accept_cost = cost;
      r.conflict = false;
      ++stats.reaccepted;
      ++report->accepted;
      report->changed_active_set = true;
    }
    for (Conflict& k : conflicts) {
      if (records.at(k.hypothesis).constraint.status == ConstraintStatus::kActive) k.resolved = true;
    }
    return absl::OkStatus();
  }

  absl::Status Backtrack(DecideReport* report, bool anything_moved) {
    if (!anything_moved) return absl::OkStatus();
    if (absl::Status s = ReacceptFitting(report); !s.ok()) return s;
    for (;;) {
      std::vector<Candidate> candidates = Candidates();
      if (candidates.empty()) return absl::OkStatus();
      if (report->expansions >= options.max_expansions_per_update || !BudgetLeft()) {
        report->bound_cut = true;
        ++stats.bound_cuts;
        return absl::OkStatus();
      }
      absl::StatusOr<bool> switched = Expand(candidates.front());
      if (!switched.ok()) return switched.status();
      ++report->expansions;
      if (*switched) {
        ++report->switches;
        report->changed_active_set = true;
      }
    }
  }
};

DataAssociation::DataAssociation(Optimizer* optimizer, const DataAssociationOptions& options)
    : impl_(std::make_unique<Impl>(optimizer, options)) {}
DataAssociation::~DataAssociation() = default;

void DataAssociation::AddNode(const core::SubmapId& id, const core::Pose2& map_from_node) {
  impl_->optimizer->SetPose(id, map_from_node);
  if (impl_->node_index.count(id)) return;
  impl_->node_index[id] = static_cast<int>(impl_->node_ids.size());
  impl_->node_ids.push_back(id);
  impl_->adjacency.emplace_back();
}

absl::Status DataAssociation::SetFixed(const core::SubmapId& id, bool fixed) {
  if (absl::Status s = impl_->optimizer->SetFixed(id, fixed); !s.ok()) return s;
  const auto it = impl_->node_index.find(id);
  if (it == impl_->node_index.end()) return absl::NotFoundError(absl::StrCat("no node ", id.ToString()));
  if (fixed) impl_->fixed_nodes.insert(it->second);
  else impl_->fixed_nodes.erase(it->second);
  return absl::OkStatus();
}

absl::Status DataAssociation::AddFixedConstraint(const Constraint& constraint) {
  absl::StatusOr<int> edge = impl_->AddEdge(constraint);
  if (!edge.ok()) return edge.status();
  const absl::Status s = impl_->ActivateJoining(*edge);
  if (!s.ok()) {
    impl_->edge_of.erase(constraint.id);  // keep the edge list consistent with the problem
    impl_->edges[*edge].active = false;
  }
  return s;
}

absl::Status DataAssociation::RemoveFixedConstraint(const core::ConstraintId& id) {
  const auto it = impl_->edge_of.find(id);
  if (it == impl_->edge_of.end() || impl_->records.count(id)) {
    return absl::NotFoundError(absl::StrCat("no fixed constraint ", id.value));
  }
  return impl_->Deactivate(it->second);
}

absl::StatusOr<DecideReport> DataAssociation::Decide(std::vector<std::vector<Hypothesis>> groups) {
  Impl& m = *impl_;
  const auto start = Clock::now();
  m.BeginUpdate(start);
  const int64_t conflicts_before = m.stats.conflicts;
  m.touched.clear();
  DecideReport report;
  for (std::vector<Hypothesis>& group : groups) {
    if (group.empty()) continue;
    const int64_t level = static_cast<int64_t>(m.level_active.size());
    std::vector<core::ConstraintId> ids;
    std::vector<int> added;
    absl::Status bad;
    for (Hypothesis& h : group) {
      absl::StatusOr<int> edge = m.AddEdge(h.constraint);
      if (!edge.ok()) {
        bad = edge.status();
        break;
      }
      added.push_back(*edge);
      ids.push_back(h.constraint.id);
    }
    if (!bad.ok()) {  // nothing of a malformed group is kept
      for (int e : added) m.edge_of.erase(m.edges[e].constraint.id);
      return bad;
    }
    m.level_active.push_back(0);
    ++m.rejected_levels;
    ++m.stats.levels;
    for (size_t k = 0; k < group.size(); ++k) {
      HypothesisRecord r;
      r.constraint = group[k].constraint;
      r.constraint.status = ConstraintStatus::kRejected;
      r.level = level;
      r.log_likelihood = std::min(0.0, group[k].log_likelihood);
      m.records[ids[k]] = r;
      m.by_to[r.constraint.to].push_back(ids[k]);
      ++m.stats.hypotheses;
      ++m.stats.rejected;
    }
    ++report.levels;
    m.level_members[level] = ids;
    m.touched.insert(m.touched.end(), ids.begin(), ids.end());
    if (absl::Status s = m.DecideLevel(ids, &report); !s.ok()) return s;
    if (absl::Status s = m.DecideSupported(&report); !s.ok()) return s;
  }
  if (m.options.backtracking) {
    // Residuals change only when the estimate moved by a solve or a conflict appeared.
    // Waiting levels may have become checkable when the map changed.
    if ((m.update_solves > 0 || report.changed_active_set) && !m.waiting.empty()) {
      if (absl::Status s = m.DecideSupported(&report, /*recheck_map=*/true); !s.ok()) return s;
    }
    const bool moved = m.update_solves > 0 || m.stats.conflicts > conflicts_before;
    if (absl::Status s = m.Backtrack(&report, moved); !s.ok()) return s;
  }
  m.EndUpdate(&report, start);
  return report;
}

absl::Status DataAssociation::Restore(const HypothesisRecord& record) {
  Impl& m = *impl_;
  absl::StatusOr<int> edge = m.AddEdge(record.constraint);
  if (!edge.ok()) return edge.status();
  const int64_t level = record.level >= 0 ? record.level : static_cast<int64_t>(m.level_active.size());
  while (static_cast<int64_t>(m.level_active.size()) <= level) {
    m.level_active.push_back(0);
    ++m.rejected_levels;
    ++m.stats.levels;
  }
  HypothesisRecord r = record;
  r.level = level;
  const bool active = record.constraint.status == ConstraintStatus::kActive;
  r.constraint.status = ConstraintStatus::kRejected;
  m.records[r.constraint.id] = r;
  m.by_to[r.constraint.to].push_back(r.constraint.id);
  m.level_members[level].push_back(r.constraint.id);
  ++m.stats.hypotheses;
  ++m.stats.rejected;
  if (active) {
    if (absl::Status s = m.ActivateJoining(*edge); !s.ok()) return s;
    m.SetActive(m.records[r.constraint.id], true);
  }
  return absl::OkStatus();
}

absl::Status DataAssociation::Override(const core::ConstraintId& id, bool active) {
  Impl& m = *impl_;
  const auto it = m.records.find(id);
  if (it == m.records.end()) return absl::NotFoundError(absl::StrCat("no hypothesis ", id.value));
  const int edge = m.edge_of.at(id);
  if (absl::Status s = active ? m.ActivateJoining(edge) : m.Deactivate(edge); !s.ok()) return s;
  m.SetActive(it->second, active);
  return absl::OkStatus();
}

absl::Status DataAssociation::Settle(int max_iterations) { return impl_->Settle(max_iterations); }

absl::StatusOr<DecideReport> DataAssociation::DecideWaiting() {
  Impl& m = *impl_;
  const auto start = Clock::now();
  m.BeginUpdate(start);
  DecideReport report;
  if (absl::Status s = m.Settle(m.options.solve_max_iterations); !s.ok()) return s;
  if (absl::Status s = m.DecideSupported(&report, false, /*all=*/true); !s.ok()) return s;
  if (m.options.backtracking) {
    if (absl::Status s = m.Backtrack(&report, true); !s.ok()) return s;
  }
  m.EndUpdate(&report, start);
  return report;
}
void DataAssociation::set_local_solve_nodes(int nodes) { impl_->local_solve_nodes = std::max(0, nodes); }

void DataAssociation::NoteSolved(double final_chi2, bool converged) {
  Impl& m = *impl_;
  m.chi2 = m.chi2_optimum = final_chi2;
  m.dirty = !converged;
  if (m.options.estimate_scale) m.UpdateScale();
}

bool DataAssociation::settled() const {
  return !impl_->dirty && impl_->slack() <= 1e-9 * std::max(1.0, impl_->chi2);
}

const std::map<core::ConstraintId, HypothesisRecord>& DataAssociation::hypotheses() const {
  return impl_->records;
}
const AssociationStats& DataAssociation::stats() const { return impl_->stats; }
double DataAssociation::LeafScore() const { return impl_->LeafScore(); }

}  // namespace adit::backend
