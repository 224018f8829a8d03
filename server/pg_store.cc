#include "server/pg_store.h"

#include <libpq-fe.h>

#include <algorithm>
#include <bit>
#include <cstring>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "absl/strings/strip.h"

namespace adit::server {
namespace {

// migrations[v]: schema version v -> v + 1, the versions of server/submap_store.h (the
// SQLite store's, so that one number names one schema). Submap bytes are stored out of line
// uncompressed (STORAGE EXTERNAL): they are mostly compressed grids already, and pglz would
// cost every put its CPU.
const std::vector<const char*> kMigrations = {
    "CREATE TABLE robots(id INTEGER PRIMARY KEY, name TEXT UNIQUE NOT NULL,"
    "  created_unix_s DOUBLE PRECISION NOT NULL);"
    "CREATE TABLE submaps(robot INTEGER NOT NULL REFERENCES robots(id), idx BIGINT NOT NULL,"
    "  seq BIGINT NOT NULL UNIQUE, bytes BYTEA NOT NULL,"
    "  received_unix_s DOUBLE PRECISION NOT NULL, PRIMARY KEY(robot, idx));"
    "ALTER TABLE submaps ALTER COLUMN bytes SET STORAGE EXTERNAL;"
    "CREATE TABLE constraints(id BIGINT PRIMARY KEY, from_robot INTEGER NOT NULL,"
    "  from_idx BIGINT NOT NULL, to_robot INTEGER NOT NULL, to_idx BIGINT NOT NULL,"
    "  type INTEGER NOT NULL, status INTEGER NOT NULL, x_m DOUBLE PRECISION NOT NULL,"
    "  y_m DOUBLE PRECISION NOT NULL, theta_rad DOUBLE PRECISION NOT NULL,"
    "  information BYTEA NOT NULL, updated_unix_s DOUBLE PRECISION NOT NULL);"
    "CREATE TABLE quarantine(robot INTEGER NOT NULL, idx BIGINT NOT NULL, seq BIGINT NOT NULL,"
    "  bytes BYTEA NOT NULL, received_unix_s DOUBLE PRECISION NOT NULL, crc32 BIGINT,"
    "  reason TEXT NOT NULL, quarantined_unix_s DOUBLE PRECISION NOT NULL,"
    "  PRIMARY KEY(robot, idx));"
    "INSERT INTO schema_version(version) VALUES(1);",
    "ALTER TABLE constraints ADD COLUMN level BIGINT NOT NULL DEFAULT -1,"
    "  ADD COLUMN log_likelihood DOUBLE PRECISION NOT NULL DEFAULT 0,"
    "  ADD COLUMN accept_cost DOUBLE PRECISION NOT NULL DEFAULT 0;"
    "CREATE TABLE decided(robot INTEGER PRIMARY KEY, next_index BIGINT NOT NULL);"
    "UPDATE schema_version SET version = 2;",
    "ALTER TABLE submaps ADD COLUMN crc32 BIGINT;"
    "UPDATE schema_version SET version = 3;",
};

// Type OIDs (pg_type.h) of the parameters and results used here.
constexpr Oid kInt2 = 21, kInt4 = 23, kInt8 = 20, kFloat8 = 701, kText = 25, kBytea = 17;

// Network (big-endian) byte order, both ways.
template <typename T>
T BigEndian(T v) {
  if constexpr (std::endian::native == std::endian::little) {
    unsigned char b[sizeof(T)];
    std::memcpy(b, &v, sizeof(T));
    std::reverse(b, b + sizeof(T));
    std::memcpy(&v, b, sizeof(T));
  }
  return v;
}

// Binary-format cells of a result.
int64_t Int(const PGresult* r, int row, int col) {
  const char* p = PQgetvalue(r, row, col);
  switch (PQftype(r, col)) {
    case kInt2: { int16_t v; std::memcpy(&v, p, 2); return BigEndian(v); }
    case kInt4: { int32_t v; std::memcpy(&v, p, 4); return BigEndian(v); }
    default: { int64_t v; std::memcpy(&v, p, 8); return BigEndian(v); }
  }
}
double Double(const PGresult* r, int row, int col) {
  uint64_t bits;
  std::memcpy(&bits, PQgetvalue(r, row, col), 8);
  return std::bit_cast<double>(BigEndian(bits));
}
std::string Bytes(const PGresult* r, int row, int col) {
  return std::string(PQgetvalue(r, row, col), size_t(PQgetlength(r, row, col)));
}
StoredBlob Stored(const PGresult* r, int row, int col) {  // bytes, then crc32
  return {Bytes(r, row, col),
          PQgetisnull(r, row, col + 1) ? std::nullopt : std::optional(Int(r, row, col + 1))};
}

void IgnoreNotice(void*, const char*) {}

}  // namespace

// Parameters in binary format.
class PostgresBackend::Params {
 public:
  Params& Int4(int32_t v) { return Add(kInt4, BigEndian(v)); }
  Params& Int8(int64_t v) { return Add(kInt8, BigEndian(v)); }
  Params& Float8(double v) { return Add(kFloat8, BigEndian(std::bit_cast<uint64_t>(v))); }
  Params& Text(const std::string& v) { return Raw(kText, v); }
  Params& Bytea(const std::string& v) { return Raw(kBytea, v); }

