// Durable storage of the server: the robots (name -> dense id), every accepted submap (the
// serialized adit.v1.Submap bytes, primary key (robot, index), with a global arrival sequence
// for replay) and the back-end's constraints, in one of two databases (server/store_backend.h):
// - SQLite (the default): an embedded file `DIR/adit.sqlite3` (Open(DIR); server/sqlite_store.h),
//   journal mode WAL with synchronous=FULL;
// - PostgreSQL: a database on a PostgreSQL server (OpenPostgres(URI); server/pg_store.h), each
//   write one transaction with synchronous_commit=on.
// Either way, when PutSubmap returns kStored the submap's transaction is committed and durable,
// so a SIGKILL of the server (or of PostgreSQL) or a power loss right after cannot lose it.
// Schema (version 3, the same tables in both; BLOB is BYTEA, REAL DOUBLE PRECISION in
// PostgreSQL):
//   schema_version(version INTEGER)
//   robots(id INTEGER PRIMARY KEY, name TEXT UNIQUE NOT NULL, created_unix_s REAL)
//   submaps(robot INTEGER, idx INTEGER, seq INTEGER UNIQUE, bytes BLOB, received_unix_s REAL,
//           PRIMARY KEY(robot, idx), crc32 INTEGER)   -- crc32 of bytes since version 3
// Every read of a submap's bytes (GetSubmapBytes, ForEachSubmap, the duplicate check) checks
// its CRC-32: a mismatch is DataLoss naming the store and the submap (rows of older versions,
// crc32 NULL, are read unchecked). An empty (0-byte) SQLite file is refused, not opened as an
// empty store.
//   constraints(id INTEGER PRIMARY KEY, from_robot, from_idx, to_robot, to_idx, type, status,
//               x_m, y_m, theta_rad, information BLOB (9 doubles, row-major), updated_unix_s,
//               level, log_likelihood, accept_cost)          -- the last three since version 2
//   decided(robot INTEGER PRIMARY KEY, next_index)          -- since version 2
//   quarantine(robot, idx, seq, bytes, received_unix_s, crc32, reason, quarantined_unix_s,
//              PRIMARY KEY(robot, idx))   -- damaged submaps moved aside by `adit-server
//              --salvage` (Quarantine)
// A quarantined submap keeps its index: the robot's next index and the density of its indices
// count the quarantine's rows too, and a resend of that index is refused (FailedPrecondition).
// A version-1 or -2 store is upgraded in place when opened, in one transaction (version 1's
// submaps count as undecided, so they are searched once more and their decisions recorded).
// One server per store: the SQLite directory is locked (flock), the PostgreSQL database by a
// session advisory lock; both are released when the process dies. A lost PostgreSQL
// connection is opened again (and the lock taken again) at the next call; if the database
// then differs from the caches (another writer meanwhile, or a commit whose answer was lost)
// every later write is refused until a restart restores from the store.
// Thread-safety: all methods are thread-safe (one connection behind a mutex); PutSubmap is
// atomic, so the duplicate/next-index decision and the write cannot interleave. The caches and
// the backend are guarded by mutex_ (checked by clang's -Wthread-safety); Init runs in Open,
// before the store is shared.
#pragma once

#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "backend/types/map_snapshot.h"
#include "server/store_backend.h"

namespace adit::server {

struct StoredRobot {
  int32_t id = -1;
  std::string name;
  int64_t submaps = 0;  // == the next submap index of this robot
};

enum class PutOutcome {
  kStored,      // new, committed durably
  kDuplicate,   // (robot, index) already stored with the same bytes; nothing written
  kConflict,    // (robot, index) already stored with different bytes; nothing written
  kOutOfOrder,  // index != the robot's next index; nothing written
};

struct PutResult {
  PutOutcome outcome = PutOutcome::kStored;
  int64_t next_index = 0;  // the robot's next index after the call
};

class SubmapStore {
 public:
  static constexpr int kSchemaVersion = 3;
  static constexpr const char* kFileName = "adit.sqlite3";  // the SQLite store's file in DIR

  // The SQLite store in `data_dir`: opens (creating DIR and the database if missing) and checks
  // the database. A file that is not a database, corrupt, or from a newer schema is an error
  // naming the file. The directory is locked (DIR/adit.lock, flock) while the store is open: a
  // second server on the same directory is refused.
  static absl::StatusOr<std::unique_ptr<SubmapStore>> Open(const std::string& data_dir);
  // The PostgreSQL store at `uri` (postgresql://USER[:PASSWORD]@HOST[:PORT]/DATABASE?..., or a
  // host=/path for a Unix socket): connects, takes the database's advisory lock (a second
  // server on the same database is refused), creates or upgrades the schema. Errors name the
  // URI without its password and the reason.
  static absl::StatusOr<std::unique_ptr<SubmapStore>> OpenPostgres(const std::string& uri);
  // The PostgreSQL store when `store_uri` is given, else the SQLite one in `data_dir`.
  static absl::StatusOr<std::unique_ptr<SubmapStore>> Open(const std::string& data_dir,
                                                           const std::string& store_uri);
  ~SubmapStore();
  SubmapStore(const SubmapStore&) = delete;
  SubmapStore& operator=(const SubmapStore&) = delete;

