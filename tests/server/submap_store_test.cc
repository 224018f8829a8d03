// The store's test suite, run against both backends (the parameterised StoreTest: SQLite in a
// temporary directory, PostgreSQL in a database of its own on the test binary's server,
// testing/postgres_fixture.h), then the tests of one backend (SqliteStoreTest,
// PostgresStoreTest).
#include "server/submap_store.h"

#include <fstream>

#include <sqlite3.h>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "absl/strings/str_cat.h"
#include "server/pg_store.h"
#include "tests/server/test_util.h"
#include "testing/postgres_fixture.h"

namespace adit::server {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;
using testing::TempDir;

// Runs SQL on an SQLite file through a connection of its own (the store closed).
void ExecSql(const std::string& path, const std::string& sql) {
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  EXPECT_EQ(sqlite3_exec(db, sql.c_str(), nullptr, nullptr, nullptr), SQLITE_OK)
      << sqlite3_errmsg(db);
  sqlite3_close(db);
}

// The database name of a URI postgresql:///NAME?...
std::string DatabaseOf(const std::string& uri) {
  const size_t start = uri.find(":///") + 4;
  return uri.substr(start, uri.find('?') - start);
}

// A database of its own on the test binary's PostgreSQL server.
void NewPostgresDatabase(bench::PostgresServer** server, std::string* uri) {
  absl::StatusOr<bench::PostgresServer*> shared = bench::SharedPostgres();
  ASSERT_TRUE(shared.ok()) << shared.status();
  absl::StatusOr<std::string> created = (*shared)->CreateDatabase();
  ASSERT_TRUE(created.ok()) << created.status();
  *server = *shared;
  *uri = *created;
}

// Where a test's store lives, and the SQL dialect to reach its database behind its back.
class StoreKind {
 public:
  virtual ~StoreKind() = default;
  virtual absl::StatusOr<std::unique_ptr<SubmapStore>> Open() = 0;
  virtual std::string location() const = 0;  // what errors name
  virtual void Exec(const std::string& sql) = 0;
  virtual std::string Blob(const std::string& hex) const = 0;  // a blob literal
  virtual std::string FailEverySubmapInsert() const = 0;       // a trigger, as a full disk
  virtual std::string Version1Schema() const = 0;  // tables as version 1 made them
};

class SqliteKind : public StoreKind {
 public:
  absl::StatusOr<std::unique_ptr<SubmapStore>> Open() override {
    return SubmapStore::Open(dir_.path());
  }
  std::string location() const override { return dir_.file("adit.sqlite3"); }
  void Exec(const std::string& sql) override { ExecSql(location(), sql); }
  std::string Blob(const std::string& hex) const override { return absl::StrCat("x'", hex, "'"); }
  std::string FailEverySubmapInsert() const override {
    return "CREATE TRIGGER full BEFORE INSERT ON submaps BEGIN"
           " SELECT RAISE(ABORT, 'database or disk is full'); END;";
  }
  std::string Version1Schema() const override {
    return "CREATE TABLE schema_version(version INTEGER NOT NULL);"
           "INSERT INTO schema_version(version) VALUES(1);"
           "CREATE TABLE robots(id INTEGER PRIMARY KEY, name TEXT UNIQUE NOT NULL,"
           " created_unix_s REAL NOT NULL);"
           "CREATE TABLE submaps(robot INTEGER NOT NULL REFERENCES robots(id),"
           " idx INTEGER NOT NULL, seq INTEGER NOT NULL UNIQUE, bytes BLOB NOT NULL,"
           " received_unix_s REAL NOT NULL, PRIMARY KEY(robot, idx));"
           "CREATE TABLE constraints(id INTEGER PRIMARY KEY, from_robot INTEGER NOT NULL,"
           " from_idx INTEGER NOT NULL, to_robot INTEGER NOT NULL, to_idx INTEGER NOT NULL,"
           " type INTEGER NOT NULL, status INTEGER NOT NULL, x_m REAL NOT NULL,"
           " y_m REAL NOT NULL, theta_rad REAL NOT NULL, information BLOB NOT NULL,"
           " updated_unix_s REAL NOT NULL);";
  }

