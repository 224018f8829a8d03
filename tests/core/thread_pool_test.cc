// ThreadPool: every index runs exactly once and its writes are visible when ParallelFor returns;
// one thread runs the loop inline in index order; concurrent callers are served one after the
// other; loops of uneven tasks and many loops in a row complete.
#include "core/thread_pool.h"

#include <atomic>
#include <numeric>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

namespace adit::core {
namespace {

TEST(ThreadPoolTest, RunsEveryIndexExactlyOnce) {
  for (int threads : {1, 2, 3, 8}) {
    ThreadPool pool(threads);
    EXPECT_EQ(pool.num_threads(), threads);
    for (size_t n : {size_t(0), size_t(1), size_t(2), size_t(7), size_t(1000)}) {
      std::vector<int> runs(n, 0);  // plain ints: visibility comes from ParallelFor
      pool.ParallelFor(n, [&](size_t i) { ++runs[i]; });
      for (size_t i = 0; i < n; ++i) EXPECT_EQ(runs[i], 1) << threads << " threads, index " << i;
    }
  }
}

TEST(ThreadPoolTest, OneThreadRunsInlineInOrder) {
  ThreadPool pool(1);
  std::vector<size_t> order;
  const std::thread::id caller = std::this_thread::get_id();
  bool all_on_caller = true;
  pool.ParallelFor(5, [&](size_t i) {
    order.push_back(i);
    all_on_caller = all_on_caller && std::this_thread::get_id() == caller;
  });
  EXPECT_EQ(order, (std::vector<size_t>{0, 1, 2, 3, 4}));
  EXPECT_TRUE(all_on_caller);
  EXPECT_EQ(ThreadPool(0).num_threads(), 1);
}

TEST(ThreadPoolTest, UsesTheWorkersAndBalancesUnevenTasks) {
  ThreadPool pool(3);
  // Index 0 waits until another thread has run index 1: it can only finish if a worker helps.
  std::atomic<bool> one_done{false};
  std::vector<std::thread::id> ran_on(2);
  pool.ParallelFor(2, [&](size_t i) {
    ran_on[i] = std::this_thread::get_id();
    if (i == 1) {
      one_done = true;
    } else {
      while (!one_done) std::this_thread::yield();
    }
  });
  EXPECT_NE(ran_on[0], ran_on[1]);
}

TEST(ThreadPoolTest, ManyLoopsAndConcurrentCallers) {
  ThreadPool pool(3);
  const auto sum_loop = [&pool](size_t n) {
    std::vector<uint64_t> slots(n);
    pool.ParallelFor(n, [&](size_t i) { slots[i] = i * i; });
    return std::accumulate(slots.begin(), slots.end(), uint64_t{0});
  };
  const auto expected = [](uint64_t n) { return (n - 1) * n * (2 * n - 1) / 6; };
  std::vector<uint64_t> a(200), b(200);
  std::thread other([&] {
    for (size_t k = 0; k < b.size(); ++k) b[k] = sum_loop(k + 2);
  });
  for (size_t k = 0; k < a.size(); ++k) a[k] = sum_loop(k + 2);
  other.join();
  for (size_t k = 0; k < a.size(); ++k) {
    EXPECT_EQ(a[k], expected(k + 2));
    EXPECT_EQ(b[k], expected(k + 2));
  }
}

}  // namespace
}  // namespace adit::core
