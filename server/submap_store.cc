#include "server/submap_store.h"

#include <algorithm>
#include <chrono>
#include <cstring>

#include <zlib.h>

#include "absl/strings/str_cat.h"
#include "server/pg_store.h"
#include "server/sqlite_store.h"

namespace adit::server {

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

std::string EncodeInformation(const backend::Constraint& c) {
  double info[9];
  for (int k = 0; k < 9; ++k) info[k] = c.information(k / 3, k % 3);
  return std::string(reinterpret_cast<const char*>(info), sizeof(info));
}

absl::Status DecodeInformation(const std::string& blob, const std::string& location,
                               backend::Constraint* c) {
  if (blob.size() != 9 * sizeof(double)) {
    return absl::DataLossError(
        absl::StrCat(location, ": constraint ", c->id.value, ": bad information blob"));
  }
  double m[9];
  std::memcpy(m, blob.data(), sizeof(m));
  for (int k = 0; k < 9; ++k) c->information(k / 3, k % 3) = m[k];
  return absl::OkStatus();
}

absl::StatusOr<std::vector<const char*>> PendingMigrations(
    int64_t version, const std::vector<const char*>& migrations, const std::string& location) {
  if (version < 0 || version > int64_t(migrations.size())) {
    return absl::FailedPreconditionError(absl::StrCat(location, ": schema version ", version,
                                                      ", this server supports versions 1-",
                                                      migrations.size()));
  }
  return std::vector<const char*>(migrations.begin() + version, migrations.end());
}

namespace {

double NowUnixS() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch())
      .count();
}

}  // namespace

absl::StatusOr<std::unique_ptr<SubmapStore>> SubmapStore::Open(const std::string& data_dir) {
  return FromBackend(SqliteBackend::Open(data_dir));
}

absl::StatusOr<std::unique_ptr<SubmapStore>> SubmapStore::OpenPostgres(const std::string& uri) {
  return FromBackend(PostgresBackend::Open(uri));
}

absl::StatusOr<std::unique_ptr<SubmapStore>> SubmapStore::Open(const std::string& data_dir,
                                                               const std::string& store_uri) {
  return store_uri.empty() ? Open(data_dir) : OpenPostgres(store_uri);
}

absl::StatusOr<std::unique_ptr<SubmapStore>> SubmapStore::FromBackend(
    absl::StatusOr<std::unique_ptr<StoreBackend>> backend) {
  if (!backend.ok()) return backend.status();
  std::unique_ptr<SubmapStore> store(new SubmapStore(std::move(*backend)));
  // Not shared yet: the lock only satisfies the analysis.
  absl::MutexLock lock(&store->mutex_);
  absl::StatusOr<StoreState> state = store->backend_->Load();
  if (!state.ok()) return state.status();
  absl::StatusOr<Caches> caches = store->CachesOf(*state);
  if (!caches.ok()) return caches.status();
  store->caches_ = std::move(*caches);
  return store;
}

SubmapStore::SubmapStore(std::unique_ptr<StoreBackend> backend)
    : location_(backend->location()), backend_(std::move(backend)) {}

SubmapStore::~SubmapStore() = default;

absl::StatusOr<SubmapStore::Caches> SubmapStore::CachesOf(const StoreState& state) const {
  Caches c;
  for (const auto& [id, name] : state.robots) {
    if (id != int64_t(c.robot_names.size())) {
      return absl::DataLossError(absl::StrCat(location_, ": robot ids are not dense (id ", id,
                                              " at position ", c.robot_names.size(), ")"));
    }
    c.robot_names.push_back(name);
    c.robot_ids[name] = int32_t(id);
  }
  c.next_index.assign(c.robot_names.size(), 0);
  for (const StoreState::Indices& i : state.indices) {  // a quarantined submap keeps its index
    if (i.robot < 0 || i.robot >= int64_t(c.next_index.size()) || i.max_index != i.rows - 1) {
      return absl::DataLossError(absl::StrCat(location_, ": submaps of robot ", i.robot,
                                              " are not dense (", i.rows, " rows, max index ",
                                              i.max_index, ")"));
    }
    c.next_index[size_t(i.robot)] = i.rows;
  }
  c.submap_count = state.submaps;
  c.next_seq = state.next_seq;
  return c;
}

