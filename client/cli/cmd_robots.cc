// `adit robots list --server HOST:PORT --token T`: the robots a server knows, with their dense
// ids, how many submaps it holds of each and each one's component (the root robot of the robots
// sharing its map frame) and the robots it is joined with, how many of its submaps the graph
// holds and how many wait for it (`queued`: the graph's backlog, e.g. after a restart behind
// one). Prints one JSON object; `components` counts the distinct components, `queued` sums the
// robots' backlogs, and `joins` lists every robot pair's join (GetGraph's joins: state pending /
// accepted / revised, the number of consistent matches, their spread in metres along each
// robot's trajectory and their structure ratio).
#include <memory>
#include <set>
#include <string>

#include "absl/strings/str_cat.h"
#include "client/cli/cli.h"
#include "client/cli/server_flags.h"
#include "client/map_client.h"

namespace adit::cli {
namespace {

absl::Status RunRobotsList(const ServerFlags& flags) {
  absl::StatusOr<client::ClientOptions> options = ToClientOptions(flags);
  if (!options.ok()) return options.status();
  absl::StatusOr<std::unique_ptr<client::MapClient>> client = client::MapClient::Connect(*options);
  if (!client.ok()) return client.status();
  absl::StatusOr<std::vector<client::RobotInfo>> robots = (*client)->ListRobots();
  if (!robots.ok()) {
    return absl::Status(robots.status().code(), absl::StrCat("ListRobots from ", flags.server, ": ",
                                                             std::string(robots.status().message())));
  }
  nlohmann::json list = nlohmann::json::array();
  int64_t submaps = 0, queued = 0;
  std::set<std::string> components;
  for (const client::RobotInfo& r : *robots) {
    list.push_back({{"robot", r.robot},
                    {"robot_id", r.robot_id},
                    {"submaps", r.submaps},
                    {"in_graph", r.submaps_in_graph},
                    {"queued", r.submaps_queued},
                    {"component", r.component},
                    {"joined_with", r.joined_with}});
    submaps += r.submaps;
    queued += r.submaps_queued;
    components.insert(r.component);
  }
  absl::StatusOr<std::vector<client::JoinInfo>> joins = (*client)->ListJoins();
  if (!joins.ok()) {
    return absl::Status(joins.status().code(), absl::StrCat("GetGraph from ", flags.server, ": ",
                                                            std::string(joins.status().message())));
  }
  nlohmann::json join_list = nlohmann::json::array();
  for (const client::JoinInfo& j : *joins) {
    join_list.push_back({{"robots", {j.robot_a, j.robot_b}},
                         {"components", {j.component_a, j.component_b}},
                         {"state", j.state},
                         {"matches", j.matches},
                         {"spread_m", {j.spread_a_m, j.spread_b_m}},
                         {"structure_ratio", j.structure_ratio}});
  }
  PrintJsonResult({{"robots", list},
                   {"joins", join_list},
                   {"count", robots->size()},
                   {"submaps", submaps},
                   {"queued", queued},
                   {"components", components.size()}});
  return absl::OkStatus();
}

ADIT_CLI_COMMAND([](CLI::App& root) {
  CLI::App* robots = Subcommand(root, "robots", "Robots of a running server");
  CLI::App* cmd = robots->add_subcommand("list", "List the server's robots and their submap counts");
  auto flags = std::make_shared<ServerFlags>();
  AddServerFlags(cmd, flags.get());
  SetRunner(cmd, [flags]() { return RunRobotsList(*flags); });
});

}  // namespace
}  // namespace adit::cli
