// Group judgement of the lazy search (data_association.h, DataAssociationOptions::judge_clusters):
// a group of mutually consistent false loop closures supports itself (each member is the others'
// consistent partner, and together they bend the map until each one alone costs less than the
// reject cost), so accepted hypotheses are judged as clusters against the rest of the graph, after
// RRR's clusters (Latif, Cadena, Neira 2013) and PCM's joint consistency (Mangelson et al. 2018):
//   * a cluster: accepted hypotheses linked (single linkage) when both their ends lie within
//     `partner_window` nodes of each other's, i.e. between the same two stretches of trajectory;
//   * its joint test: the χ² the rest of the graph gains when the whole cluster leaves,
//     Δχ² = χ²_opt(accepted) − χ²_opt(accepted \ cluster) (a warm solve), in the graph's noise
//     scale; the cluster is rejected when ½Δχ²/σ̂² − Σ ll exceeds
//         reject_cost + ½ χ²_{3(n−1)}(cluster_p),
//     n its size. One member pays the reject cost (the tree's rule for n = 1, unchanged); the
//     further members, consistent with it, are one piece of evidence and may add only their own
//     3-dof noise. The tree's sum rule would let a group of n through until ½Δχ² = n·reject_cost.
//   * screening: a cluster is tested only when its members' own residual Σ eᵀΩe/σ̂² reaches
//     `cluster_screen` × 3n (a cluster that fits its own noise leaves little strain behind);
//   * order: the tested clusters over the gate, worst excess first, then the clusters still over
//     the gate are re-tested (removing the worst often relieves the others);
//     afterwards the search re-accepts rejected hypotheses that now fit (backtracking).
// The noise scale of the test is robust (RobustScale below). Several clusters far over the gate
// go in one round: the worst and those at least half as far over it. Then the backtracking: the
// rejected clusters are re-tried one by one (Retry), each kept when it passes the gate in the
// variance factor of the graph the worst clusters have left; and the clusters of hypotheses the
// search itself rejected (under the bent map) are tried again the same way.
// Thread-safety: none; owned by one DataAssociation.
#pragma once

#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "backend/data_association/estimate.h"

namespace adit::backend::association {

// χ²_k quantile at probability p (Wilson–Hilferty; 0 for k ≤ 0), good to ~1 % for k ≥ 3.
double Chi2Quantile(int k, double p);

// The group gate of n mutually consistent hypotheses judged as one piece of evidence:
// reject_cost + ½χ²_{3(n−1)}(cluster_p) (the cluster judgement's and the join review's).
double GroupGate(const DataAssociationOptions& options, size_t n);

struct ClusterJudge {
  ClusterJudge(const DataAssociationOptions& opt, HypothesisGraph& g, Hypotheses& h, Estimate& e,
               AssociationStats& s)
      : options(opt), graph(g), hypotheses(h), estimate(e), stats(s) {}

  // The clusters of the hypotheses of one status (ids in each, clusters in order of their first
  // id): kActive for the judgement, kRejected for the re-try after it.
  std::vector<std::vector<core::ConstraintId>> Clusters(
      ConstraintStatus status = ConstraintStatus::kActive) const;

  // Judges the accepted clusters as described above, within `max_tests` leave-out solves;
  // rejected clusters' hypotheses become kRejected. Returns the number of clusters rejected.
  absl::StatusOr<int> Judge(int max_tests, DecideReport* report);

  const DataAssociationOptions& options;
  HypothesisGraph& graph;
  Hypotheses& hypotheses;
  Estimate& estimate;
  AssociationStats& stats;

 private:
  struct Test {
    double excess = 0;  // ½Δχ²/σ̂² − Σll − gate (> 0: reject)
    bool ran = false;
  };
  // The leave-out test of one cluster; the problem is put back exactly.
  absl::StatusOr<Test> LeaveOut(const std::vector<core::ConstraintId>& cluster);
  double OwnResidual(const std::vector<core::ConstraintId>& cluster) const;
  // The noise scale of the test: the median whitened χ² of the active sequential constraints
  // over χ²₃'s median, at most the variance factor (1 without estimate_scale). False clusters
  // the search accepted inflate the variance factor (intel's goes from 0.03 to 3 with 150 of
  // them), which would let them pass their own test; most odometry steps stay untouched.
  double RobustScale() const;
  // reject_cost + ½χ²_{3(n−1)}(cluster_p).
  double Gate(size_t n) const;
  // Re-tries the rejected clusters (excess, ids), least far over the gate first: each is added
  // back with a solve and kept when its accept cost in the variance factor of the graph without
  // the rejected clusters (at least the robust scale) is within the gate. Returns how many.
  absl::StatusOr<int> Retry(std::vector<std::pair<double, std::vector<core::ConstraintId>>> gone,
                            DecideReport* report);
  double scale = 1.0;
};

}  // namespace adit::backend::association
