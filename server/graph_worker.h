// The server's single graph worker (Cartographer's "one writer thread"): one thread owns all
// mutation of the backend::MapBuilder and takes submaps from a FIFO queue; readers call
// snapshot() and never wait for an optimisation (docs/design.md data flow steps 4-5). After each
// update the worker records the back-end's constraints that changed in the SubmapStore.
// Behind several robots (submaps of other robots queued behind the one being added) the
// bounded solve is deferred for up to MapBuilderOptions::max_deferred_solves submaps in a row,
// so the solve over the whole graph is paid per batch (GraphWorkerStats::deferred_solves).
// Submaps in the queue are already durable, so Shutdown() may drop the ones not yet processed:
// they are replayed from the store at the next start.
// A queued task is one of four kinds (a std::variant): a submap to add, a stored map to restore,
// a constraint to add, a full optimisation; each runs on the builder, then one epilogue commits
// its outcome (busy_, stats, the waiters' wake-ups) under the lock and answers its caller.
// The backlog (submaps queued or being added) is counted per robot: QueuedByRobot().
// Thread-safety: Enqueue, WaitUntilIdle, WaitUntilRestored, QueuedByRobot, OptimizeAfterQueued,
// AddConstraintAfterQueued, snapshot, stats and Shutdown are thread-safe. The queue, the backlog
// and the stats are guarded by mutex_ (checked by clang's -Wthread-safety); the builder,
// persisted_ and the test hook belong to the worker thread.
#pragma once

#include <chrono>
#include <cstdint>
#include <deque>
#include <functional>
#include <future>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <thread>
#include <variant>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "backend/loop_closure/loop_closure_finder.h"
#include "backend/map_builder.h"
#include "backend/types/map_snapshot.h"
#include "core/submap.h"

namespace adit::server {

class SubmapStore;

struct GraphWorkerStats {
  int64_t enqueued = 0;
  int64_t processed = 0;    // AddSubmap returned (ok or not)
  int64_t restored = 0;     // submaps restored with their stored decisions (no search)
  double restore_seconds = 0;
  int64_t failed = 0;       // AddSubmap returned an error
  int64_t deferred_solves = 0;  // submaps added without their solve, more waiting behind them
  // Where the graph's time goes (sums over every AddSubmap): its wall time, of which the
  // bounded solve of its commit (the loop-closure search's and the data association's time are
  // in loop_closure.seconds and the snapshot's stats.association.seconds).
  double add_seconds = 0;
  double commit_solve_seconds = 0;
  std::string last_error;
  // The loop-closure finder's counters (local and global searches), as of the last submap.
  backend::LoopClosureStats loop_closure;
};

class GraphWorker {
 public:
  // `store` (may be null) receives the back-end's constraints; it must outlive the worker.
  GraphWorker(const backend::MapBuilderOptions& options,
              const backend::LoopClosureOptions& loop_closure, SubmapStore* store);
  ~GraphWorker();  // Shutdown()
  GraphWorker(const GraphWorker&) = delete;
  GraphWorker& operator=(const GraphWorker&) = delete;

  // Queues a submap (its id.robot already the dense robot id). Ignored after Shutdown().
  void Enqueue(std::shared_ptr<const core::Submap> submap) ABSL_LOCKS_EXCLUDED(mutex_);

  // Queues the restore of a stored map whose decisions are stored (MapBuilder::Restore: no
  // loop-closure search, one solve). Must come before any Enqueue of the same robots' later
  // submaps. A refused restore (stored constraints that do not fit) leaves nothing half-applied:
  // its submaps are then added one by one with the search; its message is stats().last_error.
  void EnqueueRestore(std::vector<std::shared_ptr<const core::Submap>> submaps,
                      std::vector<backend::Constraint> constraints) ABSL_LOCKS_EXCLUDED(mutex_);

  // Blocks until the queue is empty and the worker is not processing anything.
  void WaitUntilIdle() ABSL_LOCKS_EXCLUDED(mutex_);
  // Blocks until every queued restore (EnqueueRestore) is in the graph (or the worker shut
  // down); the submaps queued behind it may still be waiting. The server serves from then on.
  void WaitUntilRestored() ABSL_LOCKS_EXCLUDED(mutex_);
  // Per robot id, its submaps queued or being added (the graph's backlog; absent: none).
  std::map<int32_t, int64_t> QueuedByRobot() const ABSL_LOCKS_EXCLUDED(mutex_);
  // Tests: runs on the worker thread before each submap added with the search (AddSubmap, not
  // the restore), e.g. to hold the graph behind a backlog. Set before anything is queued.
  void SetBeforeAddForTesting(std::function<void(const core::SubmapId&)> hook) {
    before_add_ = std::move(hook);
  }

