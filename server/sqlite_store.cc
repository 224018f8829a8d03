#include "server/sqlite_store.h"

#include <fcntl.h>
#include <sqlite3.h>
#include <sys/file.h>
#include <unistd.h>

#include <cstring>
#include <filesystem>
#include <system_error>

#include "absl/strings/str_cat.h"

namespace adit::server {
namespace {

constexpr int kBusyTimeoutMs = 10000;

// migrations[v]: schema version v -> v + 1 (server/submap_store.h). 0 -> 1: the first tables.
// 1 -> 2: the data-association search's per-hypothesis decision (level, matching
// log-likelihood, accept cost) and, per robot, how many of its submaps the graph has decided
// (a restart restores those without searching again). 2 -> 3: a CRC-32 of each submap's bytes,
// checked on every read; rows written before (NULL) are read without a check.
const std::vector<const char*> kMigrations = {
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
    "INSERT INTO schema_version(version) VALUES(1);",
    "ALTER TABLE constraints ADD COLUMN level INTEGER NOT NULL DEFAULT -1;"
    "ALTER TABLE constraints ADD COLUMN log_likelihood REAL NOT NULL DEFAULT 0;"
    "ALTER TABLE constraints ADD COLUMN accept_cost REAL NOT NULL DEFAULT 0;"
    "CREATE TABLE IF NOT EXISTS decided(robot INTEGER PRIMARY KEY, next_index INTEGER NOT NULL);"
    "UPDATE schema_version SET version = 2;",
    "ALTER TABLE submaps ADD COLUMN crc32 INTEGER;"
    "UPDATE schema_version SET version = 3;",
};

// RAII prepared statement.
class Statement {
 public:
  Statement(sqlite3* db, const char* sql) { rc_ = sqlite3_prepare_v2(db, sql, -1, &stmt_, nullptr); }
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
  // Column `col` as a stored blob with the CRC-32 in column col + 1.
  StoredBlob Stored(int col) {
    return {Blob(col), IsNull(col + 1) ? std::nullopt : std::optional(Int(col + 1))};
  }

