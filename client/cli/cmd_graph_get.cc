// `adit graph get --server HOST:PORT --token T --out GRAPH.g2o[.gz]`: writes the server's
// current pose graph as g2o: one VERTEX_SE2 per submap node (map_from_submap) with dense ids in
// (robot name, submap index) order, one EDGE_SE2 per active constraint with its information
// upper triangle, 17 significant digits. The JSON line gives each robot's first vertex id and
// component (vertices of different components are in unrelated map frames).
#include <map>
#include <memory>
#include <string>

#include "absl/strings/str_cat.h"
#include "client/cli/cli.h"
#include "client/cli/server_flags.h"
#include "client/map_client.h"
#include "core/g2o_io.h"

namespace adit::cli {
namespace {

struct GraphGetFlags {
  ServerFlags server;
  std::string out;
};

absl::Status RunGraphGet(const GraphGetFlags& flags) {
  absl::StatusOr<client::ClientOptions> options = ToClientOptions(flags.server);
  if (!options.ok()) return options.status();
  absl::StatusOr<std::unique_ptr<client::MapClient>> client = client::MapClient::Connect(*options);
  if (!client.ok()) return client.status();
  absl::StatusOr<client::GraphResult> graph = (*client)->GetGraph();
  if (!graph.ok()) {
    return absl::Status(graph.status().code(), absl::StrCat("GetGraph from ", flags.server.server,
                                                            ": ", std::string(graph.status().message())));
  }
  std::vector<std::pair<std::string, int64_t>> first_vertex;
  absl::StatusOr<core::PoseGraphFile> file = client::ToPoseGraphFile(*graph, &first_vertex);
  if (!file.ok()) return absl::DataLossError(std::string(file.status().message()));
  if (absl::Status s = core::WriteG2oFile(flags.out, *file); !s.ok()) return s;

  std::map<std::string, int64_t> nodes_per_robot;
  std::map<std::string, std::string> component_of_robot;
  for (const client::GraphNode& node : graph->nodes) {
    ++nodes_per_robot[node.robot];
    component_of_robot[node.robot] = node.component;
  }
  std::map<std::string, int64_t> constraints_by_status;
  for (const client::GraphConstraint& c : graph->constraints) {
    ++constraints_by_status[client::ToString(c.status)];
  }
  nlohmann::json robots = nlohmann::json::array();
  for (const auto& [robot, first] : first_vertex) {
    robots.push_back({{"robot", robot},
                      {"first_vertex", first},
                      {"nodes", nodes_per_robot[robot]},
                      {"component", component_of_robot[robot]}});
  }
  nlohmann::json out;
  out["out"] = flags.out;
  out["vertices"] = file->vertices.size();
  out["edges"] = file->edges.size();
  out["version"] = graph->version;
  out["constraints"] = constraints_by_status;
  out["final_chi2"] = graph->final_chi2;
  out["robots"] = robots;
  PrintJsonResult(out);
  return absl::OkStatus();
}

ADIT_CLI_COMMAND([](CLI::App& root) {
  CLI::App* graph = Subcommand(root, "graph", "Pose graphs: optimise, corrupt, fetch");
  CLI::App* cmd = graph->add_subcommand(
      "get", "Write the server's current pose graph as g2o (active constraints only)");
  auto flags = std::make_shared<GraphGetFlags>();
  AddServerFlags(cmd, &flags->server);
  cmd->add_option("--out", flags->out, "output g2o file (.gz = gzip)")->required();
  SetRunner(cmd, [flags]() { return RunGraphGet(*flags); });
});

}  // namespace
}  // namespace adit::cli
