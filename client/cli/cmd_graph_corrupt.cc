// `adit graph corrupt IN --outliers N [--mode random|local|group|local-group] [--group-size K]
//  [--local-window W] [--seed S] --out OUT`: appends N false loop closures to a 2-D pose graph
// after Vertigo's recipe (backend/graph_corrupt.h). Reads g2o, TORO or iSAM (plain or .gz), writes
// OUT as g2o and OUT.outliers beside it (a '#' header line, then "FROM TO" per false edge, in edge
// order); prints one JSON line with input, out, outliers_file, outliers, mode, group_size, seed,
// vertices, edges_in, edges_out.
#include <cstdint>
#include <memory>
#include <string>

#include "absl/strings/str_cat.h"
#include "backend/graph_corrupt.h"
#include "client/cli/cli.h"
#include "core/g2o_io.h"
#include "core/line_reader.h"

namespace adit::cli {
namespace {

struct GraphCorruptArgs {
  std::string input;
  std::string output;
  std::string mode = "random";
  int outliers = 100;
  int group_size = 10;
  int local_window = 20;
  uint64_t seed = 1;
};

absl::Status RunGraphCorrupt(const GraphCorruptArgs& args) {
  backend::CorruptOptions options;
  absl::StatusOr<backend::OutlierMode> mode = backend::ParseOutlierMode(args.mode);
  if (!mode.ok()) return mode.status();
  options.mode = *mode;
  options.outliers = args.outliers;
  options.group_size = args.group_size;
  options.local_window = args.local_window;
  options.seed = args.seed;
  absl::StatusOr<core::PoseGraphFile> in = core::ReadPoseGraphFile(args.input);
  if (!in.ok()) return in.status();
  absl::StatusOr<backend::CorruptResult> result = backend::CorruptGraph(*in, options);
  if (!result.ok()) return result.status();
  if (absl::Status s = core::WriteG2oFile(args.output, result->graph); !s.ok()) return s;

  const std::string outliers_file = args.output + ".outliers";
  std::string text = absl::StrCat(
      "# adit graph corrupt: the ", result->false_edges.size(), " false edges appended to ",
      args.output, " (input ", args.input, ", mode ", backend::ToString(options.mode),
      options.mode == backend::OutlierMode::kGroup ||
              options.mode == backend::OutlierMode::kLocalGroup
          ? absl::StrCat(", group size ", args.group_size)
          : std::string(),
      ", seed ", args.seed, "), one per line in edge order: FROM TO (vertex ids)\n");
  for (const backend::FalseEdge& e : result->false_edges) {
    absl::StrAppend(&text, e.from, " ", e.to, "\n");
  }
  if (absl::Status s = core::WriteFileAtomically(outliers_file, text); !s.ok()) return s;

  nlohmann::json j;
  j["input"] = args.input;
  j["out"] = args.output;
  j["outliers_file"] = outliers_file;
  j["outliers"] = result->false_edges.size();
  j["mode"] = backend::ToString(options.mode);
  j["group_size"] = args.group_size;
  j["seed"] = args.seed;
  j["vertices"] = result->vertices;
  j["edges_in"] = in->edges.size();
  j["edges_out"] = result->graph.edges.size();
  PrintJsonResult(j);
  return absl::OkStatus();
}

ADIT_CLI_COMMAND([](CLI::App& root) {
  CLI::App* graph = Subcommand(root, "graph", "pose-graph tools");
  CLI::App* cmd = graph->add_subcommand(
      "corrupt", "append false loop closures to a 2-D pose graph (Vertigo's outlier recipe)");
  auto args = std::make_shared<GraphCorruptArgs>();
  cmd->add_option("input", args->input, "input graph (g2o, TORO or iSAM text, plain or .gz)")
      ->required();
  cmd->add_option("--outliers", args->outliers, "number of false edges to append")->required();
  cmd->add_option("--mode", args->mode,
                  "random (default): any pairs; local: within --local-window vertices; "
                  "group: groups of --group-size mutually consistent edges; local-group: "
                  "such groups within --local-window vertices")
      ->check(CLI::IsMember({"random", "local", "group", "local-group"}));
  cmd->add_option("--group-size", args->group_size, "edges per group in group mode (default 10)");
  cmd->add_option("--local-window", args->local_window,
                  "local mode: the second vertex at most this many after the first (default 20)");
  cmd->add_option("--seed", args->seed, "random seed (default 1)");
  cmd->add_option("--out", args->output,
                  "output graph as g2o (.gz compresses); the false edges go to OUT.outliers")
      ->required();
  SetRunner(cmd, [args]() { return RunGraphCorrupt(*args); });
});

}  // namespace
}  // namespace adit::cli