 private:
  sqlite3_stmt* stmt_ = nullptr;
  int rc_;
};

// The flock on DIR/adit.lock (creating DIR), or an error naming the directory.
absl::StatusOr<int> LockDataDirectory(const std::string& data_dir) {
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
  return lock_fd;
}

}  // namespace

absl::StatusOr<std::unique_ptr<StoreBackend>> SqliteBackend::Open(const std::string& data_dir) {
  if (data_dir.empty()) return absl::InvalidArgumentError("data directory: empty path");
  absl::StatusOr<int> lock_fd = LockDataDirectory(data_dir);
  if (!lock_fd.ok()) return lock_fd.status();
  const std::string path = (std::filesystem::path(data_dir) / "adit.sqlite3").string();
  // SQLite would open an empty file as an empty database: a store truncated to 0 bytes would
  // silently start from nothing.
  std::error_code ec;
  if (std::filesystem::is_regular_file(path, ec) && std::filesystem::file_size(path, ec) == 0 &&
      !ec) {
    ::close(*lock_fd);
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
    ::close(*lock_fd);
    return absl::FailedPreconditionError(absl::StrCat(path, ": cannot open database: ", msg));
  }
  std::unique_ptr<SqliteBackend> store(new SqliteBackend(path, db, *lock_fd));
  if (absl::Status s = store->Init(); !s.ok()) return s;
  return store;
}

SqliteBackend::SqliteBackend(std::string path, sqlite3* db, int lock_fd)
    : path_(std::move(path)), db_(db), lock_fd_(lock_fd) {}

SqliteBackend::~SqliteBackend() {
  sqlite3_close_v2(db_);
  ::close(lock_fd_);  // releases the flock
}

absl::Status SqliteBackend::Error(const std::string& what) const {
  return absl::InternalError(absl::StrCat(path_, ": ", what, ": ", sqlite3_errmsg(db_)));
}

absl::Status SqliteBackend::Exec(const char* sql) {
  char* err = nullptr;
  if (sqlite3_exec(db_, sql, nullptr, nullptr, &err) != SQLITE_OK) {
    std::string msg = err ? err : "unknown error";
    sqlite3_free(err);
    return absl::InternalError(absl::StrCat(path_, ": ", msg));
  }
  return absl::OkStatus();
}

absl::Status SqliteBackend::Init() {
  sqlite3_busy_timeout(db_, kBusyTimeoutMs);
  // The first statement that reads the file: a non-database file fails here.
  {
    Statement check(db_, "PRAGMA quick_check");
    if (!check.ok() || check.Step() != SQLITE_ROW) {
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
  absl::Status s = Migrate();
  if (!s.ok()) {
    Exec("ROLLBACK").IgnoreError();
    return s;
  }
  return Exec("COMMIT");
}

absl::Status SqliteBackend::Migrate() {
  // The quarantine is created when missing, in any version.
  if (absl::Status s = Exec(
          "CREATE TABLE IF NOT EXISTS schema_version(version INTEGER NOT NULL);"
          "CREATE TABLE IF NOT EXISTS quarantine("
          "  robot INTEGER NOT NULL, idx INTEGER NOT NULL, seq INTEGER NOT NULL,"
          "  bytes BLOB NOT NULL, received_unix_s REAL NOT NULL, crc32 INTEGER,"
          "  reason TEXT NOT NULL, quarantined_unix_s REAL NOT NULL, PRIMARY KEY(robot, idx));");
      !s.ok()) {
    return s;
  }
  int64_t version = 0;
  {
    Statement read(db_, "SELECT version FROM schema_version");
    if (!read.ok()) return Error("reading schema_version");
    if (read.Step() == SQLITE_ROW) version = read.Int(0);
  }
  absl::StatusOr<std::vector<const char*>> pending =
      PendingMigrations(version, kMigrations, path_);
  if (!pending.ok()) return pending.status();
  for (const char* sql : *pending) {
    if (absl::Status s = Exec(sql); !s.ok()) return s;
  }
  return absl::OkStatus();
}

absl::StatusOr<StoreState> SqliteBackend::Load() {
  StoreState state;
  {
    Statement robots(db_, "SELECT id, name FROM robots ORDER BY id");
    if (!robots.ok()) return Error("reading robots");
    int rc;
    while ((rc = robots.Step()) == SQLITE_ROW) state.robots.emplace_back(robots.Int(0), robots.Text(1));
    if (rc != SQLITE_DONE) return Error("reading robots");
  }
  {
    Statement counts(db_,
                     "SELECT robot, COUNT(*), MAX(idx) FROM (SELECT robot, idx FROM submaps "
                     "UNION ALL SELECT robot, idx FROM quarantine) GROUP BY robot");
    if (!counts.ok()) return Error("reading submaps");
    int rc;
    while ((rc = counts.Step()) == SQLITE_ROW) {
      state.indices.push_back({counts.Int(0), counts.Int(1), counts.Int(2)});
    }
    if (rc != SQLITE_DONE) return Error("reading submaps");
  }
  Statement count(db_,
                  "SELECT (SELECT COUNT(*) FROM submaps), COALESCE(MAX(seq) + 1, 0) FROM "
                  "(SELECT seq FROM submaps UNION ALL SELECT seq FROM quarantine)");
  if (!count.ok() || count.Step() != SQLITE_ROW) return Error("reading submaps");
  state.submaps = count.Int(0);
  state.next_seq = count.Int(1);
  return state;
}

absl::Status SqliteBackend::InsertRobotRow(int32_t id, const std::string& name, double now) {
  Statement insert(db_, "INSERT INTO robots(id, name, created_unix_s) VALUES(?, ?, ?)");
  if (!insert.ok()) return Error("adding robot");
  insert.Bind(1, int64_t{id});
  insert.Bind(2, name);
  insert.Bind(3, now);
  if (insert.Step() != SQLITE_DONE) return Error(absl::StrCat("adding robot ", name));
  return absl::OkStatus();
}

absl::Status SqliteBackend::InsertRobot(int32_t id, const std::string& name, double now) {
  return InsertRobotRow(id, name, now);  // autocommit: one transaction
}

absl::Status SqliteBackend::InsertSubmapRow(const SubmapRow& row) {
  Statement insert(db_,
                   "INSERT INTO submaps(robot, idx, seq, bytes, received_unix_s, crc32) "
                   "VALUES(?, ?, ?, ?, ?, ?)");
  if (!insert.ok()) return Error("storing submap");
  insert.Bind(1, int64_t{row.robot});
  insert.Bind(2, row.index);
  insert.Bind(3, row.seq);
  insert.BindBlob(4, row.bytes->data(), row.bytes->size());
  insert.Bind(5, row.received_unix_s);
  insert.Bind(6, row.crc32);
  if (insert.Step() != SQLITE_DONE) {
    return Error(absl::StrCat("storing submap ", row.robot, "/", row.index));
  }
  return absl::OkStatus();
}

absl::Status SqliteBackend::InsertSubmap(const SubmapRow& row, const std::string* new_robot) {
  // One statement in autocommit mode is one transaction: committed (and, with WAL +
  // synchronous=FULL, fsynced) when sqlite3_step returns SQLITE_DONE.
  if (new_robot == nullptr) return InsertSubmapRow(row);
  if (auto s = Exec("BEGIN IMMEDIATE"); !s.ok()) return s;
  absl::Status status = InsertRobotRow(row.robot, *new_robot, row.received_unix_s);
  if (status.ok()) status = InsertSubmapRow(row);
  if (status.ok()) status = Exec("COMMIT");
  if (!status.ok()) Exec("ROLLBACK").IgnoreError();
  return status;
}

absl::StatusOr<std::optional<StoredBlob>> SqliteBackend::GetSubmap(int32_t robot, int64_t index) {
  Statement get(db_, "SELECT bytes, crc32 FROM submaps WHERE robot = ? AND idx = ?");
  if (!get.ok()) return Error("reading submap");
  get.Bind(1, int64_t{robot});
  get.Bind(2, index);
  const int rc = get.Step();
  if (rc == SQLITE_ROW) return std::optional(get.Stored(0));
  if (rc == SQLITE_DONE) return std::optional<StoredBlob>();
  return Error(absl::StrCat("reading submap ", robot, "/", index));
}

absl::StatusOr<bool> SqliteBackend::IsQuarantined(int32_t robot, int64_t index) {
  Statement get(db_, "SELECT 1 FROM quarantine WHERE robot = ? AND idx = ?");
  if (!get.ok()) return Error("reading the quarantine");
  get.Bind(1, int64_t{robot});
  get.Bind(2, index);
  const int rc = get.Step();
  if (rc != SQLITE_ROW && rc != SQLITE_DONE) return Error("reading the quarantine");
  return rc == SQLITE_ROW;
}

absl::Status SqliteBackend::ForEachSubmap(
    const std::function<absl::Status(int32_t, int64_t, StoredBlob&)>& fn) {
  Statement all(db_, "SELECT robot, idx, bytes, crc32 FROM submaps ORDER BY seq");
  if (!all.ok()) return Error("reading submaps");
  int rc;
  while ((rc = all.Step()) == SQLITE_ROW) {
    StoredBlob blob = all.Stored(2);
    if (absl::Status s = fn(int32_t(all.Int(0)), all.Int(1), blob); !s.ok()) return s;
  }
  if (rc != SQLITE_DONE) return Error("reading submaps");
  return absl::OkStatus();
}

absl::Status SqliteBackend::Quarantine(const std::vector<DamagedSubmap>& damaged, double now) {
  if (auto s = Exec("BEGIN IMMEDIATE"); !s.ok()) return s;
  absl::Status status;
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
    copy.Bind(2, now);
    copy.Bind(3, int64_t{d.robot});
    copy.Bind(4, d.index);
    remove.Bind(1, int64_t{d.robot});
    remove.Bind(2, d.index);
    if (copy.Step() != SQLITE_DONE || sqlite3_changes(db_) != 1 || remove.Step() != SQLITE_DONE) {
      status = Error(absl::StrCat("quarantining submap ", d.robot, "/", d.index));
      break;
    }
  }
  if (status.ok()) status = Exec("COMMIT");
  if (!status.ok()) Exec("ROLLBACK").IgnoreError();
  return status;
}

absl::StatusOr<std::vector<DamagedSubmap>> SqliteBackend::Quarantined() {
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

absl::Status SqliteBackend::PutConstraints(const std::vector<backend::Constraint>& constraints,
                                           std::optional<std::pair<int32_t, int64_t>> decided,
                                           double now) {
  if (auto s = Exec("BEGIN IMMEDIATE"); !s.ok()) return s;
  absl::Status status;
  {
    Statement put(db_,
                  "INSERT OR REPLACE INTO constraints(id, from_robot, from_idx, to_robot, to_idx,"
                  " type, status, x_m, y_m, theta_rad, information, updated_unix_s, level,"
                  " log_likelihood, accept_cost)"
                  " VALUES(?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)");
    if (!put.ok()) status = Error("storing constraints");
    for (size_t i = 0; status.ok() && i < constraints.size(); ++i) {
      const backend::Constraint& c = constraints[i];
      const std::string info = EncodeInformation(c);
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
      put.BindBlob(11, info.data(), info.size());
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
  if (status.ok()) status = Exec("COMMIT");
  if (!status.ok()) Exec("ROLLBACK").IgnoreError();
  return status;
}

absl::StatusOr<std::vector<backend::Constraint>> SqliteBackend::Constraints() {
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
    if (absl::Status s = DecodeInformation(all.Blob(10), path_, &c); !s.ok()) return s;
    c.level = all.Int(11);
    c.log_likelihood = all.Double(12);
    c.accept_cost = all.Double(13);
    out.push_back(c);
  }
  if (rc != SQLITE_DONE) return Error("reading constraints");
  return out;
}

absl::StatusOr<std::map<int32_t, int64_t>> SqliteBackend::DecidedNextIndex() {
  std::map<int32_t, int64_t> out;
  Statement all(db_, "SELECT robot, next_index FROM decided");
  if (!all.ok()) return Error("reading the decided submaps");
  int rc;
  while ((rc = all.Step()) == SQLITE_ROW) out[int32_t(all.Int(0))] = all.Int(1);
  if (rc != SQLITE_DONE) return Error("reading the decided submaps");
  return out;
}

}  // namespace adit::server
