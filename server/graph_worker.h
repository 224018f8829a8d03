// The server's single graph worker (Cartographer's "one writer thread"): one thread owns all
// mutation of the backend::MapBuilder and takes submaps from a FIFO queue; readers call
// snapshot() and never wait for an optimisation (DESIGN.md data flow steps 4-5). After each
// update the worker records the back-end's constraints that changed in the SubmapStore.
// Behind several robots (submaps of other robots queued behind the one being added) the
// bounded solve is deferred for up to MapBuilderOptions::max_deferred_solves submaps in a row,
// so the solve over the whole graph is paid per batch (GraphWorkerStats::deferred_solves).
// Submaps in the queue are already durable, so Shutdown() may drop the ones not yet processed:
// they are replayed from the store at the next start.
// Thread-safety: Enqueue, WaitUntilIdle, OptimizeAfterQueued, AddConstraintAfterQueued, snapshot,
// stats and Shutdown are thread-safe.
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <future>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "backend/loop_closure/loop_closure_finder.h"
#include "backend/map_builder.h"
#include "backend/map_snapshot.h"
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
  void Enqueue(std::shared_ptr<const core::Submap> submap);

  // Queues the restore of a stored map whose decisions are stored (MapBuilder::Restore: no
  // loop-closure search, one solve). Must come before any Enqueue of the same robots' later
  // submaps. A refused restore (stored constraints that do not fit) leaves nothing half-applied:
  // its submaps are then added one by one with the search; its message is stats().last_error.
  void EnqueueRestore(std::vector<std::shared_ptr<const core::Submap>> submaps,
                      std::vector<backend::Constraint> constraints);

  // Blocks until the queue is empty and the worker is not processing anything.
  void WaitUntilIdle();

  // Queues a full optimisation behind every submap queued so far and blocks until it ran
  // (FailedPrecondition after Shutdown()). Thread-safe.
  absl::Status OptimizeAfterQueued();

  // Queues a constraint between present submaps (an operator's, or a test's: e.g. an active
  // inter-robot constraint that joins two components) behind every submap queued so far and
  // blocks until the builder added it (MapBuilder::AddConstraint: bounded re-optimisation, a new
  // snapshot, recorded in the store). Returns its id; FailedPrecondition after Shutdown().
  absl::StatusOr<core::ConstraintId> AddConstraintAfterQueued(backend::Constraint constraint);

  // Stops the thread after the submap in progress; drops what is still queued. Idempotent.
  void Shutdown();

  std::shared_ptr<const backend::MapSnapshot> snapshot() const { return builder_.snapshot(); }
  // Blocks until a snapshot newer than `version` is published, `deadline` passes or the worker
  // shuts down; returns the latest snapshot (newer or not). For followers of the map (the
  // MapPublisher): they wait without polling and never block the worker.
  std::shared_ptr<const backend::MapSnapshot> WaitForSnapshotAfter(
      uint64_t version, std::chrono::steady_clock::time_point deadline) const;
  GraphWorkerStats stats() const;

 private:
  void Run();
  void PersistConstraints(const backend::MapSnapshot& snapshot,
                          std::optional<std::pair<int32_t, int64_t>> decided = std::nullopt);

  backend::MapBuilder builder_;
  const backend::LoopClosureFinder* finder_ = nullptr;  // owned by builder_; read by the worker
  SubmapStore* store_;
  mutable std::mutex mutex_;
  std::condition_variable wake_;
  std::condition_variable idle_;
  mutable std::condition_variable published_;  // a task ended (a snapshot may be new)
  // A queued task: a submap to add, a stored map to restore, a constraint to add, or (none of
  // these) a full optimisation whose result goes to `done`.
  struct RestoreBatch {
    std::vector<std::shared_ptr<const core::Submap>> submaps;
    std::vector<backend::Constraint> constraints;
  };
  struct ConstraintTask {
    backend::Constraint constraint;
    std::promise<absl::StatusOr<core::ConstraintId>> done;
  };
  struct Task {
    std::shared_ptr<const core::Submap> submap;
    std::shared_ptr<std::promise<absl::Status>> done;
    std::shared_ptr<RestoreBatch> restore;
    std::shared_ptr<ConstraintTask> constraint;
  };
  std::deque<Task> queue_;
  bool busy_ = false;
  const int max_deferred_solves_;  // MapBuilderOptions::max_deferred_solves
  int deferred_in_row_ = 0;        // worker thread only
  bool stop_ = false;
  GraphWorkerStats stats_;
  // Worker thread only: what the store holds of each constraint (to write only changes).
  std::map<int64_t, backend::Constraint> persisted_;
  std::thread thread_;
};

}  // namespace adit::server
