#include "server/graph_worker.h"

#include <pthread.h>

#include <chrono>
#include <iostream>
#include <vector>

#include "absl/strings/str_cat.h"
#include "backend/loop_closure/loop_closure_finder.h"
#include "core/steady_deadline.h"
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

bool GraphWorker::Push(Task task, const std::vector<int32_t>& robots) {
  {
    absl::MutexLock lock(&mutex_);
    if (stop_) return false;
    if (std::holds_alternative<RestoreTask>(task)) ++restores_pending_;
    queue_.push_back(std::move(task));
    stats_.enqueued += static_cast<int64_t>(robots.size());
    for (int32_t robot : robots) ++queued_[robot];
  }
  wake_.Signal();
  return true;
}

void GraphWorker::Enqueue(std::shared_ptr<const core::Submap> submap) {
  const int32_t robot = submap->id.robot;
  Push(AddSubmapTask{std::move(submap)}, {robot});
}

void GraphWorker::EnqueueRestore(std::vector<std::shared_ptr<const core::Submap>> submaps,
                                 std::vector<backend::Constraint> constraints) {
  std::vector<int32_t> robots;
  robots.reserve(submaps.size());
  for (const auto& submap : submaps) robots.push_back(submap->id.robot);
  Push(RestoreTask{std::move(submaps), std::move(constraints)}, robots);
}

void GraphWorker::Dequeued(int32_t robot) {
  const auto it = queued_.find(robot);
  if (it != queued_.end() && --it->second <= 0) queued_.erase(it);
}

void GraphWorker::WaitUntilIdle() {
  absl::MutexLock lock(&mutex_);
  while (!((queue_.empty() && !busy_) || stop_)) idle_.Wait(&mutex_);
}

void GraphWorker::WaitUntilRestored() {
  absl::MutexLock lock(&mutex_);
  while (!(restores_pending_ == 0 || stop_)) published_.Wait(&mutex_);
}

std::map<int32_t, int64_t> GraphWorker::QueuedByRobot() const {
  absl::MutexLock lock(&mutex_);
  return queued_;
}

absl::Status GraphWorker::OptimizeAfterQueued() {
  OptimizeTask task;
  std::future<absl::Status> result = task.done.get_future();
  if (!Push(std::move(task), {})) {
    return absl::FailedPreconditionError("the graph worker is shut down");
  }
  return result.get();
}

absl::StatusOr<core::ConstraintId> GraphWorker::AddConstraintAfterQueued(
    backend::Constraint constraint) {
  ConstraintTask task{std::move(constraint), {}};
  std::future<absl::StatusOr<core::ConstraintId>> result = task.done.get_future();
  if (!Push(std::move(task), {})) {
    return absl::FailedPreconditionError("the graph worker is shut down");
  }
  return result.get();
}

void GraphWorker::Shutdown() {
  {
    absl::MutexLock lock(&mutex_);
    stop_ = true;
    for (Task& task : queue_) {
      if (auto* optimize = std::get_if<OptimizeTask>(&task)) {
        optimize->done.set_value(absl::UnavailableError("the server is shutting down"));
      }
      if (auto* constraint = std::get_if<ConstraintTask>(&task)) {
        constraint->done.set_value(absl::UnavailableError("the server is shutting down"));
      }
    }
    queue_.clear();
    queued_.clear();
    restores_pending_ = 0;
  }
  wake_.SignalAll();
  idle_.SignalAll();
  published_.SignalAll();
  if (thread_.joinable()) thread_.join();
}

std::shared_ptr<const backend::MapSnapshot> GraphWorker::WaitForSnapshotAfter(
    uint64_t version, std::chrono::steady_clock::time_point deadline) const {
  absl::MutexLock lock(&mutex_);
  const absl::Time until = core::SteadyDeadline(deadline);
  while (!(stop_ || builder_.snapshot()->version > version) &&
         !published_.WaitWithDeadline(&mutex_, until)) {
  }
  return builder_.snapshot();
}

GraphWorkerStats GraphWorker::stats() const {
  absl::MutexLock lock(&mutex_);
  return stats_;
}

