// The cell budget of concurrent map builds: leases add up to the capacity, a build that does
// not fit waits for a release or is refused naming the budget.
#include "server/cell_budget.h"

#include <optional>
#include <thread>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

namespace adit::server {
namespace {

using ::testing::HasSubstr;

TEST(CellBudgetTest, LeasesAddUpToTheCapacityAndAreReturnedWhenDropped) {
  CellBudget budget(100, /*wait_s=*/0.05);
  std::optional<absl::StatusOr<CellBudget::Lease>> a(budget.Acquire(60));
  ASSERT_TRUE(a->ok());
  EXPECT_EQ(budget.in_use(), 60);
  const absl::StatusOr<CellBudget::Lease> b = budget.Acquire(50);  // waits 50 ms, refused
  EXPECT_EQ(b.status().code(), absl::StatusCode::kResourceExhausted);
  EXPECT_THAT(b.status().message(), HasSubstr("maps of 60 cells are being built"));
  EXPECT_THAT(b.status().message(), HasSubstr("budget of 100 cells"));
  {
    const absl::StatusOr<CellBudget::Lease> c = budget.Acquire(40);
    ASSERT_TRUE(c.ok());
    EXPECT_EQ(budget.in_use(), 100);
  }
  EXPECT_EQ(budget.in_use(), 60);
  a.reset();
  EXPECT_EQ(budget.in_use(), 0);
}

TEST(CellBudgetTest, ABuildLargerThanTheBudgetIsRefusedAtOnce) {
  CellBudget budget(100, /*wait_s=*/3600);
  const absl::StatusOr<CellBudget::Lease> big = budget.Acquire(101);
  EXPECT_EQ(big.status().code(), absl::StatusCode::kResourceExhausted);
  EXPECT_THAT(big.status().message(), HasSubstr("exceeds the budget of 100 cells"));
}

TEST(CellBudgetTest, AWaitingBuildStartsWhenARunningOneEnds) {
  CellBudget budget(100, /*wait_s=*/60);
  std::optional<absl::StatusOr<CellBudget::Lease>> running(budget.Acquire(80));
  ASSERT_TRUE(running->ok());
  absl::Status waited = absl::UnknownError("not run");
  std::thread waiter([&] {
    const absl::StatusOr<CellBudget::Lease> lease = budget.Acquire(30);
    waited = lease.status();
  });
  running.reset();  // before or after the waiter blocks: either way it gets the cells
  waiter.join();
  EXPECT_TRUE(waited.ok()) << waited;
  EXPECT_EQ(budget.in_use(), 0);
}

}  // namespace
}  // namespace adit::server