 private:
  TempDir dir_;
};

class PostgresKind : public StoreKind {
 public:
  PostgresKind(bench::PostgresServer* server, std::string uri)
      : server_(server), uri_(std::move(uri)) {}
  absl::StatusOr<std::unique_ptr<SubmapStore>> Open() override {
    return SubmapStore::OpenPostgres(uri_);
  }
  std::string location() const override { return uri_; }
  void Exec(const std::string& sql) override {
    const absl::Status s = server_->Exec(DatabaseOf(uri_), sql);
    EXPECT_TRUE(s.ok()) << s;
  }
  std::string Blob(const std::string& hex) const override {
    return absl::StrCat("'\\x", hex, "'::bytea");
  }
  std::string FailEverySubmapInsert() const override {
    return "CREATE FUNCTION full_disk() RETURNS trigger AS $$ BEGIN"
           " RAISE EXCEPTION 'database or disk is full'; END $$ LANGUAGE plpgsql;"
           "CREATE TRIGGER full_disk BEFORE INSERT ON submaps FOR EACH ROW"
           " EXECUTE FUNCTION full_disk();";
  }
  std::string Version1Schema() const override {
    return "CREATE TABLE schema_version(version INTEGER NOT NULL);"
           "INSERT INTO schema_version(version) VALUES(1);"
           "CREATE TABLE robots(id INTEGER PRIMARY KEY, name TEXT UNIQUE NOT NULL,"
           " created_unix_s DOUBLE PRECISION NOT NULL);"
           "CREATE TABLE submaps(robot INTEGER NOT NULL REFERENCES robots(id),"
           " idx BIGINT NOT NULL, seq BIGINT NOT NULL UNIQUE, bytes BYTEA NOT NULL,"
           " received_unix_s DOUBLE PRECISION NOT NULL, PRIMARY KEY(robot, idx));"
           "CREATE TABLE constraints(id BIGINT PRIMARY KEY, from_robot INTEGER NOT NULL,"
           " from_idx BIGINT NOT NULL, to_robot INTEGER NOT NULL, to_idx BIGINT NOT NULL,"
           " type INTEGER NOT NULL, status INTEGER NOT NULL, x_m DOUBLE PRECISION NOT NULL,"
           " y_m DOUBLE PRECISION NOT NULL, theta_rad DOUBLE PRECISION NOT NULL,"
           " information BYTEA NOT NULL, updated_unix_s DOUBLE PRECISION NOT NULL);"
           "CREATE TABLE quarantine(robot INTEGER NOT NULL, idx BIGINT NOT NULL,"
           " seq BIGINT NOT NULL, bytes BYTEA NOT NULL, received_unix_s DOUBLE PRECISION NOT NULL,"
           " crc32 BIGINT, reason TEXT NOT NULL, quarantined_unix_s DOUBLE PRECISION NOT NULL,"
           " PRIMARY KEY(robot, idx));";
  }

 private:
  bench::PostgresServer* server_;
  std::string uri_;
};

// The suite of both backends: GetParam() is "Sqlite" or "Postgres".
class StoreTest : public ::testing::TestWithParam<std::string> {
 protected:
  void SetUp() override {
    if (GetParam() == "Sqlite") {
      kind_ = std::make_unique<SqliteKind>();
      return;
    }
    bench::PostgresServer* server = nullptr;
    std::string uri;
    NewPostgresDatabase(&server, &uri);
    if (!HasFatalFailure()) kind_ = std::make_unique<PostgresKind>(server, uri);
  }
  absl::StatusOr<std::unique_ptr<SubmapStore>> Open() { return kind_->Open(); }
  StoreKind& kind() { return *kind_; }

