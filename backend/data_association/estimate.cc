#include "backend/data_association/estimate.h"

#include <algorithm>
#include <set>

namespace adit::backend::association {

double SecondsSince(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

std::map<core::ConstraintId, double> Estimate::ActiveResiduals(const Hypotheses& hypotheses) const {
  std::map<core::ConstraintId, double> out;
  for (const auto& [id, r] : hypotheses.records) {
    if (r.constraint.status != ConstraintStatus::kActive) continue;
    out[id] = EdgeResidual(graph.edge(id));
  }
  return out;
}

absl::Status Estimate::Activate(int edge) {
  GraphEdge& e = graph.edges[edge];
  if (e.active) return absl::OkStatus();
  Constraint c = e.constraint;
  c.status = ConstraintStatus::kActive;
  if (absl::Status s = optimizer->AddConstraint(c); !s.ok()) return s;
  e.active = true;
  ++graph.active_edges;
  const double r = EdgeResidual(e);
  chi2 += r;
  if (r > 1e-12) dirty = true;
  return absl::OkStatus();
}

absl::Status Estimate::Deactivate(int edge) {
  GraphEdge& e = graph.edges[edge];
  if (!e.active) return absl::OkStatus();
  const double r = EdgeResidual(e);
  chi2 -= r;
  if (r > 1e-12) dirty = true;  // the optimum moved
  if (absl::Status s = optimizer->RemoveConstraint(e.constraint.id); !s.ok()) return s;
  e.active = false;
  --graph.active_edges;
  return absl::OkStatus();
}

void Estimate::UpdateScale() {
  std::set<int32_t> robots;
  for (const core::SubmapId& id : graph.node_ids) robots.insert(id.robot);
  const double redundant =
      3.0 * std::max<int64_t>(0, graph.active_edges - (static_cast<int64_t>(graph.node_ids.size()) -
                                                        static_cast<int64_t>(robots.size())));
  const double prior = options.scale_prior_dof;
  scale = std::clamp((chi2_optimum + prior) / (redundant + prior), 1e-4, 1e4);
  stats.variance_factor = scale;
}

absl::Status Estimate::Solve(int max_iterations) {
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

absl::Status Estimate::Settle(int max_iterations) {
  if (!dirty && slack() <= 1e-9 * std::max(1.0, chi2)) return absl::OkStatus();
  return Solve(max_iterations);
}

void Estimate::NoteSolved(double final_chi2, bool converged) {
  chi2 = chi2_optimum = final_chi2;
  dirty = !converged;
  if (options.estimate_scale) UpdateScale();
}

void Estimate::Restore(const Saved& s) {
  for (const auto& [id, pose] : s.poses) optimizer->SetPose(id, pose);
  chi2 = s.chi2;
  chi2_optimum = s.chi2_optimum;
  dirty = s.dirty;
  scale = s.scale;
}

double LeafScore(const Estimate& estimate, const Hypotheses& hypotheses) {
  return -estimate.Half(estimate.chi2) + hypotheses.ll_sum -
         estimate.options.reject_cost * static_cast<double>(hypotheses.rejected_levels);
}

}  // namespace adit::backend::association