absl::Status SubmapStore::Ready() const {
  if (!failed_.ok()) return failed_;
  absl::StatusOr<bool> reconnected = backend_->Reconnect();
  if (!reconnected.ok()) return reconnected.status();
  if (!*reconnected) return absl::OkStatus();
  absl::StatusOr<StoreState> state = backend_->Load();
  if (!state.ok()) return state.status();
  absl::StatusOr<Caches> now = CachesOf(*state);
  if (!now.ok() || !(*now == caches_)) {
    failed_ = absl::FailedPreconditionError(absl::StrCat(
        location_, ": the store changed while the connection to it was lost (another writer, "
                   "or a commit whose answer was lost): restart adit-server to restore from it"));
    return failed_;
  }
  return absl::OkStatus();
}

absl::StatusOr<int32_t> SubmapStore::GetOrCreateRobot(const std::string& name) {
  absl::MutexLock lock(&mutex_);
  if (auto it = caches_.robot_ids.find(name); it != caches_.robot_ids.end()) return it->second;
  if (absl::Status s = Ready(); !s.ok()) return s;
  const int32_t id = int32_t(caches_.robot_names.size());
  if (absl::Status s = backend_->InsertRobot(id, name, NowUnixS()); !s.ok()) return s;
  caches_.robot_names.push_back(name);
  caches_.robot_ids[name] = id;
  caches_.next_index.push_back(0);
  return id;
}

std::optional<int32_t> SubmapStore::FindRobot(const std::string& name) const {
  absl::MutexLock lock(&mutex_);
  if (auto it = caches_.robot_ids.find(name); it != caches_.robot_ids.end()) return it->second;
  return std::nullopt;
}

std::optional<std::string> SubmapStore::RobotName(int32_t id) const {
  absl::MutexLock lock(&mutex_);
  if (id < 0 || id >= int32_t(caches_.robot_names.size())) return std::nullopt;
  return caches_.robot_names[size_t(id)];
}

std::vector<StoredRobot> SubmapStore::Robots() const {
  absl::MutexLock lock(&mutex_);
  std::vector<StoredRobot> out;
  for (size_t i = 0; i < caches_.robot_names.size(); ++i) {
    out.push_back({int32_t(i), caches_.robot_names[i], caches_.next_index[i]});
  }
  return out;
}

int64_t SubmapStore::NextIndex(int32_t robot) const {
  absl::MutexLock lock(&mutex_);
  if (robot < 0 || robot >= int32_t(caches_.next_index.size())) return 0;
  return caches_.next_index[size_t(robot)];
}

int64_t SubmapStore::submap_count() const {
  absl::MutexLock lock(&mutex_);
  return caches_.submap_count;
}

absl::Status SubmapStore::CheckBlob(int32_t robot, int64_t index, const StoredBlob& blob) const {
  if (!blob.crc32 || *blob.crc32 == Crc32(blob.bytes)) return absl::OkStatus();
  return absl::DataLossError(absl::StrCat(location_, ": stored submap ", robot, "/", index,
                                          ": checksum mismatch (the stored bytes are damaged)"));
}

absl::StatusOr<PutResult> SubmapStore::PutSubmap(int32_t robot, int64_t index,
                                                 const std::string& bytes) {
  absl::MutexLock lock(&mutex_);
  return PutSubmapLocked(robot, index, bytes);
}

absl::StatusOr<PutResult> SubmapStore::PutSubmapLocked(int32_t robot, int64_t index,
                                                       const std::string& bytes) {
  if (robot < 0 || robot >= int32_t(caches_.next_index.size())) {
    return absl::NotFoundError(absl::StrCat("robot id ", robot, ": unknown"));
  }
  if (absl::Status s = Ready(); !s.ok()) return s;
  int64_t& next = caches_.next_index[size_t(robot)];
  if (index < next) {
    absl::StatusOr<std::optional<StoredBlob>> stored = backend_->GetSubmap(robot, index);
    if (!stored.ok()) return stored.status();
    if (!stored->has_value()) {
      absl::StatusOr<bool> quarantined = backend_->IsQuarantined(robot, index);
      if (!quarantined.ok()) return quarantined.status();
      if (*quarantined) {
        return absl::FailedPreconditionError(absl::StrCat(
            "submap ", caches_.robot_names[size_t(robot)], "/", index,
            " is quarantined (its stored copy was damaged; docs/operations.md \"Salvage\")"));
      }
      return absl::InternalError(
          absl::StrCat(location_, ": reading submap ", robot, "/", index, ": missing"));
    }
    if (absl::Status s = CheckBlob(robot, index, **stored); !s.ok()) return s;
    return PutResult{(*stored)->bytes == bytes ? PutOutcome::kDuplicate : PutOutcome::kConflict,
                     next};
  }
  if (index > next) return PutResult{PutOutcome::kOutOfOrder, next};
  const SubmapRow row{robot, index, caches_.next_seq, &bytes, Crc32(bytes), NowUnixS()};
  if (absl::Status s = backend_->InsertSubmap(row, nullptr); !s.ok()) return s;
  ++caches_.next_seq;
  ++next;
  ++caches_.submap_count;
  return PutResult{PutOutcome::kStored, next};
}