  // Queues a full optimisation behind every submap queued so far and blocks until it ran
  // (FailedPrecondition after Shutdown()). Thread-safe.
  absl::Status OptimizeAfterQueued() ABSL_LOCKS_EXCLUDED(mutex_);

  // Queues a constraint between present submaps (an operator's, or a test's: e.g. an active
  // inter-robot constraint that joins two components) behind every submap queued so far and
  // blocks until the builder added it (MapBuilder::AddConstraint: bounded re-optimisation, a new
  // snapshot, recorded in the store). Returns its id; FailedPrecondition after Shutdown().
  absl::StatusOr<core::ConstraintId> AddConstraintAfterQueued(backend::Constraint constraint)
      ABSL_LOCKS_EXCLUDED(mutex_);

  // Stops the thread after the submap in progress; drops what is still queued. Idempotent.
  void Shutdown() ABSL_LOCKS_EXCLUDED(mutex_);

  std::shared_ptr<const backend::MapSnapshot> snapshot() const { return builder_.snapshot(); }
  // Blocks until a snapshot newer than `version` is published, `deadline` passes or the worker
  // shuts down; returns the latest snapshot (newer or not). For followers of the map (the
  // MapPublisher): they wait without polling and never block the worker.
  std::shared_ptr<const backend::MapSnapshot> WaitForSnapshotAfter(
      uint64_t version, std::chrono::steady_clock::time_point deadline) const
      ABSL_LOCKS_EXCLUDED(mutex_);
  GraphWorkerStats stats() const ABSL_LOCKS_EXCLUDED(mutex_);

 private:
  // The queued tasks.
  struct AddSubmapTask {
    std::shared_ptr<const core::Submap> submap;
  };
  struct RestoreTask {  // a stored map with its decisions (MapBuilder::Restore)
    std::vector<std::shared_ptr<const core::Submap>> submaps;
    std::vector<backend::Constraint> constraints;
  };
  struct ConstraintTask {
    backend::Constraint constraint;
    std::promise<absl::StatusOr<core::ConstraintId>> done;
  };
  struct OptimizeTask {  // a full optimisation
    std::promise<absl::Status> done;
  };
  using Task = std::variant<AddSubmapTask, RestoreTask, ConstraintTask, OptimizeTask>;

  void Run() ABSL_LOCKS_EXCLUDED(mutex_);
  // Queues a task holding `robots`' submaps (one entry per submap; false after Shutdown(): it
  // is dropped) and wakes the worker.
  bool Push(Task task, const std::vector<int32_t>& robots) ABSL_LOCKS_EXCLUDED(mutex_);
  // Under the lock: `robot`'s submap has left the backlog.
  void Dequeued(int32_t robot) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mutex_);
  // Each task's work on the builder, then Commit().
  void Process(AddSubmapTask& task, bool more_submaps_waiting);
  void Process(RestoreTask& task, bool more_submaps_waiting);
  void Process(ConstraintTask& task, bool more_submaps_waiting);
  void Process(OptimizeTask& task, bool more_submaps_waiting);
  // The shared epilogue of every task: not busy any more, `record` its stats, wake the
  // snapshot's followers (and WaitUntilIdle's callers when the queue is empty); `robots`'
  // submaps (one entry each) leave the backlog, and with `restore` a restore is done.
  void Commit(const std::function<void(GraphWorkerStats&)>& record,
              const std::vector<int32_t>& robots = {}, bool restore = false)
      ABSL_LOCKS_EXCLUDED(mutex_);
  void PersistConstraints(const backend::MapSnapshot& snapshot,
                          std::optional<std::pair<int32_t, int64_t>> decided = std::nullopt);

  backend::MapBuilder builder_;
  const backend::LoopClosureFinder* finder_ = nullptr;  // owned by builder_; read by the worker
  SubmapStore* store_;
  mutable absl::Mutex mutex_;
  absl::CondVar wake_;
  absl::CondVar idle_;
  mutable absl::CondVar published_;  // a task ended (a snapshot may be new)
  std::deque<Task> queue_ ABSL_GUARDED_BY(mutex_);
  bool busy_ ABSL_GUARDED_BY(mutex_) = false;
  const int max_deferred_solves_;  // MapBuilderOptions::max_deferred_solves
  int deferred_in_row_ = 0;        // worker thread only
  bool stop_ ABSL_GUARDED_BY(mutex_) = false;
  GraphWorkerStats stats_ ABSL_GUARDED_BY(mutex_);
  std::map<int32_t, int64_t> queued_ ABSL_GUARDED_BY(mutex_);  // QueuedByRobot()
  int restores_pending_ ABSL_GUARDED_BY(mutex_) = 0;           // queued or running
  std::function<void(const core::SubmapId&)> before_add_;      // SetBeforeAddForTesting
  // Worker thread only: what the store holds of each constraint (to write only changes).
  std::map<int64_t, backend::Constraint> persisted_;
  std::thread thread_;
};

}  // namespace adit::server
