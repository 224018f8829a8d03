// A client of the standard gRPC health service (grpc.health.v1.Health/Check) for
// `adit-server --health-check HOST:PORT` (Docker HEALTHCHECK) and tests. Uses the generic stub
// with the two tiny messages encoded by hand, so no health.proto is needed.
// Thread-safety: a pure function.
#pragma once

#include <string>

#include "absl/status/status.h"

namespace adit::server {

struct HealthProbeOptions {
  std::string address;        // HOST:PORT
  std::string tls_ca_file;    // PEM root certificate(s): use TLS; empty = plaintext
  std::string tls_target_name;  // with TLS: the name to check the certificate against
  double timeout_s = 3.0;
  std::string service;        // "" = the whole server
};

// OK when the server answers SERVING; Unavailable (or the call's error) otherwise.
absl::Status ProbeHealth(const HealthProbeOptions& options);

}  // namespace adit::server