absl::StatusOr<std::pair<int32_t, PutResult>> SubmapStore::PutFirstSubmap(
    const std::string& name, const std::string& bytes) {
  absl::MutexLock lock(&mutex_);
  if (auto it = caches_.robot_ids.find(name); it != caches_.robot_ids.end()) {
    absl::StatusOr<PutResult> put = PutSubmapLocked(it->second, 0, bytes);
    if (!put.ok()) return put.status();
    return std::pair{it->second, *put};
  }
  if (absl::Status s = Ready(); !s.ok()) return s;
  // The robot and its first submap in one transaction: a refused write (a full disk) leaves
  // no robot without submaps behind.
  const int32_t id = int32_t(caches_.robot_names.size());
  const SubmapRow row{id, 0, caches_.next_seq, &bytes, Crc32(bytes), NowUnixS()};
  if (absl::Status s = backend_->InsertSubmap(row, &name); !s.ok()) return s;
  caches_.robot_names.push_back(name);
  caches_.robot_ids[name] = id;
  caches_.next_index.push_back(1);
  ++caches_.next_seq;
  ++caches_.submap_count;
  return std::pair{id, PutResult{PutOutcome::kStored, 1}};
}

absl::StatusOr<std::string> SubmapStore::GetSubmapBytes(int32_t robot, int64_t index) const {
  absl::MutexLock lock(&mutex_);
  if (absl::Status s = Ready(); !s.ok()) return s;
  absl::StatusOr<std::optional<StoredBlob>> stored = backend_->GetSubmap(robot, index);
  if (!stored.ok()) return stored.status();
  if (!stored->has_value()) {
    return absl::NotFoundError(absl::StrCat("submap ", robot, "/", index, " is not stored"));
  }
  if (absl::Status s = CheckBlob(robot, index, **stored); !s.ok()) return s;
  return std::move((*stored)->bytes);
}

absl::Status SubmapStore::ForEachSubmap(
    const std::function<absl::Status(int32_t, int64_t, const std::string&)>& fn,
    std::vector<DamagedSubmap>* damaged) const {
  absl::MutexLock lock(&mutex_);
  if (absl::Status s = Ready(); !s.ok()) return s;
  return backend_->ForEachSubmap(
      [&](int32_t robot, int64_t index, StoredBlob& blob) -> absl::Status {
        if (absl::Status s = CheckBlob(robot, index, blob); !s.ok()) {
          if (damaged == nullptr) return s;
          damaged->push_back({robot, index, "checksum mismatch (the stored bytes are damaged)"});
          return absl::OkStatus();
        }
        return fn(robot, index, blob.bytes);
      });
}

absl::Status SubmapStore::Quarantine(const std::vector<DamagedSubmap>& damaged) {
  if (damaged.empty()) return absl::OkStatus();
  absl::MutexLock lock(&mutex_);
  if (absl::Status s = Ready(); !s.ok()) return s;
  if (absl::Status s = backend_->Quarantine(damaged, NowUnixS()); !s.ok()) return s;
  caches_.submap_count -= int64_t(damaged.size());
  return absl::OkStatus();
}

absl::StatusOr<std::vector<DamagedSubmap>> SubmapStore::Quarantined() const {
  absl::MutexLock lock(&mutex_);
  if (absl::Status s = Ready(); !s.ok()) return s;
  return backend_->Quarantined();
}

absl::Status SubmapStore::PutConstraints(const std::vector<backend::Constraint>& constraints,
                                         std::optional<std::pair<int32_t, int64_t>> decided) {
  if (constraints.empty() && !decided) return absl::OkStatus();
  absl::MutexLock lock(&mutex_);
  if (absl::Status s = Ready(); !s.ok()) return s;
  return backend_->PutConstraints(constraints, decided, NowUnixS());
}

absl::StatusOr<std::vector<backend::Constraint>> SubmapStore::Constraints() const {
  absl::MutexLock lock(&mutex_);
  if (absl::Status s = Ready(); !s.ok()) return s;
  return backend_->Constraints();
}

std::map<int32_t, int64_t> SubmapStore::DecidedNextIndex() const {
  absl::MutexLock lock(&mutex_);
  if (!Ready().ok()) return {};
  absl::StatusOr<std::map<int32_t, int64_t>> decided = backend_->DecidedNextIndex();
  return decided.ok() ? std::move(*decided) : std::map<int32_t, int64_t>{};
}

}  // namespace adit::server
