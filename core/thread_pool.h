// A fixed pool of threads for data-parallel loops (the loop-closure search's matches; Cartographer
// runs its constraint matching on a pool the same way). ParallelFor(n, fn) calls fn(i) exactly once
// for every i in [0, n), on the pool's workers and on the calling thread, and returns when every
// call has returned; what fn wrote is then visible to the caller. Indices are handed out one at a
// time in increasing order to whichever thread is free (tasks of uneven cost balance), so which
// thread runs an index is unspecified: for a deterministic result, fn writes to a slot of its own
// (index i) and the caller merges the slots in index order afterwards.
// num_threads counts the calling thread: ThreadPool(1) starts no worker and ParallelFor runs
// fn(0), fn(1), ... inline, in order.
// Thread-safety: ParallelFor may be called from any thread; concurrent calls run one after the
// other. fn must not call ParallelFor on the same pool (it would wait for itself) and must not
// throw. The destructor must not run concurrently with ParallelFor. The pool's state is guarded
// by mutex_ (checked by clang's -Wthread-safety, scripts/check-thread-safety.sh).
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <thread>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/synchronization/mutex.h"

namespace adit::core {

class ThreadPool {
 public:
  // num_threads >= 1 (smaller values are taken as 1): num_threads - 1 workers are started.
  explicit ThreadPool(int num_threads);
  ~ThreadPool();  // stops and joins the workers
  ThreadPool(const ThreadPool&) = delete;
  ThreadPool& operator=(const ThreadPool&) = delete;

  // Threads that run a loop, the caller included.
  int num_threads() const { return int(workers_.size()) + 1; }

  void ParallelFor(size_t n, const std::function<void(size_t)>& fn)
      ABSL_LOCKS_EXCLUDED(call_mutex_, mutex_);

 private:
  struct Loop;
  void WorkerMain() ABSL_LOCKS_EXCLUDED(mutex_);

  absl::Mutex call_mutex_ ABSL_ACQUIRED_BEFORE(mutex_);  // one loop at a time
  absl::Mutex mutex_;
  absl::CondVar loop_started_;  // workers wait for a loop (or stop_)
  absl::CondVar workers_left_;  // the caller waits for busy_ == 0
  Loop* loop_ ABSL_GUARDED_BY(mutex_) = nullptr;  // the running loop, null between loops
  uint64_t generation_ ABSL_GUARDED_BY(mutex_) = 0;  // loops started so far
  int busy_ ABSL_GUARDED_BY(mutex_) = 0;             // workers inside loop_
  bool stop_ ABSL_GUARDED_BY(mutex_) = false;
  std::vector<std::thread> workers_;
};

}  // namespace adit::core
