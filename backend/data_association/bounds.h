// Bounds on a hypothesis' accept cost ½Δχ² − ll, the lazy search's way of deciding without a
// solve (data_association.h explains how they are used):
//   * a LOWER bound, linearised: Δχ² ≥ eᵀ(B C Bᵀ + Ω⁻¹)⁻¹e, C the covariance of the relative pose
//     composed along the cheapest path of active constraints between the two nodes;
//   * an UPPER bound: the current cost plus the hypothesis' whitened residual, or a local
//     Gauss-Newton refinement of a window of nodes (feasible, so an upper bound), plus the slack;
//   * the gate's inflation, which says whether the map can check the hypothesis at all.
// Also the window of a local solve (the nodes nearest an edge's ends).
// Thread-safety: none; read-only over the graph and the estimate.
#pragma once

#include <limits>
#include <optional>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "backend/data_association/estimate.h"

namespace adit::backend::association {

// A local optimisation of the poses near a hypothesis (with it active).
struct LocalRefinement {
  double delta_chi2 = std::numeric_limits<double>::infinity();
  std::vector<std::pair<int, core::Pose2>> poses;
};

struct Bounds {
  double upper = 0;  // accept cost ½Δχ² − ll, upper bound
  double lower = 0;  // linearised lower bound
  // √(det(map + own covariance) / det(own)): how much the map's uncertainty widens the gate.
  double inflation = std::numeric_limits<double>::infinity();
  LocalRefinement local;  // the local optimisation behind the upper bound
};

struct BoundEvaluator {
  BoundEvaluator(const DataAssociationOptions& opt, const HypothesisGraph& g, const Estimate& e)
      : options(opt), graph(g), estimate(e) {}

  // The bounds of edge `e`'s hypothesis with matching log-likelihood `ll`.
  Bounds Evaluate(const GraphEdge& e, double ll) const;

  // Covariance of the relative pose X_from⁻¹·X_to composed along the cheapest path of active
  // edges (Dijkstra on the covariance trace); nullopt when none within the search budget.
  std::optional<Eigen::Matrix3d> PathCovariance(int from, int to) const;

  // Upper bound by a local optimisation: the newest `window` nodes around the hypothesis' newer
  // endpoint re-optimised (Gauss-Newton, everything else held) with `extra` active. The χ² change
  // of the edges they touch bounds the change of the optimum from above (the refined estimate is
  // feasible). Returns that change and the refined poses.
  LocalRefinement WindowRefine(int extra) const;

  // The nodes nearest the edge's two ends through active edges (breadth first from both, in
  // turn), at most `max_nodes`, fixed nodes left out: the window of a local solve.
  std::vector<core::SubmapId> LocalWindow(const GraphEdge& e, int max_nodes) const;

  const DataAssociationOptions& options;
  const HypothesisGraph& graph;
  const Estimate& estimate;
};

}  // namespace adit::backend::association
