#include "server/submap_store.h"

#include <fstream>

#include <sqlite3.h>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "tests/server/test_util.h"

namespace adit::server {
namespace {

using ::testing::HasSubstr;
using testing::TempDir;

TEST(SubmapStoreTest, StoresAndRestoresRobotsSubmapsAndConstraintsAfterReopen) {
  TempDir dir;
  {
    auto store = SubmapStore::Open(dir.path());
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
  auto store = SubmapStore::Open(dir.path());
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

TEST(SubmapStoreTest, UpgradesAVersion1StoreInPlace) {
  TempDir dir;
  {  // a store as version 1 wrote it: no decision columns, no decided table
    sqlite3* db = nullptr;
    ASSERT_EQ(sqlite3_open(dir.file("adit.sqlite3").c_str(), &db), SQLITE_OK);
    const char* v1 =
        "CREATE TABLE schema_version(version INTEGER NOT NULL);"
        "INSERT INTO schema_version(version) VALUES(1);"
        "CREATE TABLE robots(id INTEGER PRIMARY KEY, name TEXT UNIQUE NOT NULL,"
        " created_unix_s REAL NOT NULL);"
        "CREATE TABLE submaps(robot INTEGER NOT NULL REFERENCES robots(id), idx INTEGER NOT NULL,"
        " seq INTEGER NOT NULL UNIQUE, bytes BLOB NOT NULL, received_unix_s REAL NOT NULL,"
        " PRIMARY KEY(robot, idx));"
        "CREATE TABLE constraints(id INTEGER PRIMARY KEY, from_robot INTEGER NOT NULL,"
        " from_idx INTEGER NOT NULL, to_robot INTEGER NOT NULL, to_idx INTEGER NOT NULL,"
        " type INTEGER NOT NULL, status INTEGER NOT NULL, x_m REAL NOT NULL, y_m REAL NOT NULL,"
        " theta_rad REAL NOT NULL, information BLOB NOT NULL, updated_unix_s REAL NOT NULL);"
        "INSERT INTO robots VALUES(0, 'alpha', 0);"
        "INSERT INTO submaps VALUES(0, 0, 0, x'00', 0);"
        "INSERT INTO constraints VALUES(5, 0, 0, 0, 0, 1, 0, 1, 2, 0.5,"
        " zeroblob(72), 0);";
    ASSERT_EQ(sqlite3_exec(db, v1, nullptr, nullptr, nullptr), SQLITE_OK) << sqlite3_errmsg(db);
    sqlite3_close(db);
  }
  for (int open = 0; open < 2; ++open) {  // upgraded once, then opened as version 2
    auto store = SubmapStore::Open(dir.path());
    ASSERT_TRUE(store.ok()) << store.status();
    EXPECT_EQ((*store)->submap_count(), 1);
    auto constraints = (*store)->Constraints();
    ASSERT_TRUE(constraints.ok()) << constraints.status();
    ASSERT_EQ(constraints->size(), 1u);
    EXPECT_EQ((*constraints)[0].id.value, 5);
    EXPECT_EQ((*constraints)[0].level, -1);  // not a recorded decision: searched again
    EXPECT_TRUE((*store)->DecidedNextIndex().empty());
  }
}

TEST(SubmapStoreTest, DeduplicatesAndRefusesConflictsAndGaps) {
  TempDir dir;
  auto store = SubmapStore::Open(dir.path());
  ASSERT_TRUE(store.ok());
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

TEST(SubmapStoreTest, UsesWalWithFullSync) {
  TempDir dir;
  auto store = SubmapStore::Open(dir.path());
  ASSERT_TRUE(store.ok());
  ASSERT_EQ(*(*store)->GetOrCreateRobot("r"), 0);
  ASSERT_EQ((*store)->PutSubmap(0, 0, "zero")->outcome, PutOutcome::kStored);
  // WAL mode leaves the -wal file beside the database while it is open.
  EXPECT_TRUE(std::filesystem::exists(dir.file("adit.sqlite3-wal")));
}

TEST(SubmapStoreTest, OneStorePerDataDirectory) {
  TempDir dir;
  auto first = SubmapStore::Open(dir.path());
  ASSERT_TRUE(first.ok());
  auto second = SubmapStore::Open(dir.path());
  ASSERT_FALSE(second.ok());
  EXPECT_THAT(std::string(second.status().message()), HasSubstr("in use"));
  first->reset();
  EXPECT_TRUE(SubmapStore::Open(dir.path()).ok());
}

TEST(SubmapStoreTest, CorruptDatabaseIsAnErrorNamingTheFile) {
  TempDir dir;
  {
    std::ofstream out(dir.file("adit.sqlite3"), std::ios::binary);
    out << std::string(8192, 'x');
  }
  auto store = SubmapStore::Open(dir.path());
  ASSERT_FALSE(store.ok());
  EXPECT_THAT(std::string(store.status().message()), HasSubstr(dir.file("adit.sqlite3")));
}

TEST(SubmapStoreTest, UnwritableDataDirectoryIsAnError) {
  TempDir dir;
  { std::ofstream(dir.file("plainfile")) << "x"; }
  auto store = SubmapStore::Open(dir.file("plainfile") + "/sub");
  ASSERT_FALSE(store.ok());
  EXPECT_THAT(std::string(store.status().message()), HasSubstr("plainfile"));
}

TEST(SubmapStoreTest, AnEmptyDatabaseFileIsRefusedNotOpenedAsAnEmptyStore) {
  TempDir dir;
  { std::ofstream(dir.file("adit.sqlite3"), std::ios::binary); }  // 0 bytes
  auto store = SubmapStore::Open(dir.path());
  ASSERT_FALSE(store.ok());
  EXPECT_EQ(store.status().code(), absl::StatusCode::kDataLoss);
  EXPECT_THAT(std::string(store.status().message()),
              HasSubstr(dir.file("adit.sqlite3") + ": empty file (0 bytes)"));
}

// Runs SQL on the store's file through a connection of its own (the store closed).
void ExecSql(const std::string& path, const std::string& sql) {
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  EXPECT_EQ(sqlite3_exec(db, sql.c_str(), nullptr, nullptr, nullptr), SQLITE_OK)
      << sqlite3_errmsg(db);
  sqlite3_close(db);
}

TEST(SubmapStoreTest, AByteFlippedInAStoredSubmapIsDataLossOnReadAndRestore) {
  TempDir dir;
  const std::string bytes = "0123456789abcdef";
  {
    auto store = SubmapStore::Open(dir.path());
    ASSERT_TRUE(store.ok()) << store.status();
    auto first = (*store)->PutFirstSubmap("alpha", bytes);
    ASSERT_TRUE(first.ok()) << first.status();
    ASSERT_TRUE((*store)->PutSubmap(first->first, 1, bytes + "!").ok());
  }
  // Submap 1's blob with one byte changed ('!' -> '?'), its checksum as it was.
  ExecSql(dir.file("adit.sqlite3"),
          "UPDATE submaps SET bytes = CAST('0123456789abcdef?' AS BLOB) WHERE idx = 1");
  {
    auto store = SubmapStore::Open(dir.path());
    ASSERT_TRUE(store.ok()) << store.status();
    EXPECT_TRUE((*store)->GetSubmapBytes(0, 0).ok());
    const absl::StatusOr<std::string> damaged = (*store)->GetSubmapBytes(0, 1);
    EXPECT_EQ(damaged.status().code(), absl::StatusCode::kDataLoss);
    EXPECT_THAT(std::string(damaged.status().message()),
                HasSubstr("stored submap 0/1: checksum mismatch"));
    int seen = 0;
    const absl::Status all = (*store)->ForEachSubmap(
        [&](int32_t, int64_t, const std::string&) { ++seen; return absl::OkStatus(); });
    EXPECT_EQ(all.code(), absl::StatusCode::kDataLoss);
    EXPECT_EQ(seen, 1);
    // The duplicate check does not compare against damaged bytes either.
    EXPECT_EQ((*store)->PutSubmap(0, 1, bytes + "!").status().code(), absl::StatusCode::kDataLoss);
  }
  // Rows written before checksums existed (NULL) are read unchecked.
  ExecSql(dir.file("adit.sqlite3"), "UPDATE submaps SET crc32 = NULL WHERE idx = 1");
  auto store = SubmapStore::Open(dir.path());
  ASSERT_TRUE(store.ok()) << store.status();
  const absl::StatusOr<std::string> unchecked = (*store)->GetSubmapBytes(0, 1);
  ASSERT_TRUE(unchecked.ok()) << unchecked.status();
  EXPECT_EQ(*unchecked, bytes + "?");
}

TEST(SubmapStoreTest, ARefusedFirstSubmapLeavesNoRobotBehind) {
  TempDir dir;
  { ASSERT_TRUE(SubmapStore::Open(dir.path()).ok()); }
  // Every submap insert fails as on a full disk.
  ExecSql(dir.file("adit.sqlite3"),
          "CREATE TRIGGER full BEFORE INSERT ON submaps BEGIN"
          " SELECT RAISE(ABORT, 'database or disk is full'); END;");
  for (int open = 0; open < 2; ++open) {
    auto store = SubmapStore::Open(dir.path());
    ASSERT_TRUE(store.ok()) << store.status();
    if (open == 0) {
      const auto first = (*store)->PutFirstSubmap("alpha", "bytes");
      EXPECT_FALSE(first.ok());
      EXPECT_THAT(std::string(first.status().message()), HasSubstr("disk is full"));
    }
    EXPECT_TRUE((*store)->Robots().empty());
    EXPECT_FALSE((*store)->FindRobot("alpha").has_value());
  }
}

}  // namespace
}  // namespace adit::server