 private:
  std::unique_ptr<StoreKind> kind_;
};

INSTANTIATE_TEST_SUITE_P(Backends, StoreTest, ::testing::Values("Sqlite", "Postgres"),
                         [](const auto& info) { return info.param; });

TEST_P(StoreTest, StoresAndRestoresRobotsSubmapsAndConstraintsAfterReopen) {
  {
    auto store = Open();
    ASSERT_TRUE(store.ok()) << store.status();
    auto alpha = (*store)->GetOrCreateRobot("alpha");
    auto beta = (*store)->GetOrCreateRobot("beta");
    ASSERT_TRUE(alpha.ok() && beta.ok());
    EXPECT_EQ(*alpha, 0);
    EXPECT_EQ(*beta, 1);
    EXPECT_EQ(*(*store)->GetOrCreateRobot("alpha"), 0);  // existing
    for (int i = 0; i < 3; ++i) {
      auto r = (*store)->PutSubmap(0, i, "alpha-" + std::to_string(i));
      ASSERT_TRUE(r.ok());
      EXPECT_EQ(r->outcome, PutOutcome::kStored);
      EXPECT_EQ(r->next_index, i + 1);
    }
    ASSERT_EQ((*store)->PutSubmap(1, 0, std::string("beta\0zero", 9))->outcome,
              PutOutcome::kStored);
    backend::Constraint c;
    c.id.value = 7;
    c.from = {0, 2};
    c.to = {1, 0};
    c.from_to = core::Pose2(1.0, -2.0, 0.5);
    c.information << 10, 1, 0, 1, 20, 0, 0, 0, 30;
    c.type = backend::ConstraintType::kInterRobot;
    c.status = backend::ConstraintStatus::kCandidate;
    c.level = 3;
    c.log_likelihood = -1.5;
    c.accept_cost = 12.25;
    // The constraints and "robot 0 decided below index 3" in one transaction.
    ASSERT_TRUE((*store)->PutConstraints({c}, std::make_pair(0, int64_t{3})).ok());
    ASSERT_TRUE((*store)->PutConstraints({}, std::make_pair(1, int64_t{1})).ok());
  }  // closed without any explicit flush: every write was already committed
  auto store = Open();
  ASSERT_TRUE(store.ok()) << store.status();
  const auto robots = (*store)->Robots();
  ASSERT_EQ(robots.size(), 2u);
  EXPECT_EQ(robots[0].name, "alpha");
  EXPECT_EQ(robots[0].submaps, 3);
  EXPECT_EQ(robots[1].name, "beta");
  EXPECT_EQ(robots[1].submaps, 1);
  EXPECT_EQ((*store)->submap_count(), 4);
  EXPECT_EQ((*store)->NextIndex(0), 3);
  EXPECT_EQ((*store)->NextIndex(5), 0);
  EXPECT_EQ(*(*store)->FindRobot("beta"), 1);
  EXPECT_FALSE((*store)->FindRobot("gamma").has_value());
  EXPECT_EQ(*(*store)->RobotName(0), "alpha");
  EXPECT_EQ(*(*store)->GetSubmapBytes(1, 0), std::string("beta\0zero", 9));
  EXPECT_TRUE(absl::IsNotFound((*store)->GetSubmapBytes(0, 3).status()));

  std::vector<std::string> order;
  ASSERT_TRUE((*store)
                  ->ForEachSubmap([&](int32_t robot, int64_t index, const std::string& bytes) {
                    order.push_back(std::to_string(robot) + "/" + std::to_string(index) + "=" +
                                    bytes.substr(0, 7));
                    return absl::OkStatus();
                  })
                  .ok());
  EXPECT_THAT(order, ::testing::ElementsAre("0/0=alpha-0", "0/1=alpha-1", "0/2=alpha-2",
                                            std::string("1/0=beta\0ze", 11)));

  auto constraints = (*store)->Constraints();
  ASSERT_TRUE(constraints.ok());
  ASSERT_EQ(constraints->size(), 1u);
  const auto& c = (*constraints)[0];
  EXPECT_EQ(c.id.value, 7);
  EXPECT_EQ(c.from, (core::SubmapId{0, 2}));
  EXPECT_EQ(c.to, (core::SubmapId{1, 0}));
  EXPECT_DOUBLE_EQ(c.from_to.theta(), 0.5);
  EXPECT_EQ(c.information(1, 1), 20);
  EXPECT_EQ(c.type, backend::ConstraintType::kInterRobot);
  EXPECT_EQ(c.status, backend::ConstraintStatus::kCandidate);
  EXPECT_EQ(c.level, 3);
  EXPECT_EQ(c.log_likelihood, -1.5);
  EXPECT_EQ(c.accept_cost, 12.25);
  EXPECT_THAT((*store)->DecidedNextIndex(),
              ::testing::ElementsAre(::testing::Pair(0, 3), ::testing::Pair(1, 1)));
}

TEST_P(StoreTest, UpgradesAVersion1StoreInPlace) {
  // A store as version 1 wrote it: no decision columns, no decided table.
  kind().Exec(kind().Version1Schema() +
              "INSERT INTO robots VALUES(0, 'alpha', 0);"
              "INSERT INTO submaps VALUES(0, 0, 0, " + kind().Blob("00") + ", 0);"
              "INSERT INTO constraints VALUES(5, 0, 0, 0, 0, 1, 0, 1, 2, 0.5, " +
              kind().Blob(std::string(144, '0')) + ", 0);");
  for (int open = 0; open < 2; ++open) {  // upgraded once, then opened as version 3
    auto store = Open();
    ASSERT_TRUE(store.ok()) << store.status();
    EXPECT_EQ((*store)->submap_count(), 1 + open);
    EXPECT_EQ(*(*store)->GetSubmapBytes(0, 0), std::string(1, '\0'));
    auto constraints = (*store)->Constraints();
    ASSERT_TRUE(constraints.ok()) << constraints.status();
    ASSERT_EQ(constraints->size(), 1u);
    EXPECT_EQ((*constraints)[0].id.value, 5);
    EXPECT_EQ((*constraints)[0].level, -1);  // not a recorded decision: searched again
    EXPECT_TRUE((*store)->DecidedNextIndex().empty());
    // Version 3's checksums from now on.
    ASSERT_EQ((*store)->PutSubmap(0, 1, "more")->outcome,
              open == 0 ? PutOutcome::kStored : PutOutcome::kDuplicate);
  }
}

TEST_P(StoreTest, ASchemaNewerThanThisServerIsRefusedNamingTheStore) {
  { ASSERT_TRUE(Open().ok()); }
  kind().Exec("UPDATE schema_version SET version = 4");
  auto store = Open();
  ASSERT_FALSE(store.ok());
  EXPECT_EQ(store.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(std::string(store.status().message()),
              HasSubstr(kind().location() + ": schema version 4, this server supports versions 1-3"));
}

TEST_P(StoreTest, DeduplicatesAndRefusesConflictsAndGaps) {
  auto store = Open();
  ASSERT_TRUE(store.ok()) << store.status();
  ASSERT_EQ(*(*store)->GetOrCreateRobot("r"), 0);
  ASSERT_EQ((*store)->PutSubmap(0, 0, "zero")->outcome, PutOutcome::kStored);
  EXPECT_EQ((*store)->PutSubmap(0, 0, "zero")->outcome, PutOutcome::kDuplicate);
  EXPECT_EQ((*store)->PutSubmap(0, 0, "ZERO")->outcome, PutOutcome::kConflict);
  auto gap = (*store)->PutSubmap(0, 2, "two");
  EXPECT_EQ(gap->outcome, PutOutcome::kOutOfOrder);
  EXPECT_EQ(gap->next_index, 1);
  EXPECT_EQ((*store)->submap_count(), 1);
  EXPECT_EQ(*(*store)->GetSubmapBytes(0, 0), "zero");
  EXPECT_TRUE(absl::IsNotFound((*store)->PutSubmap(3, 0, "x").status()));
}

TEST_P(StoreTest, LargeAndEmptyBlobsComeBackByteForByte) {
  std::string large(3 << 20, '\0');  // 3 MiB, every byte value
  for (size_t i = 0; i < large.size(); ++i) large[i] = char((i * 131 + i / 7) & 0xff);
  {
    auto store = Open();
    ASSERT_TRUE(store.ok()) << store.status();
    ASSERT_EQ((*store)->PutFirstSubmap("r", large)->second.outcome, PutOutcome::kStored);
    ASSERT_EQ((*store)->PutSubmap(0, 1, "")->outcome, PutOutcome::kStored);
    EXPECT_EQ((*store)->PutSubmap(0, 0, large)->outcome, PutOutcome::kDuplicate);
  }
  auto store = Open();
  ASSERT_TRUE(store.ok()) << store.status();
  EXPECT_TRUE(*(*store)->GetSubmapBytes(0, 0) == large);
  EXPECT_EQ(*(*store)->GetSubmapBytes(0, 1), "");
}

TEST_P(StoreTest, OneStorePerLocation) {
  auto first = Open();
  ASSERT_TRUE(first.ok()) << first.status();
  auto second = Open();
  ASSERT_FALSE(second.ok());
  EXPECT_EQ(second.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(std::string(second.status().message()), HasSubstr("in use by another adit-server"));
  first->reset();
  EXPECT_TRUE(Open().ok());
}

TEST_P(StoreTest, AByteFlippedInAStoredSubmapIsDataLossOnReadAndRestore) {
  const std::string bytes = "0123456789abcdef";
  {
    auto store = Open();
    ASSERT_TRUE(store.ok()) << store.status();
    auto first = (*store)->PutFirstSubmap("alpha", bytes);
    ASSERT_TRUE(first.ok()) << first.status();
    ASSERT_TRUE((*store)->PutSubmap(first->first, 1, bytes + "!").ok());
  }
  // Submap 1's blob with one byte changed ('!' -> '?'), its checksum as it was.
  kind().Exec("UPDATE submaps SET bytes = " + kind().Blob("303132333435363738396162636465663f") +
              " WHERE idx = 1");
  {
    auto store = Open();
    ASSERT_TRUE(store.ok()) << store.status();
    EXPECT_TRUE((*store)->GetSubmapBytes(0, 0).ok());
    const absl::StatusOr<std::string> damaged = (*store)->GetSubmapBytes(0, 1);
    EXPECT_EQ(damaged.status().code(), absl::StatusCode::kDataLoss);
    EXPECT_THAT(std::string(damaged.status().message()),
                HasSubstr(kind().location() + ": stored submap 0/1: checksum mismatch"));
    int seen = 0;
    const absl::Status all = (*store)->ForEachSubmap(
        [&](int32_t, int64_t, const std::string&) { ++seen; return absl::OkStatus(); });
    EXPECT_EQ(all.code(), absl::StatusCode::kDataLoss);
    EXPECT_EQ(seen, 1);
    // The duplicate check does not compare against damaged bytes either.
    EXPECT_EQ((*store)->PutSubmap(0, 1, bytes + "!").status().code(), absl::StatusCode::kDataLoss);
    // Salvage: the damaged row moves to the quarantine, keeping its index.
    std::vector<DamagedSubmap> found;
    ASSERT_TRUE((*store)
                    ->ForEachSubmap([](int32_t, int64_t, const std::string&) {
                      return absl::OkStatus();
                    }, &found)
                    .ok());
    ASSERT_EQ(found.size(), 1u);
    ASSERT_TRUE((*store)->Quarantine(found).ok());
    EXPECT_EQ((*store)->submap_count(), 1);
  }
  auto store = Open();
  ASSERT_TRUE(store.ok()) << store.status();
  EXPECT_EQ((*store)->submap_count(), 1);
  EXPECT_EQ((*store)->NextIndex(0), 2);
  const auto quarantined = (*store)->Quarantined();
  ASSERT_TRUE(quarantined.ok()) << quarantined.status();
  ASSERT_EQ(quarantined->size(), 1u);
  EXPECT_EQ((*quarantined)[0].index, 1);
  EXPECT_THAT((*quarantined)[0].reason, HasSubstr("checksum mismatch"));
  const absl::Status resent = (*store)->PutSubmap(0, 1, bytes + "!").status();
  EXPECT_EQ(resent.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(std::string(resent.message()), HasSubstr("submap alpha/1 is quarantined"));
  EXPECT_EQ((*store)->PutSubmap(0, 2, "two")->outcome, PutOutcome::kStored);
}

TEST_P(StoreTest, ChecksumlessRowsOfOlderVersionsAreReadUnchecked) {
  {
    auto store = Open();
    ASSERT_TRUE(store.ok()) << store.status();
    ASSERT_TRUE((*store)->PutFirstSubmap("alpha", "abc").ok());
  }
  kind().Exec("UPDATE submaps SET bytes = " + kind().Blob("616263") + ", crc32 = NULL");
  auto store = Open();
  ASSERT_TRUE(store.ok()) << store.status();
  EXPECT_EQ(*(*store)->GetSubmapBytes(0, 0), "abc");
  kind().Exec("UPDATE submaps SET bytes = " + kind().Blob("616264"));
  const absl::StatusOr<std::string> unchecked = (*store)->GetSubmapBytes(0, 0);
  ASSERT_TRUE(unchecked.ok()) << unchecked.status();
  EXPECT_EQ(*unchecked, "abd");
}

TEST_P(StoreTest, ARefusedFirstSubmapLeavesNoRobotBehind) {
  { ASSERT_TRUE(Open().ok()); }
  kind().Exec(kind().FailEverySubmapInsert());  // every submap insert fails as on a full disk
  for (int open = 0; open < 2; ++open) {
    auto store = Open();
    ASSERT_TRUE(store.ok()) << store.status();
    if (open == 0) {
      const auto first = (*store)->PutFirstSubmap("alpha", "bytes");
      EXPECT_FALSE(first.ok());
      EXPECT_THAT(std::string(first.status().message()), HasSubstr("disk is full"));
      EXPECT_THAT(std::string(first.status().message()), HasSubstr(kind().location()));
    }
    EXPECT_TRUE((*store)->Robots().empty());
    EXPECT_FALSE((*store)->FindRobot("alpha").has_value());
  }
}

TEST_P(StoreTest, AnErrorInTheMiddleOfForEachSubmapLeavesTheStoreUsable) {
  auto store = Open();
  ASSERT_TRUE(store.ok()) << store.status();
  ASSERT_TRUE((*store)->PutFirstSubmap("r", std::string(100000, 'a')).ok());
  for (int i = 1; i < 20; ++i) {
    ASSERT_EQ((*store)->PutSubmap(0, i, std::string(100000, char('a' + i)))->outcome,
              PutOutcome::kStored);
  }
  int seen = 0;
  const absl::Status stopped =
      (*store)->ForEachSubmap([&](int32_t, int64_t, const std::string&) {
        return ++seen == 3 ? absl::CancelledError("enough") : absl::OkStatus();
      });
  EXPECT_TRUE(absl::IsCancelled(stopped)) << stopped;
  EXPECT_EQ(seen, 3);
  EXPECT_EQ((*store)->PutSubmap(0, 20, "next")->outcome, PutOutcome::kStored);
  EXPECT_EQ(*(*store)->GetSubmapBytes(0, 20), "next");
  seen = 0;
  ASSERT_TRUE((*store)
                  ->ForEachSubmap([&](int32_t, int64_t, const std::string&) {
                    ++seen;
                    return absl::OkStatus();
                  })
                  .ok());
  EXPECT_EQ(seen, 21);
}

// --- SQLite only -----------------------------------------------------------------------------

TEST(SqliteStoreTest, UsesWalWithFullSync) {
  TempDir dir;
  auto store = SubmapStore::Open(dir.path());
  ASSERT_TRUE(store.ok());
  ASSERT_EQ(*(*store)->GetOrCreateRobot("r"), 0);
  ASSERT_EQ((*store)->PutSubmap(0, 0, "zero")->outcome, PutOutcome::kStored);
  // WAL mode leaves the -wal file beside the database while it is open.
  EXPECT_TRUE(std::filesystem::exists(dir.file("adit.sqlite3-wal")));
}

TEST(SqliteStoreTest, CorruptDatabaseIsAnErrorNamingTheFile) {
  TempDir dir;
  {
    std::ofstream out(dir.file("adit.sqlite3"), std::ios::binary);
    out << std::string(8192, 'x');
  }
  auto store = SubmapStore::Open(dir.path());
  ASSERT_FALSE(store.ok());
  EXPECT_THAT(std::string(store.status().message()), HasSubstr(dir.file("adit.sqlite3")));
}

TEST(SqliteStoreTest, UnwritableDataDirectoryIsAnError) {
  TempDir dir;
  { std::ofstream(dir.file("plainfile")) << "x"; }
  auto store = SubmapStore::Open(dir.file("plainfile") + "/sub");
  ASSERT_FALSE(store.ok());
  EXPECT_THAT(std::string(store.status().message()), HasSubstr("plainfile"));
}

TEST(SqliteStoreTest, AnEmptyDatabaseFileIsRefusedNotOpenedAsAnEmptyStore) {
  TempDir dir;
  { std::ofstream(dir.file("adit.sqlite3"), std::ios::binary); }  // 0 bytes
  auto store = SubmapStore::Open(dir.path());
  ASSERT_FALSE(store.ok());
  EXPECT_EQ(store.status().code(), absl::StatusCode::kDataLoss);
  EXPECT_THAT(std::string(store.status().message()),
              HasSubstr(dir.file("adit.sqlite3") + ": empty file (0 bytes)"));
}

// --- PostgreSQL only -------------------------------------------------------------------------

TEST(PostgresStoreTest, UrisAreNamedWithoutTheirPasswords) {
  EXPECT_EQ(RedactPostgresUri("postgresql://adit:s3cret@db.example:5433/maps"),
            "postgresql://adit@db.example:5433/maps");
  EXPECT_EQ(RedactPostgresUri("postgres://adit@db/maps?password=s3cret&sslmode=require"),
            "postgres://adit@db/maps?sslmode=require");
  EXPECT_EQ(RedactPostgresUri("postgresql:///maps?host=/run/pg&password=x"),
            "postgresql:///maps?host=/run/pg");
  EXPECT_EQ(RedactPostgresUri("postgresql://db/maps"), "postgresql://db/maps");
}

TEST(PostgresStoreTest, AnUnreachableServerIsAnErrorNamingTheUriAndTheReason) {
  TempDir dir;  // no server listens there
  const std::string uri = "postgresql://adit:s3cret@/maps?host=" + dir.path() + "&port=5432";
  auto store = SubmapStore::OpenPostgres(uri);
  ASSERT_FALSE(store.ok());
  EXPECT_EQ(store.status().code(), absl::StatusCode::kUnavailable);
  const std::string message(store.status().message());
  EXPECT_THAT(message, HasSubstr("postgresql://adit@/maps?host=" + dir.path() +
                                 "&port=5432: cannot connect: "));
  EXPECT_THAT(message, HasSubstr("No such file or directory"));  // the socket is missing
  EXPECT_THAT(message, Not(HasSubstr("s3cret")));
  auto other = SubmapStore::OpenPostgres("mysql://adit@db/maps");
  EXPECT_EQ(other.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(other.status().message()), HasSubstr("--store: expected a postgresql://"));
}

TEST(PostgresStoreTest, AnUnknownDatabaseIsAnErrorNamingIt) {
  absl::StatusOr<bench::PostgresServer*> server = bench::SharedPostgres();
  ASSERT_TRUE(server.ok()) << server.status();
  auto store = SubmapStore::OpenPostgres((*server)->Uri("no_such_database"));
  ASSERT_FALSE(store.ok());
  EXPECT_THAT(std::string(store.status().message()),
              HasSubstr("database \"no_such_database\" does not exist"));
}

// The acknowledged puts are in PostgreSQL's WAL on disk: a crash of the database server
// (pg_ctl stop -m immediate: no checkpoint, no clean shutdown) loses none. The store's open
// connection is lost meanwhile: the call under way fails UNAVAILABLE, the next connects again.
// A store on a database of its own: server_, uri_, store_.
class PostgresOutageTest : public ::testing::Test {
 protected:
  void SetUp() override {
    NewPostgresDatabase(&server_, &uri_);
    if (HasFatalFailure()) return;
    absl::StatusOr<std::unique_ptr<SubmapStore>> store = SubmapStore::OpenPostgres(uri_);
    ASSERT_TRUE(store.ok()) << store.status();
    store_ = std::move(*store);
  }
  bench::PostgresServer* server_ = nullptr;
  std::string uri_;
  std::unique_ptr<SubmapStore> store_;
};

TEST_F(PostgresOutageTest, AnAcknowledgedPutSurvivesACrashOfPostgres) {
  ASSERT_EQ(store_->PutFirstSubmap("alpha", "a0")->second.outcome, PutOutcome::kStored);
  for (int i = 1; i < 5; ++i) {
    ASSERT_EQ(store_->PutSubmap(0, i, absl::StrCat("a", i))->outcome, PutOutcome::kStored);
  }
  ASSERT_TRUE(store_->PutConstraints({}, std::make_pair(0, int64_t{5})).ok());
  ASSERT_TRUE(server_->Stop("immediate").ok());
  ASSERT_TRUE(server_->Restart().ok());
  // The connection was lost with the crash: this call fails, and says so.
  const absl::StatusOr<PutResult> lost = store_->PutSubmap(0, 5, "a5");
  ASSERT_FALSE(lost.ok());
  EXPECT_EQ(lost.status().code(), absl::StatusCode::kUnavailable) << lost.status();
  // The next one connects again (the lock taken again, the caches checked) and is stored.
  const absl::StatusOr<PutResult> again = store_->PutSubmap(0, 5, "a5");
  ASSERT_TRUE(again.ok()) << again.status();
  EXPECT_EQ(again->outcome, PutOutcome::kStored);
  store_.reset();
  auto reopened = SubmapStore::OpenPostgres(uri_);
  ASSERT_TRUE(reopened.ok()) << reopened.status();
  EXPECT_EQ((*reopened)->submap_count(), 6);
  for (int i = 0; i < 6; ++i) EXPECT_EQ(*(*reopened)->GetSubmapBytes(0, i), absl::StrCat("a", i));
  EXPECT_THAT((*reopened)->DecidedNextIndex(), ::testing::ElementsAre(::testing::Pair(0, 5)));
}

// Another writer while the connection was lost: the caches no longer match the database, so
// the store refuses every call until a restart restores from it.
TEST_F(PostgresOutageTest, AStoreChangedWhileDisconnectedRefusesWrites) {
  ASSERT_EQ(store_->PutFirstSubmap("alpha", "a0")->second.outcome, PutOutcome::kStored);
  // Ends the store's session (its lock with it; waits for it) and writes behind its back.
  const absl::Status behind_its_back = server_->Exec(
      DatabaseOf(uri_),
      "SELECT pg_terminate_backend(pid, 5000) FROM pg_stat_activity WHERE "
      "application_name = 'adit-server' AND datname = current_database();"
      "INSERT INTO submaps(robot, idx, seq, bytes, received_unix_s) VALUES(0, 1, 1, 'x', 0)");
  ASSERT_TRUE(behind_its_back.ok()) << behind_its_back;
  EXPECT_FALSE(store_->PutSubmap(0, 1, "a1").ok());  // the lost connection
  for (int i = 0; i < 2; ++i) {
    const absl::StatusOr<PutResult> refused = store_->PutSubmap(0, 1, "a1");
    ASSERT_FALSE(refused.ok());
    EXPECT_EQ(refused.status().code(), absl::StatusCode::kFailedPrecondition);
    EXPECT_THAT(std::string(refused.status().message()),
                HasSubstr("the store changed while the connection to it was lost"));
  }
  store_.reset();
  auto reopened = SubmapStore::OpenPostgres(uri_);
  ASSERT_TRUE(reopened.ok()) << reopened.status();
  EXPECT_EQ((*reopened)->NextIndex(0), 2);
}

}  // namespace
}  // namespace adit::server
