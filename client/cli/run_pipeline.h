// The `adit run` pipeline shared by `run` and `demo`: a CARMEN log goes through the robot-side
// front-end (frontend::LocalSlam), every finished submap is streamed to a map server through
// gRPC (an embedded one on loopback when no server is given, so the path is the same as with a
// remote server), and the server's optimised results (map, per-scan trajectory, graph) are
// fetched back and written to the output folder. The map and trajectory are those of the run's
// robot's component (the robots sharing its map frame on a shared server: report.json fields
// `component` and `joined_with`).
// Thread-safety: RunLog is a blocking call; run one at a time per process.
#pragma once

#include <string>

#include <nlohmann/json.hpp>

#include "absl/status/statusor.h"

namespace adit::cli {

struct RunOptions {
  std::string log_path;
  std::string out_dir = "out/run";
  std::string server;        // HOST:PORT; empty = embedded server on 127.0.0.1:0
  std::string token;         // bearer token for a remote server
  std::string tls_ca_file;   // remote server's CA (TLS)
  std::string robot = "robot0";
  std::string config_path;   // front-end JSON configuration; empty = defaults
  std::string server_config_path;  // embedded server's back-end JSON configuration; empty = defaults
  std::string data_dir;      // embedded server's data directory; empty = OUT/server-data
  double patience_s = 120;   // how long to wait for a server that went away
  std::string http_listen;   // embedded server's web page (HOST:PORT on loopback); empty = none
  double http_linger_s = 0;  // keep the embedded server and its page this long after the run
  double map_resolution_m = 0.05;
  bool progress = true;      // progress bar on stderr when it is a terminal
};

// Runs the pipeline; returns the report (also written to OUT/report.json).
absl::StatusOr<nlohmann::json> RunLog(const RunOptions& options);

}  // namespace adit::cli
