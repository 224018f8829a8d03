// The SQLite store (server/store_backend.h): the embedded file DIR/adit.sqlite3, journal mode
// WAL with synchronous=FULL (a statement or transaction is fsynced when it returns), the
// directory locked with flock on DIR/adit.lock while open. The default store of adit-server
// (--data DIR). The schema is server/submap_store.h's; a version-1 or -2 file is upgraded in
// place when opened.
// Thread-safety: none (one connection); SubmapStore serialises the calls.
#pragma once

#include <memory>
#include <string>

#include "server/store_backend.h"

struct sqlite3;

namespace adit::server {

class SqliteBackend : public StoreBackend {
 public:
  // Opens (creating DIR and the database if missing) and checks the database: a file that is
  // not a database, corrupt, empty (0 bytes) or from a newer schema is an error naming it. A
  // directory in use by another store is refused.
  static absl::StatusOr<std::unique_ptr<StoreBackend>> Open(const std::string& data_dir);
  ~SqliteBackend() override;
  SqliteBackend(const SqliteBackend&) = delete;
  SqliteBackend& operator=(const SqliteBackend&) = delete;

  const std::string& location() const override { return path_; }
  absl::StatusOr<bool> Reconnect() override { return false; }  // a file: never lost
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
  SqliteBackend(std::string path, sqlite3* db, int lock_fd);
  // Checks the file, sets WAL and synchronous=FULL, creates or upgrades the schema.
  absl::Status Init();
  absl::Status Migrate();  // in one transaction
  absl::Status Exec(const char* sql);
  absl::Status Error(const std::string& what) const;
  absl::Status InsertRobotRow(int32_t id, const std::string& name, double now_unix_s);
  absl::Status InsertSubmapRow(const SubmapRow& row);

  const std::string path_;
  sqlite3* db_;
  int lock_fd_;  // flock on DIR/adit.lock: one server per data directory
};

}  // namespace adit::server
