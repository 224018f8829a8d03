#include "server/submap_store.h"

#include <fcntl.h>
#include <sqlite3.h>
#include <sys/file.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstring>
#include <filesystem>
#include <system_error>

#include <zlib.h>

#include "absl/strings/str_cat.h"

namespace adit::server {
namespace {

// Schema 1 → 2: the data-association search's per-hypothesis decision (level, matching
// log-likelihood, accept cost) and, per robot, how many of its submaps the graph has decided
// (a restart restores those without searching again).
constexpr const char* kUpgradeFrom1 =
    "ALTER TABLE constraints ADD COLUMN level INTEGER NOT NULL DEFAULT -1;"
    "ALTER TABLE constraints ADD COLUMN log_likelihood REAL NOT NULL DEFAULT 0;"
    "ALTER TABLE constraints ADD COLUMN accept_cost REAL NOT NULL DEFAULT 0;"
    "CREATE TABLE IF NOT EXISTS decided(robot INTEGER PRIMARY KEY, next_index INTEGER NOT NULL);"
    "UPDATE schema_version SET version = 2;";

// Schema 2 → 3: a CRC-32 of each submap's bytes, checked on every read. Rows written before
// (NULL) are read without a check.
constexpr const char* kUpgradeFrom2 =
    "ALTER TABLE submaps ADD COLUMN crc32 INTEGER;"
    "UPDATE schema_version SET version = 3;";

int64_t Crc32(const std::string& bytes) {
  uLong crc = crc32(0L, Z_NULL, 0);
  // zlib takes uInt lengths: feed large blobs in pieces.
  for (size_t at = 0; at < bytes.size();) {
    const size_t n = std::min<size_t>(bytes.size() - at, size_t{1} << 30);
    crc = crc32(crc, reinterpret_cast<const Bytef*>(bytes.data() + at), uInt(n));
    at += n;
  }
  return int64_t(crc);
}

}  // namespace
namespace {

constexpr int kBusyTimeoutMs = 10000;

double NowUnixS() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch())
      .count();
}

// RAII prepared statement.
class Statement {
 public:
  Statement(sqlite3* db, const char* sql) : db_(db) {
    rc_ = sqlite3_prepare_v2(db, sql, -1, &stmt_, nullptr);
  }
  ~Statement() { sqlite3_finalize(stmt_); }
  Statement(const Statement&) = delete;
  Statement& operator=(const Statement&) = delete;

  bool ok() const { return rc_ == SQLITE_OK; }
  sqlite3_stmt* get() { return stmt_; }
  void Bind(int i, int64_t v) { sqlite3_bind_int64(stmt_, i, v); }
  void Bind(int i, double v) { sqlite3_bind_double(stmt_, i, v); }
  void Bind(int i, const std::string& text) {
    sqlite3_bind_text(stmt_, i, text.data(), int(text.size()), SQLITE_TRANSIENT);
  }
  void BindBlob(int i, const void* data, size_t n) {
    // A zero-length blob must still be a blob, not NULL.
    sqlite3_bind_blob(stmt_, i, n ? data : "", int(n), SQLITE_TRANSIENT);
  }
  int Step() { return sqlite3_step(stmt_); }
  int64_t Int(int col) { return sqlite3_column_int64(stmt_, col); }
  bool IsNull(int col) { return sqlite3_column_type(stmt_, col) == SQLITE_NULL; }
  double Double(int col) { return sqlite3_column_double(stmt_, col); }
  std::string Text(int col) {
    const auto* p = reinterpret_cast<const char*>(sqlite3_column_text(stmt_, col));
    return p ? std::string(p, size_t(sqlite3_column_bytes(stmt_, col))) : std::string();
  }
  std::string Blob(int col) {
    const void* p = sqlite3_column_blob(stmt_, col);
    const int n = sqlite3_column_bytes(stmt_, col);
    return p ? std::string(static_cast<const char*>(p), size_t(n)) : std::string();
  }

 private:
  sqlite3* db_;
  sqlite3_stmt* stmt_ = nullptr;
  int rc_;
};

}  // namespace

