// Flags shared by the `adit` commands that talk to a map server (map get, trajectory get, graph
// get, robots list): --server HOST:PORT, --token T (default: the ADIT_TOKEN environment
// variable), --tls-ca FILE, --timeout S.
// Thread-safety: plain functions, used from the CLI's main thread.
#pragma once

#include <cstdlib>
#include <string>

#include <CLI/CLI.hpp>

#include "absl/status/statusor.h"
#include "client/map_client.h"

namespace adit::cli {

struct ServerFlags {
  std::string server;
  std::string token;
  std::string tls_ca;
  double timeout_s = 30;
};

// `server_required` false: a command that can also run without a server (`adit plan --map`).
inline void AddServerFlags(CLI::App* cmd, ServerFlags* flags, bool server_required = true) {
  cmd->add_option("--server", flags->server, "map server address HOST:PORT")
      ->required(server_required);
  cmd->add_option("--token", flags->token,
                  "bearer token (default: the ADIT_TOKEN environment variable)");
  cmd->add_option("--tls-ca", flags->tls_ca,
                  "PEM file of the CA that signed the server's certificate (enables TLS)");
  cmd->add_option("--timeout", flags->timeout_s, "deadline of each call, seconds")
      ->capture_default_str();
}

inline absl::StatusOr<client::ClientOptions> ToClientOptions(const ServerFlags& flags) {
  client::ClientOptions options;
  options.server = flags.server;
  options.token = flags.token;
  if (options.token.empty()) {
    if (const char* env = std::getenv("ADIT_TOKEN"); env != nullptr) options.token = env;
  }
  options.tls_root_cert_file = flags.tls_ca;
  options.rpc_timeout_s = flags.timeout_s;
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  return options;
}

}  // namespace adit::cli
