#include "core/thread_pool.h"

#include <algorithm>
#include <atomic>

namespace adit::core {

struct ThreadPool::Loop {
  const std::function<void(size_t)>* fn = nullptr;
  size_t n = 0;
  std::atomic<size_t> next{0};  // the next index to hand out

  void Run() {
    for (size_t i = next.fetch_add(1); i < n; i = next.fetch_add(1)) (*fn)(i);
  }
};

ThreadPool::ThreadPool(int num_threads) {
  const int workers = std::max(1, num_threads) - 1;
  workers_.reserve(size_t(workers));
  for (int i = 0; i < workers; ++i) workers_.emplace_back([this] { WorkerMain(); });
}

ThreadPool::~ThreadPool() {
  {
    std::lock_guard lock(mutex_);
    stop_ = true;
  }
  loop_started_.notify_all();
  for (std::thread& t : workers_) t.join();
}

void ThreadPool::ParallelFor(size_t n, const std::function<void(size_t)>& fn) {
  if (workers_.empty() || n <= 1) {
    for (size_t i = 0; i < n; ++i) fn(i);
    return;
  }
  std::lock_guard call_lock(call_mutex_);
  Loop loop;
  loop.fn = &fn;
  loop.n = n;
  {
    std::lock_guard lock(mutex_);
    loop_ = &loop;
    ++generation_;
  }
  loop_started_.notify_all();
  loop.Run();
  // Every index is handed out; no worker may join any more, and those inside finish theirs.
  std::unique_lock lock(mutex_);
  loop_ = nullptr;
  workers_left_.wait(lock, [this]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mutex_) { return busy_ == 0; });
}

void ThreadPool::WorkerMain() {
  uint64_t seen = 0;  // the last loop this worker joined
  std::unique_lock lock(mutex_);
  for (;;) {
    loop_started_.wait(lock, [&]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mutex_) {
      return stop_ || (loop_ != nullptr && generation_ != seen);
    });
    if (stop_) return;
    seen = generation_;
    Loop* loop = loop_;
    ++busy_;
    lock.unlock();
    loop->Run();
    lock.lock();
    if (--busy_ == 0) workers_left_.notify_all();
  }
}

}  // namespace adit::core