  // The database file, or the PostgreSQL URI without its password.
  const std::string& path() const { return location_; }

  // The dense id of robot `name` (0, 1, 2, ... in order of creation), creating it (committed)
  // when new. The name is not validated here (the caller does, at the edge).
  absl::StatusOr<int32_t> GetOrCreateRobot(const std::string& name) ABSL_LOCKS_EXCLUDED(mutex_);
  std::optional<int32_t> FindRobot(const std::string& name) const ABSL_LOCKS_EXCLUDED(mutex_);
  std::optional<std::string> RobotName(int32_t id) const ABSL_LOCKS_EXCLUDED(mutex_);
  std::vector<StoredRobot> Robots() const ABSL_LOCKS_EXCLUDED(mutex_);  // by id
  // 0 for an unknown robot.
  int64_t NextIndex(int32_t robot) const ABSL_LOCKS_EXCLUDED(mutex_);
  int64_t submap_count() const ABSL_LOCKS_EXCLUDED(mutex_);

  // Stores submap (robot, index) if index is the robot's next index; see PutOutcome.
  absl::StatusOr<PutResult> PutSubmap(int32_t robot, int64_t index, const std::string& bytes)
      ABSL_LOCKS_EXCLUDED(mutex_);
  // Submap 0 of robot `name`, creating the robot in the same transaction when new (a refused
  // write leaves no robot behind); for a known robot the same as PutSubmap(id, 0, bytes).
  absl::StatusOr<std::pair<int32_t, PutResult>> PutFirstSubmap(const std::string& name,
                                                               const std::string& bytes)
      ABSL_LOCKS_EXCLUDED(mutex_);

  // The stored bytes of (robot, index), or NotFound.
  absl::StatusOr<std::string> GetSubmapBytes(int32_t robot, int64_t index) const
      ABSL_LOCKS_EXCLUDED(mutex_);

  // Calls fn for every stored submap in arrival order; stops at the first error. A checksum
  // mismatch is that error, unless `damaged` is given: then the row is appended there, skipped,
  // and the others are read on.
  absl::Status ForEachSubmap(
      const std::function<absl::Status(int32_t robot, int64_t index, const std::string& bytes)>&
          fn,
      std::vector<DamagedSubmap>* damaged = nullptr) const ABSL_LOCKS_EXCLUDED(mutex_);

  // Moves the rows of `damaged` from submaps to the quarantine table with their reasons (one
  // transaction; nothing is deleted). They no longer count in submap_count() or ForEachSubmap.
  absl::Status Quarantine(const std::vector<DamagedSubmap>& damaged) ABSL_LOCKS_EXCLUDED(mutex_);
  // What the quarantine table holds, by (robot, index).
  absl::StatusOr<std::vector<DamagedSubmap>> Quarantined() const ABSL_LOCKS_EXCLUDED(mutex_);

  // Inserts or replaces the given constraints and, when `decided` = (robot, next_index) is
  // given, records that the graph has decided that robot's submaps below next_index (one
  // transaction: a decision and its constraints are durable together).
  absl::Status PutConstraints(const std::vector<backend::Constraint>& constraints,
                              std::optional<std::pair<int32_t, int64_t>> decided = std::nullopt)
      ABSL_LOCKS_EXCLUDED(mutex_);
  // Per robot, how many of its submaps the graph had decided (their constraints are stored);
  // empty when the store cannot be read.
  std::map<int32_t, int64_t> DecidedNextIndex() const ABSL_LOCKS_EXCLUDED(mutex_);
  absl::StatusOr<std::vector<backend::Constraint>> Constraints() const ABSL_LOCKS_EXCLUDED(mutex_);

 private:
  // The in-memory copy of the robots table and the per-robot counts.
  struct Caches {
    std::map<std::string, int32_t> robot_ids;
    std::vector<std::string> robot_names;
    std::vector<int64_t> next_index;
    int64_t next_seq = 0;
    int64_t submap_count = 0;
    bool operator==(const Caches&) const = default;
  };

  explicit SubmapStore(std::unique_ptr<StoreBackend> backend);
  static absl::StatusOr<std::unique_ptr<SubmapStore>> FromBackend(
      absl::StatusOr<std::unique_ptr<StoreBackend>> backend);
  // The caches of a backend's state, checking that ids and indices are dense.
  absl::StatusOr<Caches> CachesOf(const StoreState& state) const;
  // Before every use of the backend: a lost connection opened again, and the caches checked
  // against the database then (a difference refuses every later call: failed_).
  absl::Status Ready() const ABSL_EXCLUSIVE_LOCKS_REQUIRED(mutex_);
  absl::StatusOr<PutResult> PutSubmapLocked(int32_t robot, int64_t index,
                                            const std::string& bytes)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mutex_);
  absl::Status CheckBlob(int32_t robot, int64_t index, const StoredBlob& blob) const;

  const std::string location_;
  mutable absl::Mutex mutex_;  // the backend (one connection) and the caches
  std::unique_ptr<StoreBackend> backend_ ABSL_GUARDED_BY(mutex_);
  Caches caches_ ABSL_GUARDED_BY(mutex_);
  mutable absl::Status failed_ ABSL_GUARDED_BY(mutex_);  // sticky: see Ready()
};

}  // namespace adit::server
