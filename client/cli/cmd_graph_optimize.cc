// `adit graph optimize IN.g2o[.gz] [--out OUT.g2o] [--init chordal|odometry|given]
//  [--robust none|huber|cauchy|lazy|dcs|gnc] [--sparse eigen|suitesparse]`: batch pose-graph optimisation (backend/graph_optimize.h);
// prints one JSON line with vertices, edges, init, initial_chi2, final_chi2, iterations,
// seconds_total (+ seconds_read, seconds_init, seconds_solve). With --robust lazy every
// non-sequential edge is a loop-closure hypothesis of the data-association search
// (backend/data_association/): --out then holds only the accepted edges, and the JSON adds
// loop_closures_accepted, loop_closures_rejected, seconds_search and the search's effort.
#include <string>

#include "backend/graph_optimize.h"
#include "backend/stats_json.h"
#include "client/cli/cli.h"
#include "core/g2o_io.h"

namespace adit::cli {
namespace {

struct GraphOptimizeArgs {
  std::string input;
  std::string output;
  std::string init = "chordal";
  std::string robust = "none";
  std::string format = "auto";
  std::string sparse = "eigen";
  double robust_scale = 1.0;
  int max_iterations = 100;
  double reject_cost = backend::DataAssociationOptions().reject_cost;
  bool backtracking = true;
};

absl::Status RunGraphOptimize(const GraphOptimizeArgs& args) {
  backend::GraphOptimizeOptions options;
  absl::StatusOr<backend::InitMethod> init = backend::ParseInitMethod(args.init);
  if (!init.ok()) return init.status();
  absl::StatusOr<backend::RobustMode> robust = backend::ParseRobustMode(args.robust);
  if (!robust.ok()) return robust.status();
  options.init = *init;
  options.robust = *robust;
  options.robust_scale = args.robust_scale;
  options.solve.max_iterations = args.max_iterations;
  options.association.reject_cost = args.reject_cost;
  options.association.backtracking = args.backtracking;
  options.solve.sparse_library = args.sparse == "suitesparse"
                                     ? backend::SolveOptions::SparseLibrary::kSuiteSparse
                                     : backend::SolveOptions::SparseLibrary::kEigen;
  if (args.format == "g2o") options.format = core::PoseGraphFormat::kG2o;
  else if (args.format == "toro") options.format = core::PoseGraphFormat::kToro;
  else if (args.format == "isam") options.format = core::PoseGraphFormat::kIsam;
  else if (args.format != "auto") {
    return absl::InvalidArgumentError("--format must be auto, g2o, toro or isam");
  }
  absl::StatusOr<backend::GraphOptimizeResult> result =
      backend::OptimizeGraphFile(args.input, options);
  if (!result.ok()) return result.status();
  if (!args.output.empty()) {
    if (absl::Status s = core::WriteG2oFile(args.output, backend::PoseGraphToFile(result->graph));
        !s.ok()) {
      return s;
    }
  }
  nlohmann::json j;
  j["input"] = args.input;
  j["vertices"] = result->vertices;
  j["edges"] = result->edges;
  j["init"] = backend::ToString(result->init);
  j["robust"] = backend::ToString(options.robust);
  j["sparse"] = args.sparse;
  if (result->given_chi2 >= 0) j["given_chi2"] = result->given_chi2;
  j["initial_chi2"] = result->initial_chi2;
  j["final_chi2"] = result->final_chi2;
  j["iterations"] = result->iterations;
  j["converged"] = result->converged;
  j["seconds_read"] = result->seconds_read;
  j["seconds_init"] = result->seconds_init;
  j["seconds_solve"] = result->seconds_solve;
  j["seconds_total"] = result->seconds_total;
  if (options.robust == backend::RobustMode::kLazy) {
    j["search"] = backend::AssociationStatsToJson(result->association);
    j["search"]["reject_cost"] = options.association.reject_cost;
    j["loop_closures_accepted"] = result->loop_closures_accepted;
    j["loop_closures_rejected"] = result->loop_closures_rejected;
    j["seconds_search"] = result->seconds_search;
  }
  if (!args.output.empty()) j["out"] = args.output;
  PrintJsonResult(j);
  return absl::OkStatus();
}

ADIT_CLI_COMMAND([](CLI::App& root) {
  CLI::App* graph = Subcommand(root, "graph", "pose-graph tools");
  CLI::App* cmd = graph->add_subcommand(
      "optimize", "optimise a 2-D pose graph (g2o, TORO or iSAM text, plain or .gz)");
  auto args = std::make_shared<GraphOptimizeArgs>();
  cmd->add_option("input", args->input, "input graph (IN.g2o[.gz])")->required();
  cmd->add_option("--out", args->output, "write the optimised graph as g2o (17 significant digits)");
  cmd->add_option("--init", args->init, "initial guess: chordal (default), odometry, given")
      ->check(CLI::IsMember({"chordal", "odometry", "given"}));
  cmd->add_option("--robust", args->robust,
                  "loss on every edge: none (default), huber, cauchy, lazy; dcs, gnc (TLS) on the "
                  "loop closures")
      ->check(CLI::IsMember({"none", "huber", "cauchy", "lazy", "dcs", "gnc"}));
  cmd->add_option("--robust-scale", args->robust_scale,
                  "robust loss scale in standard deviations (default 1)");
  cmd->add_option("--reject-cost", args->reject_cost,
                  "lazy: -log prior of rejecting a loop closure (default 25, in units of half the variance-scaled chi2)")
      ->check(CLI::PositiveNumber);
  cmd->add_flag("!--no-backtracking", args->backtracking, "lazy: greedy decisions only");
  cmd->add_option("--max-iterations", args->max_iterations, "solver iteration limit (default 100)");
  cmd->add_option("--format", args->format, "input format: auto (default), g2o, toro, isam")
      ->check(CLI::IsMember({"auto", "g2o", "toro", "isam"}));
  cmd->add_option("--sparse", args->sparse,
                  "sparse Cholesky: eigen (default, faster here) or suitesparse (CHOLMOD)")
      ->check(CLI::IsMember({"eigen", "suitesparse"}));
  SetRunner(cmd, [args]() { return RunGraphOptimize(*args); });
});

}  // namespace
}  // namespace adit::cli
