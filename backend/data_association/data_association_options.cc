// DataAssociationOptions' table (keys, units, ranges, explanations) and Validate().
// Thread-safety: the table is a function-local static, immutable once built.
#include "backend/data_association/data_association.h"
#include "core/options_table.h"

namespace adit::backend {

const core::OptionTable<DataAssociationOptions>& DataAssociationOptionsTable() {
  using O = DataAssociationOptions;
  using L = SolveOptions::SparseLibrary;
  using core::Above, core::AtLeast, core::Number, core::Value;
  static const core::OptionTable<O> table = {
      Number("reject_cost", &O::reject_cost, "", Above(0),
             "−log prior of rejecting a hypothesis (log-likelihood units)"),
      Number("prune_factor", &O::prune_factor, "", AtLeast(0),
             "reject without a solve when the lower bound exceeds reject_cost by this factor"),
      Number("solve_max_iterations", &O::solve_max_iterations, "", AtLeast(0),
             "iterations of each bounded re-optimisation of the search"),
      Number("solve_function_tolerance", &O::solve_function_tolerance, "", AtLeast(0),
             "function tolerance of those re-optimisations"),
      Number("max_expansions_per_update", &O::max_expansions_per_update, "", AtLeast(0),
             "frontier expansions per update (bounds backtracking only)"),
      Number("max_solves_per_update", &O::max_solves_per_update, "", AtLeast(0),
             "re-optimisations per update"),
      Number("max_seconds_per_update", &O::max_seconds_per_update, "s", AtLeast(0),
             "wall time per update"),
      Value("backtracking", &O::backtracking, "revisit earlier decisions when a conflict appears"),
      Number("suspects_per_conflict", &O::suspects_per_conflict, "", AtLeast(0),
             "accepted hypotheses suspected per conflict"),
      Number("suspect_min_rise", &O::suspect_min_rise, "", AtLeast(0),
             "least whitened χ² rise that makes one a suspect"),
      Value("require_support", &O::require_support,
            "a hypothesis the map cannot check waits for a consistent partner"),
      Number("verified_inflation", &O::verified_inflation, "", AtLeast(0),
             "the map checks a hypothesis when its gate volume grows at most this much"),
      Number("partner_window", &O::partner_window, "", AtLeast(0),
             "a partner's ends lie within this many nodes"),
      Number("partner_chi2", &O::partner_chi2, "", AtLeast(0),
             "the cycle with a partner closes below this χ² (3 dof)"),
      Value("estimate_scale", &O::estimate_scale,
            "χ² divided by the variance factor of the accepted graph"),
      Number("scale_prior_dof", &O::scale_prior_dof, "", AtLeast(0),
             "degrees of freedom of that factor's prior at 1"),
      Value("judge_clusters", &O::judge_clusters,
            "at a batch's end, clusters of accepted hypotheses are judged as a whole"),
      Number("cluster_p", &O::cluster_p, "", core::ClosedOpen(0.5, 1.0),
             "the group gate's χ² probability for the members after the first"),
      Number("cluster_screen", &O::cluster_screen, "", AtLeast(0),
             "a cluster is tested when its own χ²/σ̂² reaches this × 3 per member"),
      Number("cluster_max_tests", &O::cluster_max_tests, "", AtLeast(0),
             "leave-one-cluster-out solves per group judgement"),
      Value("revise_joins", &O::revise_joins,
            "a join contradicted on several members is judged as a whole and may split"),
      Number("join_gate_chi2", &O::join_gate_chi2, "", Above(0),
             "a join member's whitened χ² past this contradicts the join (3 dof)"),
      Number("join_min_violations", &O::join_min_violations, "", AtLeast(1),
             "members past that gate that make a join contradicted"),
      Number("rejoin_min_matches", &O::rejoin_min_matches, "", AtLeast(1),
             "rejected inter-robot matches that must fit together to re-join elsewhere"),
      Number("path_search_max_nodes", &O::path_search_max_nodes, "", AtLeast(0),
             "the lower bound's path search gives up after this many nodes"),
      core::Enum("sparse_library", &O::sparse_library,
                 {{"eigen", L::kEigen}, {"suite_sparse", L::kSuiteSparse}},
                 "sparse linear algebra of the solves"),
  };
  return table;
}

absl::Status DataAssociationOptions::Validate() const {
  return core::ValidateOptions(*this, DataAssociationOptionsTable());
}

}  // namespace adit::backend