  int size() const { return int(types_.size()); }
  const Oid* types() const { return types_.data(); }
  const int* lengths() const { return lengths_.data(); }
  const int* formats() const { return formats_.data(); }
  // Valid until the next Add.
  std::vector<const char*> values() const {
    std::vector<const char*> out;
    for (size_t i = 0; i < types_.size(); ++i) {
      out.push_back(external_[i] ? external_[i] : owned_[i].data());
    }
    return out;
  }

 private:
  template <typename T>
  Params& Add(Oid type, T v) {
    owned_.emplace_back(reinterpret_cast<const char*>(&v), sizeof(v));
    external_.push_back(nullptr);
    return Push(type, int(sizeof(v)));
  }
  Params& Raw(Oid type, const std::string& v) {  // not copied: v outlives the query
    owned_.emplace_back();
    external_.push_back(v.empty() ? "" : v.data());
    return Push(type, int(v.size()));
  }
  Params& Push(Oid type, int length) {
    types_.push_back(type);
    lengths_.push_back(length);
    formats_.push_back(1);
    return *this;
  }

  std::vector<Oid> types_;
  std::vector<int> lengths_, formats_;
  std::vector<std::string> owned_;
  std::vector<const char*> external_;
};

void PostgresBackend::ResultFree::operator()(pg_result* result) const { PQclear(result); }

std::string RedactPostgresUri(const std::string& uri) {
  std::string out = uri;
  const size_t scheme = out.find("://");
  if (scheme != std::string::npos) {
    const size_t start = scheme + 3;
    const size_t end = std::min(out.find_first_of("/?", start), out.size());
    const size_t at = out.rfind('@', end == 0 ? 0 : end - 1);
    if (at != std::string::npos && at >= start) {
      const size_t colon = out.find(':', start);
      if (colon != std::string::npos && colon < at) out.erase(colon, at - colon);
    }
  }
  const size_t query = out.find('?');
  if (query == std::string::npos) return out;
  std::vector<std::string> kept;
  for (absl::string_view p : absl::StrSplit(absl::string_view(out).substr(query + 1), '&')) {
    if (!absl::StartsWith(p, "password=")) kept.emplace_back(p);
  }
  return absl::StrCat(out.substr(0, query), kept.empty() ? "" : "?", absl::StrJoin(kept, "&"));
}

absl::StatusOr<std::unique_ptr<StoreBackend>> PostgresBackend::Open(const std::string& uri) {
  const std::string location = RedactPostgresUri(uri);
  if (!absl::StartsWith(uri, "postgresql://") && !absl::StartsWith(uri, "postgres://")) {
    return absl::InvalidArgumentError(absl::StrCat(
        "--store: expected a postgresql:// URI (postgresql://USER@HOST:PORT/DATABASE), got '",
        location, "'"));
  }
  // Our connect_timeout first: a value in the URI overrides it.
  const char* keys[] = {"connect_timeout", "fallback_application_name", "dbname", nullptr};
  const char* values[] = {"10", "adit-server", uri.c_str(), nullptr};
  PGconn* conn = PQconnectdbParams(keys, values, /*expand_dbname=*/1);
  if (conn == nullptr) {
    return absl::UnavailableError(absl::StrCat(location, ": cannot connect: out of memory"));
  }
  std::unique_ptr<PostgresBackend> store(new PostgresBackend(location, conn));
  if (PQstatus(conn) != CONNECTION_OK) {
    return absl::UnavailableError(absl::StrCat(location, ": cannot connect: ",
                                               absl::StripAsciiWhitespace(PQerrorMessage(conn))));
  }
  PQsetNoticeProcessor(conn, IgnoreNotice, nullptr);
  if (absl::Status s = store->StartSession(); !s.ok()) return s;
  if (absl::Status s = store->Migrate(); !s.ok()) return s;
  return store;
}

PostgresBackend::PostgresBackend(std::string location, pg_conn* conn)
    : location_(std::move(location)), conn_(conn) {}

PostgresBackend::~PostgresBackend() {
  // At once: the session would release it only once its backend has seen the connection end.
  if (PQstatus(conn_) == CONNECTION_OK) {
    Exec("releasing the store's advisory lock", "SELECT pg_advisory_unlock_all()").IgnoreError();
  }
  PQfinish(conn_);
}

absl::Status PostgresBackend::Error(const std::string& what, const pg_result* result) {
  const char* reason = result ? PQresultErrorMessage(result) : PQerrorMessage(conn_);
  const std::string message =
      absl::StrCat(location_, ": ", what, ": ", absl::StripAsciiWhitespace(reason));
  // libpq's own errors (the connection) carry no SQLSTATE; the server's shutdown and
  // connection errors are classes 57P and 08.
  const char* state = result ? PQresultErrorField(result, PG_DIAG_SQLSTATE) : nullptr;
  if (PQstatus(conn_) == CONNECTION_BAD || state == nullptr || absl::StartsWith(state, "08") ||
      absl::StartsWith(state, "57P")) {
    lost_ = true;
    return absl::UnavailableError(message);
  }
  return absl::InternalError(message);
}

absl::StatusOr<PostgresBackend::Result> PostgresBackend::Query(const std::string& what,
                                                               const char* sql,
                                                               const Params* params) {
  const std::vector<const char*> values = params ? params->values() : std::vector<const char*>();
  Result r(PQexecParams(conn_, sql, params ? params->size() : 0, params ? params->types() : nullptr,
                        values.data(), params ? params->lengths() : nullptr,
                        params ? params->formats() : nullptr, /*resultFormat=*/1));
  const ExecStatusType status = r ? PQresultStatus(r.get()) : PGRES_FATAL_ERROR;
  if (status != PGRES_TUPLES_OK && status != PGRES_COMMAND_OK) {
    return Error(what, r.get());
  }
  return r;
}

absl::Status PostgresBackend::Exec(const std::string& what, const char* sql,
                                   const Params* params) {
  if (params != nullptr) return Query(what, sql, params).status();
  Result r(PQexec(conn_, sql));  // several statements
  const ExecStatusType status = r ? PQresultStatus(r.get()) : PGRES_FATAL_ERROR;
  if (status != PGRES_TUPLES_OK && status != PGRES_COMMAND_OK) {
    return Error(what, r.get());
  }
  return absl::OkStatus();
}

absl::Status PostgresBackend::Transaction(const std::function<absl::Status()>& body) {
  if (absl::Status s = Exec("BEGIN", "BEGIN"); !s.ok()) return s;
  absl::Status s = body();
  // COMMIT returns once the transaction's WAL is flushed (synchronous_commit=on).
  if (s.ok()) s = Exec("COMMIT", "COMMIT");
  if (!s.ok() && PQstatus(conn_) == CONNECTION_OK) Exec("ROLLBACK", "ROLLBACK").IgnoreError();
  return s;
}

absl::Status PostgresBackend::StartSession() {
  // The ack's durability must not depend on the server's default; notices (IF NOT EXISTS)
  // are not errors. The lock is waited for a little: the session of a server that just died
  // ends when PostgreSQL notices its connection closed.
  if (absl::Status s = Exec("configuring the session",
                            "SET synchronous_commit TO on; SET client_min_messages TO warning;"
                            "SET lock_timeout TO '500ms'");
      !s.ok()) {
    return s;
  }
  Params key;
  key.Int8(kAdvisoryLockKey);
  const std::vector<const char*> values = key.values();
  Result lock(PQexecParams(conn_, "SELECT pg_advisory_lock($1)", 1, key.types(), values.data(),
                           key.lengths(), key.formats(), 1));
  if (PQresultStatus(lock.get()) != PGRES_TUPLES_OK) {
    const char* state = PQresultErrorField(lock.get(), PG_DIAG_SQLSTATE);
    if (state != nullptr && std::strcmp(state, "55P03") == 0) {  // lock_not_available
      return absl::FailedPreconditionError(absl::StrCat(
          location_, ": the database is in use by another adit-server (advisory lock ",
          kAdvisoryLockKey, " held)"));
    }
    return Error("taking the store's advisory lock", lock.get());
  }
  return Exec("configuring the session", "SET lock_timeout TO 0");
}

absl::Status PostgresBackend::Migrate() {
  return Transaction([&]() -> absl::Status {
    if (absl::Status s = Exec("creating schema_version",
                              "CREATE TABLE IF NOT EXISTS schema_version(version INTEGER NOT NULL)");
        !s.ok()) {
      return s;
    }
    absl::StatusOr<Result> read = Query("reading schema_version", "SELECT version FROM schema_version");
    if (!read.ok()) return read.status();
    const int64_t version = PQntuples(read->get()) > 0 ? Int(read->get(), 0, 0) : 0;
    absl::StatusOr<std::vector<const char*>> pending =
        PendingMigrations(version, kMigrations, location_);
    if (!pending.ok()) return pending.status();
    for (size_t i = 0; i < pending->size(); ++i) {
      const std::string what = absl::StrCat("upgrading the schema to version ", version + 1 + i);
      if (absl::Status s = Exec(what, (*pending)[i]); !s.ok()) return s;
    }
    return absl::OkStatus();
  });
}

absl::StatusOr<bool> PostgresBackend::Reconnect() {
  if (!lost_ && PQstatus(conn_) == CONNECTION_OK) return false;
  PQreset(conn_);
  if (PQstatus(conn_) != CONNECTION_OK) {
    return absl::UnavailableError(absl::StrCat(location_, ": connection lost: ",
                                               absl::StripAsciiWhitespace(PQerrorMessage(conn_))));
  }
  lost_ = false;
  if (absl::Status s = StartSession(); !s.ok()) return s;
  return true;
}

absl::StatusOr<StoreState> PostgresBackend::Load() {
  StoreState state;
  absl::StatusOr<Result> robots = Query("reading robots", "SELECT id, name FROM robots ORDER BY id");
  if (!robots.ok()) return robots.status();
  for (int i = 0; i < PQntuples(robots->get()); ++i) {
    state.robots.emplace_back(Int(robots->get(), i, 0), Bytes(robots->get(), i, 1));
  }
  absl::StatusOr<Result> counts = Query(
      "reading submaps",
      "SELECT robot, COUNT(*), MAX(idx) FROM (SELECT robot, idx FROM submaps "
      "UNION ALL SELECT robot, idx FROM quarantine) AS rows GROUP BY robot ORDER BY robot");
  if (!counts.ok()) return counts.status();
  for (int i = 0; i < PQntuples(counts->get()); ++i) {
    state.indices.push_back(
        {Int(counts->get(), i, 0), Int(counts->get(), i, 1), Int(counts->get(), i, 2)});
  }
  absl::StatusOr<Result> count =
      Query("reading submaps",
            "SELECT (SELECT COUNT(*) FROM submaps), COALESCE(MAX(seq) + 1, 0) FROM "
            "(SELECT seq FROM submaps UNION ALL SELECT seq FROM quarantine) AS rows");
  if (!count.ok()) return count.status();
  state.submaps = Int(count->get(), 0, 0);
  state.next_seq = Int(count->get(), 0, 1);
  return state;
}

absl::Status PostgresBackend::InsertRobot(int32_t id, const std::string& name, double now) {
  return Exec(absl::StrCat("adding robot ", name),
              "INSERT INTO robots(id, name, created_unix_s) VALUES($1, $2, $3)",
              &Params().Int4(id).Text(name).Float8(now));
}

absl::Status PostgresBackend::InsertSubmap(const SubmapRow& row, const std::string* new_robot) {
  const auto insert = [&] {
    // Outside a transaction one statement is one: durable when its result arrives.
    return Exec(absl::StrCat("storing submap ", row.robot, "/", row.index),
                "INSERT INTO submaps(robot, idx, seq, bytes, received_unix_s, crc32)"
                " VALUES($1, $2, $3, $4, $5, $6)",
                &Params()
                     .Int4(row.robot)
                     .Int8(row.index)
                     .Int8(row.seq)
                     .Bytea(*row.bytes)
                     .Float8(row.received_unix_s)
                     .Int8(row.crc32));
  };
  if (new_robot == nullptr) return insert();
  return Transaction([&]() -> absl::Status {
    if (absl::Status s = InsertRobot(row.robot, *new_robot, row.received_unix_s); !s.ok()) {
      return s;
    }
    return insert();
  });
}

absl::StatusOr<std::optional<StoredBlob>> PostgresBackend::GetSubmap(int32_t robot,
                                                                     int64_t index) {
  absl::StatusOr<Result> r =
      Query(absl::StrCat("reading submap ", robot, "/", index),
            "SELECT bytes, crc32 FROM submaps WHERE robot = $1 AND idx = $2",
            &Params().Int4(robot).Int8(index));
  if (!r.ok()) return r.status();
  if (PQntuples(r->get()) == 0) return std::optional<StoredBlob>();
  return std::optional(Stored(r->get(), 0, 0));
}

absl::StatusOr<bool> PostgresBackend::IsQuarantined(int32_t robot, int64_t index) {
  absl::StatusOr<Result> r = Query("reading the quarantine",
                                   "SELECT 1 FROM quarantine WHERE robot = $1 AND idx = $2",
                                   &Params().Int4(robot).Int8(index));
  if (!r.ok()) return r.status();
  return PQntuples(r->get()) > 0;
}

absl::Status PostgresBackend::ForEachSubmap(
    const std::function<absl::Status(int32_t, int64_t, StoredBlob&)>& fn) {
  // Row by row (single-row mode): a large map is never held whole in memory.
  if (!PQsendQueryParams(conn_, "SELECT robot, idx, bytes, crc32 FROM submaps ORDER BY seq", 0,
                         nullptr, nullptr, nullptr, nullptr, /*resultFormat=*/1)) {
    return Error("reading submaps", nullptr);
  }
  absl::Status status;
  if (!PQsetSingleRowMode(conn_)) status = Error("reading submaps in single-row mode", nullptr);
  bool cancelled = false;
  while (Result r{PQgetResult(conn_)}) {
    const ExecStatusType type = PQresultStatus(r.get());
    if (type == PGRES_SINGLE_TUPLE && status.ok()) {
      StoredBlob blob = Stored(r.get(), 0, 2);
      status = fn(int32_t(Int(r.get(), 0, 0)), Int(r.get(), 0, 1), blob);
      if (!status.ok() && !cancelled) {  // stop the server sending the rest
        cancelled = true;
        if (PGcancel* cancel = PQgetCancel(conn_)) {
          char ignored[256];
          PQcancel(cancel, ignored, sizeof(ignored));
          PQfreeCancel(cancel);
        }
      }
    } else if (type != PGRES_SINGLE_TUPLE && type != PGRES_TUPLES_OK && status.ok()) {
      status = Error("reading submaps", r.get());
    }
  }
  return status;
}

absl::Status PostgresBackend::Quarantine(const std::vector<DamagedSubmap>& damaged, double now) {
  return Transaction([&]() -> absl::Status {
    for (const DamagedSubmap& d : damaged) {
      const std::string what = absl::StrCat("quarantining submap ", d.robot, "/", d.index);
      absl::StatusOr<Result> moved = Query(
          what,
          "WITH moved AS (DELETE FROM submaps WHERE robot = $3 AND idx = $4 RETURNING *)"
          " INSERT INTO quarantine(robot, idx, seq, bytes, received_unix_s, crc32, reason,"
          " quarantined_unix_s) SELECT robot, idx, seq, bytes, received_unix_s, crc32, $1, $2"
          " FROM moved",
          &Params().Text(d.reason).Float8(now).Int4(d.robot).Int8(d.index));
      if (!moved.ok()) return moved.status();
      if (std::strcmp(PQcmdTuples(moved->get()), "1") != 0) {
        return absl::InternalError(absl::StrCat(location_, ": ", what, ": not stored"));
      }
    }
    return absl::OkStatus();
  });
}

absl::StatusOr<std::vector<DamagedSubmap>> PostgresBackend::Quarantined() {
  absl::StatusOr<Result> r = Query("reading the quarantine",
                                   "SELECT robot, idx, reason FROM quarantine ORDER BY robot, idx");
  if (!r.ok()) return r.status();
  std::vector<DamagedSubmap> out;
  for (int i = 0; i < PQntuples(r->get()); ++i) {
    out.push_back({int32_t(Int(r->get(), i, 0)), Int(r->get(), i, 1), Bytes(r->get(), i, 2)});
  }
  return out;
}

absl::Status PostgresBackend::PutConstraints(const std::vector<backend::Constraint>& constraints,
                                             std::optional<std::pair<int32_t, int64_t>> decided,
                                             double now) {
  return Transaction([&]() -> absl::Status {
    for (const backend::Constraint& c : constraints) {
      const std::string info = EncodeInformation(c);
      Params params;
      params.Int8(c.id.value).Int4(c.from.robot).Int8(c.from.index).Int4(c.to.robot);
      params.Int8(c.to.index).Int4(int32_t(c.type)).Int4(int32_t(c.status));
      params.Float8(c.from_to.x()).Float8(c.from_to.y()).Float8(c.from_to.theta());
      params.Bytea(info).Float8(now).Int8(c.level).Float8(c.log_likelihood);
      params.Float8(c.accept_cost);
      if (absl::Status s = Exec(
              "storing constraint",
              "INSERT INTO constraints(id, from_robot, from_idx, to_robot, to_idx, type, status,"
              " x_m, y_m, theta_rad, information, updated_unix_s, level, log_likelihood,"
              " accept_cost) VALUES($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12, $13, $14,"
              " $15) ON CONFLICT (id) DO UPDATE SET from_robot = EXCLUDED.from_robot,"
              " from_idx = EXCLUDED.from_idx, to_robot = EXCLUDED.to_robot,"
              " to_idx = EXCLUDED.to_idx, type = EXCLUDED.type, status = EXCLUDED.status,"
              " x_m = EXCLUDED.x_m, y_m = EXCLUDED.y_m, theta_rad = EXCLUDED.theta_rad,"
              " information = EXCLUDED.information, updated_unix_s = EXCLUDED.updated_unix_s,"
              " level = EXCLUDED.level, log_likelihood = EXCLUDED.log_likelihood,"
              " accept_cost = EXCLUDED.accept_cost",
              &params);
          !s.ok()) {
        return s;
      }
    }
    if (!decided) return absl::OkStatus();
    return Exec("storing the decided submaps",
                "INSERT INTO decided(robot, next_index) VALUES($1, $2)"
                " ON CONFLICT (robot) DO UPDATE SET next_index = EXCLUDED.next_index",
                &Params().Int4(decided->first).Int8(decided->second));
  });
}

absl::StatusOr<std::vector<backend::Constraint>> PostgresBackend::Constraints() {
  absl::StatusOr<Result> r =
      Query("reading constraints",
            "SELECT id, from_robot, from_idx, to_robot, to_idx, type, status, x_m, y_m,"
            " theta_rad, information, level, log_likelihood, accept_cost FROM constraints"
            " ORDER BY id");
  if (!r.ok()) return r.status();
  const PGresult* rows = r->get();
  std::vector<backend::Constraint> out;
  for (int i = 0; i < PQntuples(rows); ++i) {
    backend::Constraint c;
    c.id.value = Int(rows, i, 0);
    c.from = {int32_t(Int(rows, i, 1)), Int(rows, i, 2)};
    c.to = {int32_t(Int(rows, i, 3)), Int(rows, i, 4)};
    c.type = backend::ConstraintType(Int(rows, i, 5));
    c.status = backend::ConstraintStatus(Int(rows, i, 6));
    c.from_to = core::Pose2(Double(rows, i, 7), Double(rows, i, 8), Double(rows, i, 9));
    if (absl::Status s = DecodeInformation(Bytes(rows, i, 10), location_, &c); !s.ok()) return s;
    c.level = Int(rows, i, 11);
    c.log_likelihood = Double(rows, i, 12);
    c.accept_cost = Double(rows, i, 13);
    out.push_back(c);
  }
  return out;
}

absl::StatusOr<std::map<int32_t, int64_t>> PostgresBackend::DecidedNextIndex() {
  absl::StatusOr<Result> r =
      Query("reading the decided submaps", "SELECT robot, next_index FROM decided");
  if (!r.ok()) return r.status();
  std::map<int32_t, int64_t> out;
  for (int i = 0; i < PQntuples(r->get()); ++i) {
    out[int32_t(Int(r->get(), i, 0))] = Int(r->get(), i, 1);
  }
  return out;
}

}  // namespace adit::server