void GraphWorker::Run() {
  // Named so that its CPU time can be told apart (/proc/self/task/*/comm; bench/watch_bench).
  pthread_setname_np(pthread_self(), "adit-graph");
  for (;;) {
    Task task;
    bool more_submaps_waiting = false;
    {
      absl::MutexLock lock(&mutex_);
      while (!stop_ && queue_.empty()) wake_.Wait(&mutex_);
      if (stop_) break;
      task = std::move(queue_.front());
      queue_.pop_front();
      // Deferral is for a backlog of several robots: a lone robot's submaps keep one solve
      // each, so its map does not depend on how far the worker lags (the machine's speed).
      const auto* add = std::get_if<AddSubmapTask>(&task);
      if (add != nullptr && !queue_.empty() &&
          std::holds_alternative<AddSubmapTask>(queue_.front())) {
        const size_t look = std::min<size_t>(queue_.size(), 64);
        for (size_t k = 0; k < look && !more_submaps_waiting; ++k) {
          const auto* next = std::get_if<AddSubmapTask>(&queue_[k]);
          if (next == nullptr) break;
          more_submaps_waiting = next->submap->id.robot != add->submap->id.robot;
        }
      }
      busy_ = true;
    }
    std::visit([&](auto& t) { Process(t, more_submaps_waiting); }, task);
  }
  absl::MutexLock lock(&mutex_);
  busy_ = false;
  idle_.SignalAll();
}

void GraphWorker::Commit(const std::function<void(GraphWorkerStats&)>& record,
                         const std::vector<int32_t>& robots, bool restore) {
  absl::MutexLock lock(&mutex_);
  busy_ = false;
  record(stats_);
  for (int32_t robot : robots) Dequeued(robot);
  if (restore) --restores_pending_;
  published_.SignalAll();
  if (queue_.empty()) idle_.SignalAll();
}

void GraphWorker::Process(AddSubmapTask& task, bool more_submaps_waiting) {
  std::shared_ptr<const core::Submap> submap = std::move(task.submap);
  const core::SubmapId id = submap->id;
  // Behind several robots the queue holds more submaps: one solve per batch of them.
  if (before_add_) before_add_(id);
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
  Commit([&](GraphWorkerStats& stats) {
    ++stats.processed;
    if (defer) ++stats.deferred_solves;
    if (status.ok()) {
      const backend::UpdateStats& update = builder_.snapshot()->stats;
      stats.add_seconds += update.last_update_s;
      stats.commit_solve_seconds += update.last_optimize_s;
    }
    if (finder_ != nullptr) stats.loop_closure = finder_->stats();
    if (!status.ok()) {
      ++stats.failed;
      stats.last_error = std::string(status.message());
    }
  }, {id.robot});
}

void GraphWorker::Process(RestoreTask& task, bool /*more_submaps_waiting*/) {
  const auto start = std::chrono::steady_clock::now();
  const int64_t n = static_cast<int64_t>(task.submaps.size());
  std::vector<std::shared_ptr<const core::Submap>> submaps = task.submaps;
  std::vector<int32_t> robots;
  for (const auto& submap : submaps) robots.push_back(submap->id.robot);
  int64_t fallback_failed = 0;
  const absl::Status status =
      builder_.Restore(std::move(task.submaps), std::move(task.constraints));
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
  Commit([&](GraphWorkerStats& stats) {
    stats.processed += n;
    stats.restored += status.ok() ? n : 0;
    stats.restore_seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    stats.failed += fallback_failed;
    if (!status.ok()) stats.last_error = std::string(status.message());
  }, robots, /*restore=*/true);
}

void GraphWorker::Process(ConstraintTask& task, bool /*more_submaps_waiting*/) {
  absl::StatusOr<core::ConstraintId> id = builder_.AddConstraint(task.constraint);
  if (id.ok()) PersistConstraints(*builder_.snapshot());
  Commit([](GraphWorkerStats&) {});
  task.done.set_value(std::move(id));
}

void GraphWorker::Process(OptimizeTask& task, bool /*more_submaps_waiting*/) {
  const absl::Status status = builder_.Optimize();
  if (status.ok()) PersistConstraints(*builder_.snapshot());
  Commit([](GraphWorkerStats&) {});
  task.done.set_value(status);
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
