// The server listens while it restores its store (health NOT_SERVING); until the submaps the
// graph had decided are restored (one batch) every RPC of the adit services is answered
// UNAVAILABLE by this gate, with a message saying so: the restored map becomes visible at once
// when the batch is in, a partial one would mislead readers. A backlog of undecided submaps is
// searched after the gate opens (server/map_server.h).
// Thread-safety: all methods are thread-safe.
#pragma once

#include <atomic>
#include <cstdint>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"

namespace adit::server {

class ServingGate {
 public:
  void set_restoring(int64_t submaps) { restoring_.store(submaps); }
  void Open() { open_.store(true); }
  bool is_open() const { return open_.load(); }

  // OK once open, else UNAVAILABLE naming the restore.
  absl::Status Check() const {
    if (open_.load()) return absl::OkStatus();
    return absl::UnavailableError(absl::StrCat(
        "the server is restoring its store (", restoring_.load(),
        " submaps); retry when the health service reports SERVING"));
  }

 private:
  std::atomic<bool> open_{false};
  std::atomic<int64_t> restoring_{0};
};

}  // namespace adit::server
