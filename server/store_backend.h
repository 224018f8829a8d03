// The database under a SubmapStore (server/submap_store.h): one interface, two implementations,
// SqliteBackend (server/sqlite_store.h: an embedded file, the default) and PostgresBackend
// (server/pg_store.h: a PostgreSQL server). SubmapStore keeps the caches and makes every
// decision (duplicate, conflict, order, checksums, density); a backend only runs statements.
// Every writing method is one transaction, committed (and durable: fsynced by SQLite, or by
// PostgreSQL's WAL flush at COMMIT) before it returns OK; on an error nothing of it is kept.
// Both hold the same schema (SubmapStore::kSchemaVersion), created and upgraded when opened by
// versioned migrations applied in one transaction, and both lock the store while it is open
// (one adit-server per store).
// Thread-safety: none; SubmapStore calls a backend under its own mutex only.
#pragma once

#include <cstdint>
#include <functional>
#include <map>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "backend/types/map_snapshot.h"

namespace adit::server {

// A stored submap that cannot be read back (checksum, parse or validation), with why.
struct DamagedSubmap {
  int32_t robot = -1;
  int64_t index = 0;
  std::string reason;
};

// A submap's stored bytes and their CRC-32 (nullopt for rows written before checksums).
struct StoredBlob {
  std::string bytes;
  std::optional<int64_t> crc32;
};

// A submap row to insert.
struct SubmapRow {
  int32_t robot = -1;
  int64_t index = 0;
  int64_t seq = 0;  // the global arrival sequence
  const std::string* bytes = nullptr;
  int64_t crc32 = 0;
  double received_unix_s = 0;
};

// What a store holds, as SubmapStore's caches need it (read when opened).
struct StoreState {
  std::vector<std::pair<int64_t, std::string>> robots;  // (id, name) by id
  struct Indices {
    int64_t robot = 0, rows = 0, max_index = -1;  // over submaps and quarantine together
  };
  std::vector<Indices> indices;
  int64_t submaps = 0;   // rows of the submaps table
  int64_t next_seq = 0;  // 1 + the largest seq of submaps and quarantine, 0 when empty
};

class StoreBackend {
 public:
  virtual ~StoreBackend() = default;
  // The database file, or the PostgreSQL URI without its password: error messages name it.
  virtual const std::string& location() const = 0;
  // Checks the connection before an operation: true when it had been lost and was opened
  // again (SubmapStore then compares Load() with its caches); an error when it cannot be.
  virtual absl::StatusOr<bool> Reconnect() = 0;
  virtual absl::StatusOr<StoreState> Load() = 0;
  virtual absl::Status InsertRobot(int32_t id, const std::string& name, double now_unix_s) = 0;
  // The submap, after robot (row.robot, *new_robot) when new_robot is given, in one transaction.
  virtual absl::Status InsertSubmap(const SubmapRow& row, const std::string* new_robot) = 0;
  // nullopt when (robot, index) is not in the submaps table.
  virtual absl::StatusOr<std::optional<StoredBlob>> GetSubmap(int32_t robot, int64_t index) = 0;
  virtual absl::StatusOr<bool> IsQuarantined(int32_t robot, int64_t index) = 0;
  // Every row of the submaps table in arrival (seq) order, streamed; stops at fn's first error.
  virtual absl::Status ForEachSubmap(
      const std::function<absl::Status(int32_t robot, int64_t index, StoredBlob& blob)>& fn) = 0;
  // Moves the rows to the quarantine table with their reasons; an error if one is missing.
  virtual absl::Status Quarantine(const std::vector<DamagedSubmap>& damaged,
                                  double now_unix_s) = 0;
  virtual absl::StatusOr<std::vector<DamagedSubmap>> Quarantined() = 0;  // by (robot, index)
  virtual absl::Status PutConstraints(const std::vector<backend::Constraint>& constraints,
                                      std::optional<std::pair<int32_t, int64_t>> decided,
                                      double now_unix_s) = 0;
  virtual absl::StatusOr<std::vector<backend::Constraint>> Constraints() = 0;  // by id
  virtual absl::StatusOr<std::map<int32_t, int64_t>> DecidedNextIndex() = 0;
};

// Helpers both backends share (server/submap_store.cc).
int64_t Crc32(const std::string& bytes);
// A constraint's information matrix as stored: 9 doubles, row-major, native byte order.
std::string EncodeInformation(const backend::Constraint& c);
// The inverse; DataLoss naming `location` and the constraint for a blob of the wrong size.
absl::Status DecodeInformation(const std::string& blob, const std::string& location,
                               backend::Constraint* c);
// migrations[v] takes a store from schema version v to v + 1 (0: an empty database) and sets
// schema_version. The ones to apply to a store at `version`, in order; FailedPrecondition
// naming `location` for a version newer than migrations.size().
absl::StatusOr<std::vector<const char*>> PendingMigrations(
    int64_t version, const std::vector<const char*>& migrations, const std::string& location);

}  // namespace adit::server
