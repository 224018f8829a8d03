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
    absl::MutexLock lock(&mutex_);
    stop_ = true;
  }
  loop_started_.SignalAll();
  for (std::thread& t : workers_) t.join();
}

void ThreadPool::ParallelFor(size_t n, const std::function<void(size_t)>& fn) {
  if (workers_.empty() || n <= 1) {
    for (size_t i = 0; i < n; ++i) fn(i);
    return;
  }
  absl::MutexLock call_lock(&call_mutex_);
  Loop loop;
  loop.fn = &fn;
  loop.n = n;
  {
    absl::MutexLock lock(&mutex_);
    loop_ = &loop;
    ++generation_;
  }
  loop_started_.SignalAll();
  loop.Run();
  // Every index is handed out; no worker may join any more, and those inside finish theirs.
  absl::MutexLock lock(&mutex_);
  loop_ = nullptr;
  while (busy_ != 0) workers_left_.Wait(&mutex_);
}

void ThreadPool::WorkerMain() {
  uint64_t seen = 0;  // the last loop this worker joined
  absl::MutexLock lock(&mutex_);
  for (;;) {
    while (!(stop_ || (loop_ != nullptr && generation_ != seen))) loop_started_.Wait(&mutex_);
    if (stop_) return;
    seen = generation_;
    Loop* loop = loop_;
    ++busy_;
    mutex_.Unlock();
    loop->Run();
    mutex_.Lock();
    if (--busy_ == 0) workers_left_.SignalAll();
  }
}

}  // namespace adit::core
