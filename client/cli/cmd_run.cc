// adit run LOG [--out DIR] [--server HOST:PORT --token T] [--robot NAME] [--config FILE]
//          [--http-listen HOST:PORT [--http-linger S]]
#include "client/cli/cli.h"
#include "client/cli/run_pipeline.h"

namespace adit::cli {
namespace {

ADIT_CLI_COMMAND([](CLI::App& root) {
  auto options = std::make_shared<RunOptions>();
  CLI::App* cmd = root.add_subcommand(
      "run", "Run the front-end on a CARMEN log, stream its submaps to a map server (an embedded "
             "one on loopback without --server) and write the optimised results to --out");
  cmd->add_option("log", options->log_path, "CARMEN log (.clf/.log, plain or .gz)")->required();
  cmd->add_option("--out", options->out_dir,
                  "output folder: map.png, map.pgm + map.yaml, trajectory.txt, trajectory.tum, "
                  "graph.g2o, report.json")->capture_default_str();
  cmd->add_option("--server", options->server, "HOST:PORT of a running adit-server");
  cmd->add_option("--token", options->token, "bearer token for --server (or ADIT_TOKEN)")
      ->envname("ADIT_TOKEN");
  cmd->add_option("--tls-ca", options->tls_ca_file, "PEM CA certificate of a TLS server");
  cmd->add_option("--robot", options->robot, "robot name on the server")->capture_default_str();
  cmd->add_option("--config", options->config_path, "front-end JSON configuration (config/frontend.json)");
  cmd->add_option("--server-config", options->server_config_path,
                  "back-end JSON configuration of the embedded server (config/server.json)");
  cmd->add_option("--data", options->data_dir,
                  "data directory of the embedded server (default OUT/server-data, fresh each run)");
  cmd->add_option("--patience", options->patience_s,
                  "seconds to keep retrying a server that went away")->capture_default_str();
  cmd->add_option("--http-listen", options->http_listen,
                  "HOST:PORT (loopback, port 0 = any) where the embedded server serves the live "
                  "view to watch the run in a browser (URL printed on stderr)");
  cmd->add_option("--http-linger", options->http_linger_s,
                  "seconds the embedded server and its page stay up after the run")
      ->check(CLI::NonNegativeNumber);
  cmd->add_flag("!--no-progress", options->progress, "no progress bar");
  SetRunner(cmd, [options]() -> absl::Status {
    auto report = RunLog(*options);
    if (!report.ok()) return report.status();
    PrintJsonResult(*report);
    return absl::OkStatus();
  });
});

}  // namespace
}  // namespace adit::cli
