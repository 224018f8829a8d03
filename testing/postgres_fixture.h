// A real PostgreSQL server for tests (the PostgreSQL store, server/pg_store.h): Debian's
// postgresql binaries (initdb, pg_ctl; PATH or /usr/lib/postgresql/N/bin) run a cluster in a
// fresh temporary directory, listening on a Unix socket in that directory only
// (listen_addresses=''), trust authentication, fsync on. initdb refuses to run as root: as
// root the commands run as the `postgres` system user (runuser), the directory theirs.
// SharedPostgres() starts one server per test binary at its first call (pg_ctl start -w: it
// waits, with a deadline, until the server accepts connections) and a gtest Environment stops
// it after the last test; each test takes a database of its own (CreateDatabase).
// When the binaries are missing the start is an error naming the package, so that tests
// fail, never skip.
// A cluster whose owning process died without its teardown (a test killed by a timeout) is
// stopped and removed by the next Start (its directory's owner.pid names a PID that is gone).
// The benchmarks start a PostgresServer of their own (bench/server_upload_bench --postgres).
// Thread-safety: none; one thread uses it.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace adit::bench {

class PostgresServer {
 public:
  static absl::StatusOr<std::unique_ptr<PostgresServer>> Start();
  ~PostgresServer();  // stops the server (immediate) and removes the directory
  PostgresServer(const PostgresServer&) = delete;
  PostgresServer& operator=(const PostgresServer&) = delete;

  // A new empty database (adit_test_N); its URI.
  absl::StatusOr<std::string> CreateDatabase();
  // postgresql:///DATABASE?host=DIR&port=...&user=adit
  std::string Uri(const std::string& database) const;
  // Runs sql (one or more statements) on `database` through a connection of its own.
  absl::Status Exec(const std::string& database, const std::string& sql) const;
  // pg_ctl stop -m MODE ("immediate": as a crash, no checkpoint), then Restart() starts it
  // again on the same directory (crash recovery replays the WAL).
  absl::Status Stop(const std::string& mode);
  absl::Status Restart();
  const std::string& directory() const { return dir_; }

 private:
  PostgresServer(std::string bin_dir, std::string dir);
  // Runs bin_dir/program args (as the postgres user when root); the error quotes its output.
  absl::Status Run(const std::string& program, const std::vector<std::string>& args) const;

  const std::string bin_dir_;
  const std::string dir_;  // the socket's directory; the cluster in dir_/data
  bool running_ = false;
  int databases_ = 0;
};

// The server of this test binary, started at the first call; the same error at every call
// when it cannot start.
absl::StatusOr<PostgresServer*> SharedPostgres();

}  // namespace adit::bench
