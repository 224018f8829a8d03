// Durable storage of the server: an embedded SQLite database `DIR/adit.sqlite3` holding the
// robots (name -> dense id), every accepted submap (the serialized adit.v1.Submap bytes, primary
// key (robot, index), with a global arrival sequence for replay) and the back-end's constraints.
// Journal mode WAL with synchronous=FULL: when PutSubmap returns kStored the submap's
// transaction is committed and fsynced, so a SIGKILL or power loss right after cannot lose it.
// Schema (version 3):
//   schema_version(version INTEGER)
//   robots(id INTEGER PRIMARY KEY, name TEXT UNIQUE NOT NULL, created_unix_s REAL)
//   submaps(robot INTEGER, idx INTEGER, seq INTEGER UNIQUE, bytes BLOB, received_unix_s REAL,
//           PRIMARY KEY(robot, idx), crc32 INTEGER)   -- crc32 of bytes since version 3
// Every read of a submap's bytes (GetSubmapBytes, ForEachSubmap, the duplicate check) checks
// its CRC-32: a mismatch is DataLoss naming the file and the submap (rows of older versions,
// crc32 NULL, are read unchecked). An empty (0-byte) database file is refused, not opened as
// an empty store.
//   constraints(id INTEGER PRIMARY KEY, from_robot, from_idx, to_robot, to_idx, type, status,
//               x_m, y_m, theta_rad, information BLOB (9 doubles, row-major), updated_unix_s,
//               level, log_likelihood, accept_cost)          -- the last three since version 2
//   decided(robot INTEGER PRIMARY KEY, next_index)          -- since version 2
//   quarantine(robot, idx, seq, bytes, received_unix_s, crc32, reason, quarantined_unix_s,
//              PRIMARY KEY(robot, idx))   -- damaged submaps moved aside by `adit-server
//              --salvage` (Quarantine); created when missing, in any version
// A quarantined submap keeps its index: the robot's next index and the density of its indices
// count the quarantine's rows too, and a resend of that index is refused (FailedPrecondition).
// A version-1 or -2 store is upgraded in place when opened (version 1's submaps count as
// undecided, so they are searched once more and their decisions recorded).
// Thread-safety: all methods are thread-safe (one connection behind a mutex); PutSubmap is
// atomic, so the duplicate/next-index decision and the write cannot interleave. The caches are
// guarded by mutex_ and the helpers that use the connection require it (checked by clang's
// -Wthread-safety); Init runs in Open, before the store is shared.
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

struct sqlite3;

namespace adit::server {

struct StoredRobot {
  int32_t id = -1;
  std::string name;
  int64_t submaps = 0;  // == the next submap index of this robot
};

// A stored submap that cannot be read back (checksum, parse or validation), with why.
struct DamagedSubmap {
  int32_t robot = -1;
  int64_t index = 0;
  std::string reason;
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
  static constexpr const char* kFileName = "adit.sqlite3";

  // Opens (creating DIR and the database if missing) and checks the database. A file that is
  // not a database, corrupt, or from a newer schema is an error naming the file. The directory
  // is locked (DIR/adit.lock, flock) while the store is open: a second server on the same
  // directory is refused; the kernel releases the lock when the process dies.
  static absl::StatusOr<std::unique_ptr<SubmapStore>> Open(const std::string& data_dir);
  ~SubmapStore();
  SubmapStore(const SubmapStore&) = delete;
  SubmapStore& operator=(const SubmapStore&) = delete;

  const std::string& path() const { return path_; }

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
  // Per robot, how many of its submaps the graph had decided (their constraints are stored).
  std::map<int32_t, int64_t> DecidedNextIndex() const ABSL_LOCKS_EXCLUDED(mutex_);
  absl::StatusOr<std::vector<backend::Constraint>> Constraints() const ABSL_LOCKS_EXCLUDED(mutex_);

 private:
  SubmapStore(std::string path, sqlite3* db, int lock_fd);
  // Checks the schema and loads the caches; in Open, before any other thread sees the store
  // (so without the lock).
  absl::Status Init() ABSL_NO_THREAD_SAFETY_ANALYSIS;
  absl::Status Exec(const char* sql) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mutex_);
  absl::Status Error(const std::string& what) const ABSL_EXCLUSIVE_LOCKS_REQUIRED(mutex_);
  absl::StatusOr<PutResult> PutSubmapLocked(int32_t robot, int64_t index,
                                            const std::string& bytes)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mutex_);
  absl::Status InsertSubmap(int32_t robot, int64_t index, const std::string& bytes)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mutex_);
  absl::Status CheckBlob(int32_t robot, int64_t index, const std::string& bytes,
                         std::optional<int64_t> crc32) const;
  bool IsQuarantinedLocked(int32_t robot, int64_t index) const
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mutex_);

  const std::string path_;
  sqlite3* db_;
  int lock_fd_;  // flock on DIR/adit.lock: one server per data directory
  mutable absl::Mutex mutex_;  // the connection db_ (its users require it) and the caches
  // Caches of the robots table and per-robot counts.
  std::map<std::string, int32_t> robot_ids_ ABSL_GUARDED_BY(mutex_);
  std::vector<std::string> robot_names_ ABSL_GUARDED_BY(mutex_);
  std::vector<int64_t> next_index_ ABSL_GUARDED_BY(mutex_);
  int64_t next_seq_ ABSL_GUARDED_BY(mutex_) = 0;
  int64_t submap_count_ ABSL_GUARDED_BY(mutex_) = 0;
};

}  // namespace adit::server
