// The PostgreSQL store (server/store_backend.h): the tables of server/submap_store.h in one
// database of a PostgreSQL server, through libpq (one connection). adit-server --store URI.
// - Durability: the session runs with synchronous_commit=on, so a statement or transaction has
//   its WAL flushed to disk when its result arrives; PutSubmap's kStored (the ack) comes after.
//   (The server's own fsync must be on: PostgreSQL's default.)
// - One server per database: a session advisory lock (pg_advisory_lock(kAdvisoryLockKey),
//   waited for at most 500 ms), released when the store closes, or by PostgreSQL when the
//   connection ends however the process died.
// - Schema: versioned migrations (schema_version) applied in one transaction, after the lock.
// - A lost connection (PostgreSQL restarted) fails the call under way with UNAVAILABLE; the
//   next call connects again and takes the lock again (Reconnect).
// - Errors name the URI without its password (RedactPostgresUri) and PostgreSQL's reason.
// Thread-safety: none (one connection); SubmapStore serialises the calls.
#pragma once

#include <memory>
#include <string>

#include "server/store_backend.h"

struct pg_conn;
struct pg_result;

namespace adit::server {

// `uri` without its password (user:PASSWORD@ and password=... query parameters).
std::string RedactPostgresUri(const std::string& uri);

class PostgresBackend : public StoreBackend {
 public:
  static constexpr int64_t kAdvisoryLockKey = 0x6164697453746f72;  // "aditStor"

  // Connects to `uri` (postgresql:// or postgres://; connect_timeout 10 s unless the URI sets
  // one), takes the lock and creates or upgrades the schema.
  static absl::StatusOr<std::unique_ptr<StoreBackend>> Open(const std::string& uri);
  ~PostgresBackend() override;
  PostgresBackend(const PostgresBackend&) = delete;
  PostgresBackend& operator=(const PostgresBackend&) = delete;

  const std::string& location() const override { return location_; }
  absl::StatusOr<bool> Reconnect() override;
  absl::StatusOr<StoreState> Load() override;
  absl::Status InsertRobot(int32_t id, const std::string& name, double now_unix_s) override;
  absl::Status InsertSubmap(const SubmapRow& row, const std::string* new_robot) override;
  absl::StatusOr<std::optional<StoredBlob>> GetSubmap(int32_t robot, int64_t index) override;
  absl::StatusOr<bool> IsQuarantined(int32_t robot, int64_t index) override;
  absl::Status ForEachSubmap(
      const std::function<absl::Status(int32_t, int64_t, StoredBlob&)>& fn) override;
  absl::Status Quarantine(const std::vector<DamagedSubmap>& damaged, double now_unix_s) override;
  absl::StatusOr<std::vector<DamagedSubmap>> Quarantined() override;
  absl::Status PutConstraints(const std::vector<backend::Constraint>& constraints,
                              std::optional<std::pair<int32_t, int64_t>> decided,
                              double now_unix_s) override;
  absl::StatusOr<std::vector<backend::Constraint>> Constraints() override;
  absl::StatusOr<std::map<int32_t, int64_t>> DecidedNextIndex() override;

 private:
  class Params;
  struct ResultFree {
    void operator()(pg_result* result) const;
  };
  using Result = std::unique_ptr<pg_result, ResultFree>;

  PostgresBackend(std::string location, pg_conn* conn);
  // Session settings and the advisory lock (after every connect).
  absl::Status StartSession();
  absl::Status Migrate();  // in one transaction
  // Runs sql: several statements without params, else one with them; results in binary.
  absl::StatusOr<Result> Query(const std::string& what, const char* sql,
                               const Params* params = nullptr);
  absl::Status Exec(const std::string& what, const char* sql, const Params* params = nullptr);
  // BEGIN, body, COMMIT; ROLLBACK when body fails.
  absl::Status Transaction(const std::function<absl::Status()>& body);
  // `what` failed (result: its result, or null for the connection's error): UNAVAILABLE when
  // the connection is lost (lost_), else INTERNAL, naming the URI and the reason.
  absl::Status Error(const std::string& what, const pg_result* result);

  const std::string location_;
  pg_conn* conn_;
  bool lost_ = false;  // a call failed for the connection: Reconnect opens it again
};

}  // namespace adit::server
