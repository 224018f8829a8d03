#include "server/graph_worker.h"

#include <pthread.h>

#include <chrono>
#include <iostream>
#include <vector>

#include "absl/strings/str_cat.h"
#include "backend/loop_closure/loop_closure_finder.h"
#include "server/submap_store.h"

namespace adit::server {
namespace {

bool SameConstraint(const backend::Constraint& a, const backend::Constraint& b) {
  return a.from == b.from && a.to == b.to && a.type == b.type && a.status == b.status &&
         a.from_to.vector() == b.from_to.vector() && a.information == b.information &&
         a.level == b.level && a.log_likelihood == b.log_likelihood &&
         a.accept_cost == b.accept_cost;
}

}  // namespace

GraphWorker::GraphWorker(const backend::MapBuilderOptions& options,
                         const backend::LoopClosureOptions& loop_closure, SubmapStore* store)
    : builder_(options), store_(store), max_deferred_solves_(std::max(0, options.max_deferred_solves)) {
  // Loop closures within and between robots (backend/loop_closure).
  if (options.search_loop_closures) {
    auto finder = std::make_unique<backend::LoopClosureFinder>(loop_closure);
    finder_ = finder.get();
    builder_.SetConstraintFinder(std::move(finder));
  }
  if (store_) {
    auto stored = store_->Constraints();
    if (stored.ok()) {
      for (const backend::Constraint& c : *stored) persisted_[c.id.value] = c;
    }
  }
  thread_ = std::thread([this] { Run(); });
}

GraphWorker::~GraphWorker() { Shutdown(); }

void GraphWorker::Enqueue(std::shared_ptr<const core::Submap> submap) {
  {
    std::lock_guard lock(mutex_);
    if (stop_) return;
    queue_.push_back(Task{std::move(submap), nullptr, nullptr, nullptr});
    ++stats_.enqueued;
  }
  wake_.notify_one();
}

void GraphWorker::EnqueueRestore(std::vector<std::shared_ptr<const core::Submap>> submaps,
                                 std::vector<backend::Constraint> constraints) {
  auto batch = std::make_shared<RestoreBatch>(RestoreBatch{std::move(submaps), std::move(constraints)});
  {
    std::lock_guard lock(mutex_);
    if (stop_) return;
    stats_.enqueued += static_cast<int64_t>(batch->submaps.size());
    queue_.push_back(Task{nullptr, nullptr, std::move(batch), nullptr});
  }
  wake_.notify_one();
}

void GraphWorker::WaitUntilIdle() {
  std::unique_lock lock(mutex_);
  idle_.wait(lock, [this] { return (queue_.empty() && !busy_) || stop_; });
}

absl::Status GraphWorker::OptimizeAfterQueued() {
  auto done = std::make_shared<std::promise<absl::Status>>();
  std::future<absl::Status> result = done->get_future();
  {
    std::lock_guard lock(mutex_);
    if (stop_) return absl::FailedPreconditionError("the graph worker is shut down");
    queue_.push_back(Task{nullptr, done, nullptr, nullptr});
  }
  wake_.notify_one();
  return result.get();
}

absl::StatusOr<core::ConstraintId> GraphWorker::AddConstraintAfterQueued(
    backend::Constraint constraint) {
  auto task = std::make_shared<ConstraintTask>();
  task->constraint = std::move(constraint);
  std::future<absl::StatusOr<core::ConstraintId>> result = task->done.get_future();
  {
    std::lock_guard lock(mutex_);
    if (stop_) return absl::FailedPreconditionError("the graph worker is shut down");
    queue_.push_back(Task{nullptr, nullptr, nullptr, std::move(task)});
  }
  wake_.notify_one();
  return result.get();
}

void GraphWorker::Shutdown() {
  {
    std::lock_guard lock(mutex_);
    stop_ = true;
    for (Task& task : queue_) {
      if (task.done) task.done->set_value(absl::UnavailableError("the server is shutting down"));
      if (task.constraint) {
        task.constraint->done.set_value(absl::UnavailableError("the server is shutting down"));
      }
    }
    queue_.clear();
  }
  wake_.notify_all();
  idle_.notify_all();
  published_.notify_all();
  if (thread_.joinable()) thread_.join();
}

std::shared_ptr<const backend::MapSnapshot> GraphWorker::WaitForSnapshotAfter(
    uint64_t version, std::chrono::steady_clock::time_point deadline) const {
  std::unique_lock lock(mutex_);
  published_.wait_until(lock, deadline,
                        [&] { return stop_ || builder_.snapshot()->version > version; });
  return builder_.snapshot();
}

GraphWorkerStats GraphWorker::stats() const {
  std::lock_guard lock(mutex_);
  return stats_;
}

void GraphWorker::Run() {
  // Named so that its CPU time can be told apart (/proc/self/task/*/comm; bench/watch_bench).
  pthread_setname_np(pthread_self(), "adit-graph");
  for (;;) {
    Task task;
    bool more_submaps_waiting = false;
    {
      std::unique_lock lock(mutex_);
      wake_.wait(lock, [this] { return stop_ || !queue_.empty(); });
      if (stop_) break;
      task = std::move(queue_.front());
      queue_.pop_front();
      // Deferral is for a backlog of several robots: a lone robot's submaps keep one solve
      // each, so its map does not depend on how far the worker lags (the machine's speed).
      if (task.submap != nullptr && !queue_.empty() && queue_.front().submap != nullptr) {
        const size_t look = std::min<size_t>(queue_.size(), 64);
        for (size_t k = 0; k < look && queue_[k].submap != nullptr && !more_submaps_waiting; ++k) {
          more_submaps_waiting = queue_[k].submap->id.robot != task.submap->id.robot;
        }
      }
      busy_ = true;
    }
    if (task.restore != nullptr) {
      const auto start = std::chrono::steady_clock::now();
      const int64_t n = static_cast<int64_t>(task.restore->submaps.size());
      std::vector<std::shared_ptr<const core::Submap>> submaps = task.restore->submaps;
      int64_t fallback_failed = 0;
      const absl::Status status =
          builder_.Restore(std::move(task.restore->submaps), std::move(task.restore->constraints));
      if (status.ok()) {
        PersistConstraints(*builder_.snapshot());
      } else {
        // A refused restore leaves the builder empty: nothing stored is lost, the submaps are
        // searched again one by one (the slow path of a store without decisions).
        std::cerr << "adit-server: graph worker: restore: " << status
                  << "; searching the stored submaps again" << std::endl;
        for (std::shared_ptr<const core::Submap>& submap : submaps) {
          const core::SubmapId id = submap->id;
          if (builder_.AddSubmap(std::move(submap)).ok()) {
            PersistConstraints(*builder_.snapshot(), std::make_pair(id.robot, id.index + 1));
          } else {
            ++fallback_failed;
          }
        }
      }
      std::lock_guard lock(mutex_);
      busy_ = false;
      published_.notify_all();
      stats_.processed += n;
      stats_.restored += status.ok() ? n : 0;
      stats_.restore_seconds =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
      stats_.failed += fallback_failed;
      if (!status.ok()) stats_.last_error = std::string(status.message());
      if (queue_.empty()) idle_.notify_all();
      continue;
    }
    if (task.constraint != nullptr) {
      absl::StatusOr<core::ConstraintId> id = builder_.AddConstraint(task.constraint->constraint);
      if (id.ok()) PersistConstraints(*builder_.snapshot());
      {
        std::lock_guard lock(mutex_);
        busy_ = false;
        published_.notify_all();
        if (queue_.empty()) idle_.notify_all();
      }
      task.constraint->done.set_value(std::move(id));
      continue;
    }
    if (task.submap == nullptr) {
      const absl::Status status = builder_.Optimize();
      if (status.ok()) PersistConstraints(*builder_.snapshot());
      {
        std::lock_guard lock(mutex_);
        busy_ = false;
        published_.notify_all();
        if (queue_.empty()) idle_.notify_all();
      }
      task.done->set_value(status);
      continue;
    }
    std::shared_ptr<const core::Submap> submap = std::move(task.submap);
    const core::SubmapId id = submap->id;
    // Behind several robots the queue holds more submaps: one solve per batch of them.
    const bool defer = more_submaps_waiting && deferred_in_row_ < max_deferred_solves_;
    deferred_in_row_ = defer ? deferred_in_row_ + 1 : 0;
    const absl::Status status = builder_.AddSubmap(std::move(submap), defer);
    if (status.ok()) {
      // Its decisions and "decided" together: a restart restores it without searching.
      PersistConstraints(*builder_.snapshot(), std::make_pair(id.robot, id.index + 1));
    } else {
      std::cerr << "adit-server: graph worker: submap " << id.ToString() << ": " << status
                << std::endl;
    }
    {
      std::lock_guard lock(mutex_);
      busy_ = false;
      published_.notify_all();
      ++stats_.processed;
      if (defer) ++stats_.deferred_solves;
      if (status.ok()) {
        const backend::UpdateStats& update = builder_.snapshot()->stats;
        stats_.add_seconds += update.last_update_s;
        stats_.commit_solve_seconds += update.last_optimize_s;
      }
      if (finder_ != nullptr) stats_.loop_closure = finder_->stats();
      if (!status.ok()) {
        ++stats_.failed;
        stats_.last_error = std::string(status.message());
      }
      if (queue_.empty()) idle_.notify_all();
    }
  }
  std::lock_guard lock(mutex_);
  busy_ = false;
  idle_.notify_all();
}

void GraphWorker::PersistConstraints(const backend::MapSnapshot& snapshot,
                                     std::optional<std::pair<int32_t, int64_t>> decided) {
  if (!store_) return;
  std::vector<backend::Constraint> changed;
  for (const backend::Constraint& c : snapshot.constraints) {
    const auto it = persisted_.find(c.id.value);
    if (it == persisted_.end() || !SameConstraint(it->second, c)) changed.push_back(c);
  }
  if (changed.empty() && !decided) return;
  if (const absl::Status s = store_->PutConstraints(changed, decided); !s.ok()) {
    std::cerr << "adit-server: graph worker: " << s << std::endl;
    return;
  }
  for (const backend::Constraint& c : changed) persisted_[c.id.value] = c;
}

}  // namespace adit::server
