// The persistent problem as the data association (data_association.h) sees it: the optimiser
// holding the active constraints, the χ² at its estimate and the lower bound of the active set's
// optimum (their difference is the slack), the variance factor σ̂², and the solve budget of one
// update. Every activation, removal and solve of the search goes through here, so the account
// stays exact.
// Thread-safety: none; owned by one DataAssociation.
#pragma once

#include <chrono>
#include <map>

#include "absl/status/status.h"
#include "backend/data_association/hypothesis_graph.h"

namespace adit::backend::association {

using Clock = std::chrono::steady_clock;
double SecondsSince(Clock::time_point t);

struct Estimate {
  // Exact state of the problem, to put it back after a trial.
  struct Saved {
    std::map<core::SubmapId, core::Pose2> poses;
    double chi2 = 0, chi2_optimum = 0;
    bool dirty = false;
    double scale = 1;
  };

  Estimate(Optimizer* o, const DataAssociationOptions& opt, HypothesisGraph& g,
           AssociationStats& s)
      : optimizer(o), options(opt), graph(g), stats(s) {}

  core::Pose2 Pose(int node) const { return *optimizer->Pose(graph.node_ids[node]); }
  double EdgeResidual(const GraphEdge& e) const {
    return Residual(Pose(e.a), Pose(e.b), e.constraint);
  }
  // The whitened χ² of every active hypothesis (for suspects).
  std::map<core::ConstraintId, double> ActiveResiduals(const Hypotheses& hypotheses) const;

  // Adds the edge's constraint to the problem (or takes it out), keeping χ² exact.
  absl::Status Activate(int edge);
  absl::Status Deactivate(int edge);

  double slack() const { return std::max(0.0, chi2 - chi2_optimum); }
  // ½χ² in the graph's own noise scale: the information matrices of a graph are often off by a
  // common factor (sesync's intel and city10000 end at χ²/redundancy ≈ 0.02, manhattan ≈ 0.6), so
  // χ² is divided by the variance factor σ̂² estimated from the accepted graph after each solve:
  // (χ²_opt + ν₀) / (redundant dof + ν₀), a prior of ν₀ dof at scale 1.
  double Half(double chi2_value) const { return 0.5 * chi2_value / scale; }
  void UpdateScale();

  absl::Status Solve(int max_iterations);
  absl::Status Settle(int max_iterations);
  bool settled() const { return !dirty && slack() <= 1e-9 * std::max(1.0, chi2); }
  // The owner solved the same active set itself, ending at `final_chi2`.
  void NoteSolved(double final_chi2, bool converged);

  Saved Save() const { return Saved{optimizer->Poses(), chi2, chi2_optimum, dirty, scale}; }
  void Restore(const Saved& s);

  // Per-update budget.
  void BeginUpdate(Clock::time_point start) {
    update_start = start;
    update_solves = 0;
  }
  bool BudgetLeft() const {
    return update_solves < options.max_solves_per_update &&
           SecondsSince(update_start) < options.max_seconds_per_update;
  }

  Optimizer* optimizer;
  const DataAssociationOptions& options;
  HypothesisGraph& graph;
  AssociationStats& stats;
  // χ² at the estimate, and the optimum of the active set at the last solve (a lower bound of the
  // current optimum, since only additions happened since): their difference is the slack.
  double chi2 = 0, chi2_optimum = 0;
  // The estimate is not known to be at the optimum of the active set (a decision by a bound, a
  // restore, a constraint that did not fit the estimate): the next Settle solves.
  bool dirty = false;
  double scale = 1.0;  // the variance factor σ̂² (see Half)
  Clock::time_point update_start;
  int update_solves = 0;
};

// −½χ² + Σ ll − reject_cost · #rejected at the current estimate.
double LeafScore(const Estimate& estimate, const Hypotheses& hypotheses);

}  // namespace adit::backend::association
