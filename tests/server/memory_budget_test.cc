// The read budget (server/memory_budget.h): leases add up to the capacity, a call that does not
// fit waits for a release or is refused naming the budget, one larger than the whole budget is
// refused at once and told apart, and leases resize and move.
#include "server/memory_budget.h"

#include <optional>
#include <thread>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

namespace adit::server {
namespace {

using ::testing::HasSubstr;
constexpr int64_t kMiB = int64_t{1} << 20;

TEST(MemoryBudgetTest, LeasesAddUpToTheCapacityAndAreReturnedWhenDropped) {
  MemoryBudget budget("test budget (--test-mb)", 100 * kMiB, /*wait_s=*/0.05);
  std::optional<absl::StatusOr<MemoryBudget::Lease>> a(budget.Acquire(60 * kMiB, "call A"));
  ASSERT_TRUE(a->ok());
  EXPECT_EQ(budget.in_use(), 60 * kMiB);
  const absl::StatusOr<MemoryBudget::Lease> b = budget.Acquire(50 * kMiB, "call B");  // waits
  EXPECT_EQ(b.status().code(), absl::StatusCode::kResourceExhausted);
  EXPECT_THAT(b.status().message(), HasSubstr("call B needs about 50.0 MiB"));
  EXPECT_THAT(b.status().message(), HasSubstr("60.0 MiB of the test budget (--test-mb) of 100.0 MiB"));
  EXPECT_FALSE(MemoryBudget::NeverFits(b.status()));
  {
    const absl::StatusOr<MemoryBudget::Lease> c = budget.Acquire(40 * kMiB, "call C");
    ASSERT_TRUE(c.ok());
    EXPECT_EQ(budget.in_use(), 100 * kMiB);
  }
  EXPECT_EQ(budget.in_use(), 60 * kMiB);
  a.reset();
  EXPECT_EQ(budget.in_use(), 0);
}

TEST(MemoryBudgetTest, ACallLargerThanTheBudgetIsRefusedAtOnceAndToldApart) {
  MemoryBudget budget("test budget", 100, /*wait_s=*/3600);
  const absl::StatusOr<MemoryBudget::Lease> big = budget.Acquire(101, "GetMap of 1 x 101 cells");
  EXPECT_EQ(big.status().code(), absl::StatusCode::kResourceExhausted);
  EXPECT_THAT(big.status().message(), HasSubstr("more than the whole test budget"));
  EXPECT_TRUE(MemoryBudget::NeverFits(big.status()));
  EXPECT_EQ(budget.in_use(), 0);
}

TEST(MemoryBudgetTest, AWaitingCallStartsWhenARunningOneEnds) {
  MemoryBudget budget("test budget", 100, /*wait_s=*/60);
  std::optional<absl::StatusOr<MemoryBudget::Lease>> running(budget.Acquire(80, "running"));
  ASSERT_TRUE(running->ok());
  absl::Status waited = absl::UnknownError("not run");
  std::thread waiter([&] {
    const absl::StatusOr<MemoryBudget::Lease> lease = budget.Acquire(30, "waiter");
    waited = lease.status();
  });
  running.reset();  // before or after the waiter blocks: either way it gets the bytes
  waiter.join();
  EXPECT_TRUE(waited.ok()) << waited;
  EXPECT_EQ(budget.in_use(), 0);
}

TEST(MemoryBudgetTest, LeasesResizeWithinTheBudgetAndMove) {
  MemoryBudget budget("test budget", 100, /*wait_s=*/0);
  absl::StatusOr<MemoryBudget::Lease> a = budget.Acquire(30, "a");
  ASSERT_TRUE(a.ok());
  EXPECT_TRUE(a->Resize(90));
  EXPECT_EQ(budget.in_use(), 90);
  EXPECT_FALSE(a->Resize(101));  // no room: unchanged
  EXPECT_EQ(a->bytes(), 90);
  EXPECT_TRUE(a->Resize(10));
  MemoryBudget::Lease moved;
  moved = *std::move(a);
  EXPECT_EQ(moved.bytes(), 10);
  EXPECT_EQ(budget.in_use(), 10);
  EXPECT_FALSE(MemoryBudget::Lease().Resize(1));  // holds nothing
  moved.Release();
  EXPECT_EQ(budget.in_use(), 0);
}

}  // namespace
}  // namespace adit::server
