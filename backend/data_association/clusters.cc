#include "backend/data_association/clusters.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <set>
#include <utility>

namespace adit::backend::association {
namespace {

// The standard normal quantile (Acklam's rational approximation, |error| < 1.2e-9).
double NormalQuantile(double p) {
  static constexpr double a[] = {-3.969683028665376e+01, 2.209460984245205e+02,
                                 -2.759285104469687e+02, 1.383577518672690e+02,
                                 -3.066479806614716e+01, 2.506628277459239e+00};
  static constexpr double b[] = {-5.447609879822406e+01, 1.615858368580409e+02,
                                 -1.556989798598866e+02, 6.680131188771972e+01,
                                 -1.328068155288572e+01};
  static constexpr double c[] = {-7.784894002430293e-03, -3.223964580411365e-01,
                                 -2.400758277161838e+00, -2.549732539343734e+00,
                                 4.374664141464968e+00, 2.938163982698783e+00};
  static constexpr double d[] = {7.784695709041462e-03, 3.224671290700398e-01,
                                 2.445134137142996e+00, 3.754408661907416e+00};
  const double lo = 0.02425;
  if (p < lo) {
    const double q = std::sqrt(-2 * std::log(p));
    return (((((c[0] * q + c[1]) * q + c[2]) * q + c[3]) * q + c[4]) * q + c[5]) /
           ((((d[0] * q + d[1]) * q + d[2]) * q + d[3]) * q + 1);
  }
  if (p > 1 - lo) return -NormalQuantile(1 - p);
  const double q = p - 0.5, r = q * q;
  return (((((a[0] * r + a[1]) * r + a[2]) * r + a[3]) * r + a[4]) * r + a[5]) * q /
         (((((b[0] * r + b[1]) * r + b[2]) * r + b[3]) * r + b[4]) * r + 1);
}

int Find(std::vector<int>& parent, int x) {
  while (parent[x] != x) x = parent[x] = parent[parent[x]];
  return x;
}

}  // namespace

double Chi2Quantile(int k, double p) {
  if (k <= 0) return 0.0;
  const double h = 2.0 / (9.0 * k);
  const double t = 1.0 - h + NormalQuantile(p) * std::sqrt(h);
  return k * t * t * t;
}

std::vector<std::vector<core::ConstraintId>> ClusterJudge::Clusters(
    ConstraintStatus status) const {
  struct End {
    int a, b;
    core::ConstraintId id;
  };
  std::vector<End> ends;
  for (const auto& [id, r] : hypotheses.records) {
    if (r.constraint.status != status) continue;
    const GraphEdge& e = graph.edge(id);
    ends.push_back({std::min(e.a, e.b), std::max(e.a, e.b), id});
  }
  std::sort(ends.begin(), ends.end(), [](const End& x, const End& y) {
    return std::tie(x.a, x.b, x.id) < std::tie(y.a, y.b, y.id);
  });
  std::vector<int> parent(ends.size());
  std::iota(parent.begin(), parent.end(), 0);
  const int w = options.partner_window;
  for (size_t i = 0; i < ends.size(); ++i) {
    for (size_t j = i + 1; j < ends.size() && ends[j].a - ends[i].a <= w; ++j) {
      if (std::abs(ends[j].b - ends[i].b) <= w) parent[Find(parent, j)] = Find(parent, i);
    }
  }
  std::map<int, std::vector<core::ConstraintId>> by_root;
  for (size_t i = 0; i < ends.size(); ++i) {
    by_root[Find(parent, static_cast<int>(i))].push_back(ends[i].id);
  }
  std::vector<std::vector<core::ConstraintId>> out;
  for (auto& [root, ids] : by_root) {
    std::sort(ids.begin(), ids.end());
    out.push_back(std::move(ids));
  }
  std::sort(out.begin(), out.end());
  return out;
}

double ClusterJudge::OwnResidual(const std::vector<core::ConstraintId>& cluster) const {
  double sum = 0;
  for (const core::ConstraintId& id : cluster) sum += estimate.EdgeResidual(graph.edge(id));
  return sum / scale;
}

double GroupGate(const DataAssociationOptions& options, size_t n) {
  return options.reject_cost + 0.5 * Chi2Quantile(3 * (static_cast<int>(n) - 1), options.cluster_p);
}

double ClusterJudge::Gate(size_t n) const { return GroupGate(options, n); }

double ClusterJudge::RobustScale() const {
  if (!options.estimate_scale) return 1.0;
  std::vector<double> r;
  for (const auto& [id, c] : graph.fixed) {
    if (c.type != ConstraintType::kSequential || c.status != ConstraintStatus::kActive) continue;
    const auto edge = graph.edge_of.find(id);
    if (edge != graph.edge_of.end()) r.push_back(estimate.EdgeResidual(graph.edges[edge->second]));
  }
  if (r.size() < 10) return estimate.scale;
  std::nth_element(r.begin(), r.begin() + r.size() / 2, r.end());
  constexpr double kChi2Median3Dof = 2.366;
  return std::clamp(r[r.size() / 2] / kChi2Median3Dof, 1e-4, estimate.scale);
}

absl::StatusOr<ClusterJudge::Test> ClusterJudge::LeaveOut(
    const std::vector<core::ConstraintId>& cluster) {
  const Estimate::Saved saved = estimate.Save();
  const double before = estimate.chi2_optimum;
  double ll = 0;
  for (const core::ConstraintId& id : cluster) {
    if (absl::Status s = estimate.Deactivate(graph.edge_of.at(id)); !s.ok()) return s;
    ll += hypotheses.records.at(id).log_likelihood;
  }
  if (absl::Status s = estimate.Solve(options.solve_max_iterations); !s.ok()) return s;
  ++stats.cluster_tests;
  Test t;
  t.ran = true;
  // A bounded solve ends at or above the optimum without the cluster: Δχ² from below.
  t.excess = 0.5 * (before - estimate.chi2) / scale - ll - Gate(cluster.size());
  for (const core::ConstraintId& id : cluster) {
    if (absl::Status s = estimate.Activate(graph.edge_of.at(id)); !s.ok()) return s;
  }
  estimate.Restore(saved);
  return t;
}

absl::StatusOr<int> ClusterJudge::Judge(int max_tests, DecideReport* report) {
  if (absl::Status s = estimate.Settle(options.solve_max_iterations); !s.ok()) return s;
  scale = RobustScale();
  std::vector<std::vector<core::ConstraintId>> pending;
  for (std::vector<core::ConstraintId>& cluster : Clusters()) {
    const double own = OwnResidual(cluster);
    if (own >= options.cluster_screen * 3.0 * static_cast<double>(cluster.size())) {
      pending.push_back(std::move(cluster));
    }
  }
  int tests = 0, rejected = 0;
  std::vector<std::pair<double, std::vector<core::ConstraintId>>> gone;  // (excess, cluster)
  while (!pending.empty()) {
    std::vector<std::pair<double, size_t>> over;
    for (size_t i = 0; i < pending.size() && tests < max_tests; ++i, ++tests) {
      absl::StatusOr<Test> t = LeaveOut(pending[i]);
      if (!t.ok()) return t.status();
      if (t->excess > 0) over.push_back({t->excess, i});
    }
    if (over.empty()) break;
    std::sort(over.begin(), over.end(), std::greater<>());
    // The worst, and with it those at least half as far over the gate (clearly false on their
    // own; the rest are tested again once these are gone).
    size_t taken = 0;
    while (taken < over.size() && over[taken].first >= 0.5 * over.front().first) {
      for (const core::ConstraintId& id : pending[over[taken].second]) {
        if (absl::Status s = estimate.Deactivate(graph.edge_of.at(id)); !s.ok()) return s;
        hypotheses.SetActive(hypotheses.records.at(id), false, &stats);
        ++report->rejected;
      }
      gone.push_back({over[taken].first, pending[over[taken].second]});
      ++taken;
      ++rejected;
      ++stats.clusters_rejected;
    }
    report->changed_active_set = true;
    if (absl::Status s = estimate.Solve(options.solve_max_iterations); !s.ok()) return s;
    std::vector<std::vector<core::ConstraintId>> next;
    for (size_t k = taken; k < over.size(); ++k) next.push_back(std::move(pending[over[k].second]));
    pending = std::move(next);
    if (tests >= max_tests) break;
  }
  std::set<core::ConstraintId> judged;
  for (const auto& [excess, cluster] : gone) judged.insert(cluster.begin(), cluster.end());
  absl::StatusOr<int> back = Retry(std::move(gone), report);
  if (!back.ok()) return back.status();
  if (rejected - *back > 0) {
    // The map the rejected clusters bent is straight again: the clusters of hypotheses the search
    // had rejected meanwhile are tried again as a whole (the ones that fit best first).
    std::vector<std::pair<double, std::vector<core::ConstraintId>>> retry;
    for (std::vector<core::ConstraintId>& cluster : Clusters(ConstraintStatus::kRejected)) {
      std::erase_if(cluster, [&](const core::ConstraintId& id) {
        const HypothesisRecord& r = hypotheses.records.at(id);
        return judged.contains(id) || !r.verified || hypotheses.level_active[r.level] > 0;
      });
      if (!cluster.empty()) retry.push_back({OwnResidual(cluster), std::move(cluster)});
    }
    absl::StatusOr<int> more = Retry(std::move(retry), report);
    if (!more.ok()) return more.status();
    stats.clusters_rejected += *more;  // Retry counts them as rejected clusters coming back
  }
  return rejected - *back;
}

absl::StatusOr<int> ClusterJudge::Retry(
    std::vector<std::pair<double, std::vector<core::ConstraintId>>> gone, DecideReport* report) {
  if (gone.empty() || !options.estimate_scale) return 0;
  // Least far over the gate first: those are the true clusters the tight scale caught.
  std::sort(gone.begin(), gone.end());
  int back = 0;
  for (const auto& [excess, cluster] : gone) {
    const Estimate::Saved saved = estimate.Save();
    const double before = estimate.chi2_optimum;
    double ll = 0;
    for (const core::ConstraintId& id : cluster) {
      if (absl::Status s = estimate.Activate(graph.edge_of.at(id)); !s.ok()) return s;
      ll += hypotheses.records.at(id).log_likelihood;
    }
    if (absl::Status s = estimate.Solve(options.solve_max_iterations); !s.ok()) return s;
    ++stats.cluster_tests;
    // In the accepted graph's own variance factor, now that the worst clusters are out.
    const double cost = 0.5 * (estimate.chi2 - before) / std::max(saved.scale, scale) - ll;
    if (cost <= Gate(cluster.size())) {
      for (const core::ConstraintId& id : cluster) {
        hypotheses.SetActive(hypotheses.records.at(id), true, &stats);
        --report->rejected;
        ++report->accepted;
      }
      ++back;
      --stats.clusters_rejected;
      continue;
    }
    for (const core::ConstraintId& id : cluster) {
      if (absl::Status s = estimate.Deactivate(graph.edge_of.at(id)); !s.ok()) return s;
    }
    estimate.Restore(saved);
  }
  return back;
}

}  // namespace adit::backend::association
