#include "server/submap_store.h"

#include <fstream>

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
    ASSERT_TRUE((*store)->PutConstraints({c}).ok());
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

}  // namespace
}  // namespace adit::server