absl::StatusOr<std::unique_ptr<SubmapStore>> SubmapStore::Open(const std::string& data_dir) {
  if (data_dir.empty()) return absl::InvalidArgumentError("data directory: empty path");
  std::error_code ec;
  std::filesystem::create_directories(data_dir, ec);
  if (ec) {
    return absl::FailedPreconditionError(
        absl::StrCat("data directory ", data_dir, ": cannot create: ", ec.message()));
  }
  const std::string lock_path = (std::filesystem::path(data_dir) / "adit.lock").string();
  const int lock_fd = ::open(lock_path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (lock_fd < 0) {
    return absl::FailedPreconditionError(
        absl::StrCat(lock_path, ": cannot create lock file: ", std::strerror(errno)));
  }
  if (::flock(lock_fd, LOCK_EX | LOCK_NB) != 0) {
    ::close(lock_fd);
    return absl::FailedPreconditionError(absl::StrCat(
        "data directory ", data_dir, " is in use by another adit-server (", lock_path, ")"));
  }
  const std::string path = (std::filesystem::path(data_dir) / kFileName).string();
  // SQLite would open an empty file as an empty database: a store truncated to 0 bytes would
  // silently start from nothing.
  if (std::filesystem::is_regular_file(path, ec) && std::filesystem::file_size(path, ec) == 0 &&
      !ec) {
    ::close(lock_fd);
    return absl::DataLossError(absl::StrCat(
        path, ": empty file (0 bytes), not an adit store: truncated or never written? Move it "
              "away to start with an empty store"));
  }
  sqlite3* db = nullptr;
  const int rc = sqlite3_open_v2(path.c_str(), &db,
                                 SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_NOMUTEX,
                                 nullptr);
  if (rc != SQLITE_OK) {
    std::string msg = db ? sqlite3_errmsg(db) : sqlite3_errstr(rc);
    sqlite3_close(db);
    ::close(lock_fd);
    return absl::FailedPreconditionError(absl::StrCat(path, ": cannot open database: ", msg));
  }
  std::unique_ptr<SubmapStore> store(new SubmapStore(path, db, lock_fd));
  if (absl::Status s = store->Init(); !s.ok()) return s;
  return store;
}

SubmapStore::SubmapStore(std::string path, sqlite3* db, int lock_fd)
    : path_(std::move(path)), db_(db), lock_fd_(lock_fd) {}

SubmapStore::~SubmapStore() {
  sqlite3_close_v2(db_);
  ::close(lock_fd_);  // releases the flock
}

absl::Status SubmapStore::Error(const std::string& what) const {
  return absl::InternalError(absl::StrCat(path_, ": ", what, ": ", sqlite3_errmsg(db_)));
}

absl::Status SubmapStore::Exec(const char* sql) {
  char* err = nullptr;
  if (sqlite3_exec(db_, sql, nullptr, nullptr, &err) != SQLITE_OK) {
    std::string msg = err ? err : "unknown error";
    sqlite3_free(err);
    return absl::InternalError(absl::StrCat(path_, ": ", msg));
  }
  return absl::OkStatus();
}

absl::Status SubmapStore::Init() {
  sqlite3_busy_timeout(db_, kBusyTimeoutMs);
  // The first statement that reads the file: a non-database file fails here.
  {
    Statement check(db_, "PRAGMA quick_check");
    if (!check.ok()) {
      return absl::FailedPreconditionError(
          absl::StrCat(path_, ": not a valid adit database: ", sqlite3_errmsg(db_)));
    }
    const int rc = check.Step();
    if (rc != SQLITE_ROW) {
      return absl::FailedPreconditionError(
          absl::StrCat(path_, ": not a valid adit database: ", sqlite3_errmsg(db_)));
    }
    const std::string result = check.Text(0);
    if (result != "ok") {
      return absl::DataLossError(absl::StrCat(path_, ": database is corrupt: ", result));
    }
  }
  {
    Statement wal(db_, "PRAGMA journal_mode=WAL");
    if (!wal.ok() || wal.Step() != SQLITE_ROW || wal.Text(0) != "wal") {
      return Error("cannot switch to WAL journal mode");
    }
  }
  if (auto s = Exec("PRAGMA synchronous=FULL"); !s.ok()) return s;
  if (auto s = Exec("PRAGMA foreign_keys=ON"); !s.ok()) return s;

  if (auto s = Exec("BEGIN IMMEDIATE"); !s.ok()) return s;
  absl::Status s = Exec(
      "CREATE TABLE IF NOT EXISTS schema_version(version INTEGER NOT NULL);"
      "CREATE TABLE IF NOT EXISTS robots("
      "  id INTEGER PRIMARY KEY, name TEXT UNIQUE NOT NULL, created_unix_s REAL NOT NULL);"
      "CREATE TABLE IF NOT EXISTS submaps("
      "  robot INTEGER NOT NULL REFERENCES robots(id), idx INTEGER NOT NULL,"
      "  seq INTEGER NOT NULL UNIQUE, bytes BLOB NOT NULL, received_unix_s REAL NOT NULL,"
      "  PRIMARY KEY(robot, idx));"
      "CREATE TABLE IF NOT EXISTS constraints("
      "  id INTEGER PRIMARY KEY, from_robot INTEGER NOT NULL, from_idx INTEGER NOT NULL,"
      "  to_robot INTEGER NOT NULL, to_idx INTEGER NOT NULL, type INTEGER NOT NULL,"
      "  status INTEGER NOT NULL, x_m REAL NOT NULL, y_m REAL NOT NULL, theta_rad REAL NOT NULL,"
      "  information BLOB NOT NULL, updated_unix_s REAL NOT NULL);"
      "CREATE TABLE IF NOT EXISTS quarantine("
      "  robot INTEGER NOT NULL, idx INTEGER NOT NULL, seq INTEGER NOT NULL, bytes BLOB NOT NULL,"
      "  received_unix_s REAL NOT NULL, crc32 INTEGER, reason TEXT NOT NULL,"
      "  quarantined_unix_s REAL NOT NULL, PRIMARY KEY(robot, idx));");
  bool fresh = false;
  if (s.ok()) {
    Statement count(db_, "SELECT COUNT(*) FROM schema_version");
    fresh = count.ok() && count.Step() == SQLITE_ROW && count.Int(0) == 0;
  }
  if (s.ok()) {
    Statement version(db_, "SELECT version FROM schema_version");
    if (!version.ok()) {
      s = Error("reading schema_version");
    } else if (version.Step() == SQLITE_ROW) {
      const int64_t v = version.Int(0);
      if (v == 1) {
        s = Exec(kUpgradeFrom1);  // v1 → v2: decisions of the data-association search
        if (s.ok()) s = Exec(kUpgradeFrom2);
      } else if (v == 2) {
        s = Exec(kUpgradeFrom2);  // v2 → v3: submap checksums
      } else if (v != kSchemaVersion) {
        s = absl::FailedPreconditionError(absl::StrCat(
            path_, ": schema version ", v, ", this server supports versions 1-", kSchemaVersion));
      }
    } else if (fresh) {
      s = Exec(kUpgradeFrom1);
      if (s.ok()) s = Exec(kUpgradeFrom2);
      if (s.ok()) s = Exec("DELETE FROM schema_version");
      if (s.ok()) {
        s = Exec(absl::StrCat("INSERT INTO schema_version(version) VALUES(", kSchemaVersion, ")")
                     .c_str());
      }
    }
  }
  if (!s.ok()) {
    Exec("ROLLBACK").IgnoreError();
    return s;
  }
  if (auto c = Exec("COMMIT"); !c.ok()) return c;

  // Load the caches.
  {
    Statement robots(db_, "SELECT id, name FROM robots ORDER BY id");
    if (!robots.ok()) return Error("reading robots");
    int rc;
    while ((rc = robots.Step()) == SQLITE_ROW) {
      const int64_t id = robots.Int(0);
      if (id != int64_t(robot_names_.size())) {
        return absl::DataLossError(absl::StrCat(path_, ": robot ids are not dense (id ", id,
                                                " at position ", robot_names_.size(), ")"));
      }
      robot_names_.push_back(robots.Text(1));
      robot_ids_[robot_names_.back()] = int32_t(id);
    }
    if (rc != SQLITE_DONE) return Error("reading robots");
  }
  next_index_.assign(robot_names_.size(), 0);
  {
    // A quarantined submap keeps its index.
    Statement counts(db_,
                     "SELECT robot, COUNT(*), MAX(idx) FROM (SELECT robot, idx FROM submaps "
                     "UNION ALL SELECT robot, idx FROM quarantine) GROUP BY robot");
    if (!counts.ok()) return Error("reading submaps");
    int rc;
    while ((rc = counts.Step()) == SQLITE_ROW) {
      const int64_t robot = counts.Int(0), n = counts.Int(1), max_idx = counts.Int(2);
      if (robot < 0 || robot >= int64_t(next_index_.size()) || max_idx != n - 1) {
        return absl::DataLossError(absl::StrCat(path_, ": submaps of robot ", robot,
                                                " are not dense (", n, " rows, max index ",
                                                max_idx, ")"));
      }
      next_index_[size_t(robot)] = n;
    }
    if (rc != SQLITE_DONE) return Error("reading submaps");
  }
  {
    Statement count(db_, "SELECT COUNT(*) FROM submaps");
    if (!count.ok() || count.Step() != SQLITE_ROW) return Error("reading submaps");
    submap_count_ = count.Int(0);
  }
  {
    Statement seq(db_,
                  "SELECT COALESCE(MAX(seq) + 1, 0) FROM (SELECT seq FROM submaps "
                  "UNION ALL SELECT seq FROM quarantine)");
    if (!seq.ok() || seq.Step() != SQLITE_ROW) return Error("reading submaps");
    next_seq_ = seq.Int(0);
  }
  return absl::OkStatus();
}

absl::StatusOr<int32_t> SubmapStore::GetOrCreateRobot(const std::string& name) {
  absl::MutexLock lock(&mutex_);
  if (auto it = robot_ids_.find(name); it != robot_ids_.end()) return it->second;
  const int32_t id = int32_t(robot_names_.size());
  Statement insert(db_, "INSERT INTO robots(id, name, created_unix_s) VALUES(?, ?, ?)");
  if (!insert.ok()) return Error("adding robot");
  insert.Bind(1, int64_t{id});
  insert.Bind(2, name);
  insert.Bind(3, NowUnixS());
  if (insert.Step() != SQLITE_DONE) return Error(absl::StrCat("adding robot ", name));
  robot_names_.push_back(name);
  robot_ids_[name] = id;
  next_index_.push_back(0);
  return id;
}

std::optional<int32_t> SubmapStore::FindRobot(const std::string& name) const {
  absl::MutexLock lock(&mutex_);
  if (auto it = robot_ids_.find(name); it != robot_ids_.end()) return it->second;
  return std::nullopt;
}

std::optional<std::string> SubmapStore::RobotName(int32_t id) const {
  absl::MutexLock lock(&mutex_);
  if (id < 0 || id >= int32_t(robot_names_.size())) return std::nullopt;
  return robot_names_[size_t(id)];
}

std::vector<StoredRobot> SubmapStore::Robots() const {
  absl::MutexLock lock(&mutex_);
  std::vector<StoredRobot> out;
  for (size_t i = 0; i < robot_names_.size(); ++i) {
    out.push_back({int32_t(i), robot_names_[i], next_index_[i]});
  }
  return out;
}

int64_t SubmapStore::NextIndex(int32_t robot) const {
  absl::MutexLock lock(&mutex_);
  if (robot < 0 || robot >= int32_t(next_index_.size())) return 0;
  return next_index_[size_t(robot)];
}

int64_t SubmapStore::submap_count() const {
  absl::MutexLock lock(&mutex_);
  return submap_count_;
}

absl::Status SubmapStore::CheckBlob(int32_t robot, int64_t index, const std::string& bytes,
                                     std::optional<int64_t> crc32) const {
  if (!crc32 || *crc32 == Crc32(bytes)) return absl::OkStatus();
  return absl::DataLossError(absl::StrCat(path_, ": stored submap ", robot, "/", index,
                                          ": checksum mismatch (the stored bytes are damaged)"));
}

absl::StatusOr<PutResult> SubmapStore::PutSubmap(int32_t robot, int64_t index,
                                                 const std::string& bytes) {
  absl::MutexLock lock(&mutex_);
  return PutSubmapLocked(robot, index, bytes);
}

absl::StatusOr<PutResult> SubmapStore::PutSubmapLocked(int32_t robot, int64_t index,
                                                       const std::string& bytes) {
  if (robot < 0 || robot >= int32_t(next_index_.size())) {
    return absl::NotFoundError(absl::StrCat("robot id ", robot, ": unknown"));
  }
  int64_t& next = next_index_[size_t(robot)];
  if (index < next) {
    Statement get(db_, "SELECT bytes, crc32 FROM submaps WHERE robot = ? AND idx = ?");
    if (!get.ok()) return Error("reading submap");
    get.Bind(1, int64_t{robot});
    get.Bind(2, index);
    if (get.Step() != SQLITE_ROW) {
      if (IsQuarantinedLocked(robot, index)) {
        return absl::FailedPreconditionError(absl::StrCat(
            "submap ", robot_names_[size_t(robot)], "/", index,
            " is quarantined (its stored copy was damaged; docs/operations.md \"Salvage\")"));
      }
      return Error(absl::StrCat("reading submap ", robot, "/", index));
    }
    const std::string stored = get.Blob(0);
    if (absl::Status s = CheckBlob(robot, index, stored,
                                   get.IsNull(1) ? std::nullopt : std::optional(get.Int(1)));
        !s.ok()) {
      return s;
    }
    return PutResult{stored == bytes ? PutOutcome::kDuplicate : PutOutcome::kConflict, next};
  }
  if (index > next) return PutResult{PutOutcome::kOutOfOrder, next};
  if (absl::Status s = InsertSubmap(robot, index, bytes); !s.ok()) return s;
  ++next_seq_;
  ++next;
  ++submap_count_;
  return PutResult{PutOutcome::kStored, next};
}

absl::Status SubmapStore::InsertSubmap(int32_t robot, int64_t index, const std::string& bytes) {
  // One statement in autocommit mode is one transaction: committed (and, with WAL +
  // synchronous=FULL, fsynced) when sqlite3_step returns SQLITE_DONE.
  Statement insert(db_,
                   "INSERT INTO submaps(robot, idx, seq, bytes, received_unix_s, crc32) "
                   "VALUES(?, ?, ?, ?, ?, ?)");
  if (!insert.ok()) return Error("storing submap");
  insert.Bind(1, int64_t{robot});
  insert.Bind(2, index);
  insert.Bind(3, next_seq_);
  insert.BindBlob(4, bytes.data(), bytes.size());
  insert.Bind(5, NowUnixS());
  insert.Bind(6, Crc32(bytes));
  if (insert.Step() != SQLITE_DONE) {
    return Error(absl::StrCat("storing submap ", robot, "/", index));
  }
  return absl::OkStatus();
}

absl::StatusOr<std::pair<int32_t, PutResult>> SubmapStore::PutFirstSubmap(
    const std::string& name, const std::string& bytes) {
  absl::MutexLock lock(&mutex_);
  if (auto it = robot_ids_.find(name); it != robot_ids_.end()) {
    absl::StatusOr<PutResult> put = PutSubmapLocked(it->second, 0, bytes);
    if (!put.ok()) return put.status();
    return std::pair{it->second, *put};
  }
  // The robot and its first submap in one transaction: a refused write (a full disk) leaves
  // no robot without submaps behind.
  const int32_t id = int32_t(robot_names_.size());
  if (auto s = Exec("BEGIN IMMEDIATE"); !s.ok()) return s;
  absl::Status status;
  {
    Statement insert(db_, "INSERT INTO robots(id, name, created_unix_s) VALUES(?, ?, ?)");
    if (!insert.ok()) {
      status = Error("adding robot");
    } else {
      insert.Bind(1, int64_t{id});
      insert.Bind(2, name);
      insert.Bind(3, NowUnixS());
      if (insert.Step() != SQLITE_DONE) status = Error(absl::StrCat("adding robot ", name));
    }
  }
  if (status.ok()) status = InsertSubmap(id, 0, bytes);
  if (status.ok()) status = Exec("COMMIT");
  if (!status.ok()) {
    Exec("ROLLBACK").IgnoreError();
    return status;
  }
  robot_names_.push_back(name);
  robot_ids_[name] = id;
  next_index_.push_back(1);
  ++next_seq_;
  ++submap_count_;
  return std::pair{id, PutResult{PutOutcome::kStored, 1}};
}

absl::StatusOr<std::string> SubmapStore::GetSubmapBytes(int32_t robot, int64_t index) const {
  absl::MutexLock lock(&mutex_);
  Statement get(db_, "SELECT bytes, crc32 FROM submaps WHERE robot = ? AND idx = ?");
  if (!get.ok()) return Error("reading submap");
  get.Bind(1, int64_t{robot});
  get.Bind(2, index);
  const int rc = get.Step();
  if (rc == SQLITE_ROW) {
    std::string bytes = get.Blob(0);
    if (absl::Status s = CheckBlob(robot, index, bytes,
                                   get.IsNull(1) ? std::nullopt : std::optional(get.Int(1)));
        !s.ok()) {
      return s;
    }
    return bytes;
  }
  if (rc == SQLITE_DONE) {
    return absl::NotFoundError(absl::StrCat("submap ", robot, "/", index, " is not stored"));
  }
  return Error("reading submap");
}

absl::Status SubmapStore::ForEachSubmap(
    const std::function<absl::Status(int32_t, int64_t, const std::string&)>& fn,
    std::vector<DamagedSubmap>* damaged) const {
  absl::MutexLock lock(&mutex_);
  Statement all(db_, "SELECT robot, idx, bytes, crc32 FROM submaps ORDER BY seq");
  if (!all.ok()) return Error("reading submaps");
  int rc;
  while ((rc = all.Step()) == SQLITE_ROW) {
    const int32_t robot = int32_t(all.Int(0));
    const int64_t index = all.Int(1);
    const std::string bytes = all.Blob(2);
    if (absl::Status s = CheckBlob(robot, index, bytes,
                                   all.IsNull(3) ? std::nullopt : std::optional(all.Int(3)));
        !s.ok()) {
      if (damaged == nullptr) return s;
      damaged->push_back({robot, index, "checksum mismatch (the stored bytes are damaged)"});
      continue;
    }
    if (absl::Status s = fn(robot, index, bytes); !s.ok()) return s;
  }
  if (rc != SQLITE_DONE) return Error("reading submaps");
  return absl::OkStatus();
}

bool SubmapStore::IsQuarantinedLocked(int32_t robot, int64_t index) const {
  Statement get(db_, "SELECT 1 FROM quarantine WHERE robot = ? AND idx = ?");
  if (!get.ok()) return false;
  get.Bind(1, int64_t{robot});
  get.Bind(2, index);
  return get.Step() == SQLITE_ROW;
}

absl::Status SubmapStore::Quarantine(const std::vector<DamagedSubmap>& damaged) {
  if (damaged.empty()) return absl::OkStatus();
  absl::MutexLock lock(&mutex_);
  if (auto s = Exec("BEGIN IMMEDIATE"); !s.ok()) return s;
  absl::Status status;
  int64_t moved = 0;
  for (const DamagedSubmap& d : damaged) {
    Statement copy(db_,
                   "INSERT INTO quarantine(robot, idx, seq, bytes, received_unix_s, crc32, reason,"
                   " quarantined_unix_s) SELECT robot, idx, seq, bytes, received_unix_s, crc32, ?,"
                   " ? FROM submaps WHERE robot = ? AND idx = ?");
    Statement remove(db_, "DELETE FROM submaps WHERE robot = ? AND idx = ?");
    if (!copy.ok() || !remove.ok()) {
      status = Error("quarantining submap");
      break;
    }
    copy.Bind(1, d.reason);
    copy.Bind(2, NowUnixS());
    copy.Bind(3, int64_t{d.robot});
    copy.Bind(4, d.index);
    remove.Bind(1, int64_t{d.robot});
    remove.Bind(2, d.index);
    if (copy.Step() != SQLITE_DONE || sqlite3_changes(db_) != 1 || remove.Step() != SQLITE_DONE) {
      status = Error(absl::StrCat("quarantining submap ", d.robot, "/", d.index));
      break;
    }
    ++moved;
  }
  if (status.ok()) status = Exec("COMMIT");
  if (!status.ok()) {
    Exec("ROLLBACK").IgnoreError();
    return status;
  }
  submap_count_ -= moved;
  return absl::OkStatus();
}

absl::StatusOr<std::vector<DamagedSubmap>> SubmapStore::Quarantined() const {
  absl::MutexLock lock(&mutex_);
  Statement all(db_, "SELECT robot, idx, reason FROM quarantine ORDER BY robot, idx");
  if (!all.ok()) return Error("reading the quarantine");
  std::vector<DamagedSubmap> out;
  int rc;
  while ((rc = all.Step()) == SQLITE_ROW) {
    out.push_back({int32_t(all.Int(0)), all.Int(1), all.Text(2)});
  }
  if (rc != SQLITE_DONE) return Error("reading the quarantine");
  return out;
}

absl::Status SubmapStore::PutConstraints(const std::vector<backend::Constraint>& constraints,
                                        std::optional<std::pair<int32_t, int64_t>> decided) {
  if (constraints.empty() && !decided) return absl::OkStatus();
  absl::MutexLock lock(&mutex_);
  if (auto s = Exec("BEGIN IMMEDIATE"); !s.ok()) return s;
  absl::Status status;
  {
    Statement put(db_,
                  "INSERT OR REPLACE INTO constraints(id, from_robot, from_idx, to_robot, to_idx,"
                  " type, status, x_m, y_m, theta_rad, information, updated_unix_s, level,"
                  " log_likelihood, accept_cost)"
                  " VALUES(?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)");
    if (!put.ok()) status = Error("storing constraints");
    const double now = NowUnixS();
    for (size_t i = 0; status.ok() && i < constraints.size(); ++i) {
      const backend::Constraint& c = constraints[i];
      double info[9];
      for (int k = 0; k < 9; ++k) info[k] = c.information(k / 3, k % 3);
      sqlite3_reset(put.get());
      put.Bind(1, c.id.value);
      put.Bind(2, int64_t{c.from.robot});
      put.Bind(3, c.from.index);
      put.Bind(4, int64_t{c.to.robot});
      put.Bind(5, c.to.index);
      put.Bind(6, int64_t(c.type));
      put.Bind(7, int64_t(c.status));
      put.Bind(8, c.from_to.x());
      put.Bind(9, c.from_to.y());
      put.Bind(10, c.from_to.theta());
      put.BindBlob(11, info, sizeof(info));
      put.Bind(12, now);
      put.Bind(13, c.level);
      put.Bind(14, c.log_likelihood);
      put.Bind(15, c.accept_cost);
      if (put.Step() != SQLITE_DONE) status = Error("storing constraint");
    }
  }
  if (status.ok() && decided) {
    Statement mark(db_, "INSERT OR REPLACE INTO decided(robot, next_index) VALUES(?, ?)");
    if (!mark.ok()) {
      status = Error("storing the decided submaps");
    } else {
      mark.Bind(1, int64_t{decided->first});
      mark.Bind(2, decided->second);
      if (mark.Step() != SQLITE_DONE) status = Error("storing the decided submaps");
    }
  }
  if (!status.ok()) {
    Exec("ROLLBACK").IgnoreError();
    return status;
  }
  return Exec("COMMIT");
}

absl::StatusOr<std::vector<backend::Constraint>> SubmapStore::Constraints() const {
  absl::MutexLock lock(&mutex_);
  Statement all(db_,
                "SELECT id, from_robot, from_idx, to_robot, to_idx, type, status, x_m, y_m,"
                " theta_rad, information, level, log_likelihood, accept_cost FROM constraints"
                " ORDER BY id");
  if (!all.ok()) return Error("reading constraints");
  std::vector<backend::Constraint> out;
  int rc;
  while ((rc = all.Step()) == SQLITE_ROW) {
    backend::Constraint c;
    c.id.value = all.Int(0);
    c.from = {int32_t(all.Int(1)), all.Int(2)};
    c.to = {int32_t(all.Int(3)), all.Int(4)};
    c.type = backend::ConstraintType(all.Int(5));
    c.status = backend::ConstraintStatus(all.Int(6));
    c.from_to = core::Pose2(all.Double(7), all.Double(8), all.Double(9));
    const std::string info = all.Blob(10);
    if (info.size() != 9 * sizeof(double)) {
      return absl::DataLossError(
          absl::StrCat(path_, ": constraint ", c.id.value, ": bad information blob"));
    }
    double m[9];
    std::memcpy(m, info.data(), sizeof(m));
    for (int k = 0; k < 9; ++k) c.information(k / 3, k % 3) = m[k];
    c.level = all.Int(11);
    c.log_likelihood = all.Double(12);
    c.accept_cost = all.Double(13);
    out.push_back(c);
  }
  if (rc != SQLITE_DONE) return Error("reading constraints");
  return out;
}

std::map<int32_t, int64_t> SubmapStore::DecidedNextIndex() const {
  absl::MutexLock lock(&mutex_);
  std::map<int32_t, int64_t> out;
  Statement all(db_, "SELECT robot, next_index FROM decided");
  if (!all.ok()) return out;
  while (all.Step() == SQLITE_ROW) out[int32_t(all.Int(0))] = all.Int(1);
  return out;
}

}  // namespace adit::server
