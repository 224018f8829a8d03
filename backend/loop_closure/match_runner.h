// The matches of one step of a loop-closure search (internal to backend/loop_closure): the local
// candidates, the global or join search's alignments, or the support matches, run together on a
// pool of matcher_threads threads, the calling thread included (Cartographer's constraint builder
// runs its matchers on a thread pool the same way). A match is `to`'s points against `from`'s grid
// around a guess: the branch-and-bound correlative search in a window, the Ceres refinement, the
// verification on the overlap. The grids are fetched first, on the calling thread, without
// touching the cache (the missing ones built on the pool), and held until the tasks are gone;
// each match writes its own task (result and counters); then CommitMatches replays, in task
// order, what the serial search (matcher_threads = 1) would have done: the cache's lookups and
// insertions and the counters. So results and counters do not depend on the thread count.
// See docs/design.md, section "Parallel matching".
// Thread-safety: one thread at a time (the graph worker); the pool's threads only run matches
// over immutable grids and points.
#pragma once

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <vector>

#include "backend/loop_closure/loop_closure_finder.h"
#include "core/laser_scan.h"

namespace adit::core {
struct CorrelativeMatch;
struct ScanMatchResult;
class ThreadPool;
}  // namespace adit::core

namespace adit::backend::loop_closure {

struct CachedGrid;
class GridCache;

double SecondsSince(std::chrono::steady_clock::time_point t0);

// A submap's points thinned for the search and for the refinement.
struct MatchPoints {
  core::PointCloud2 search;  // adaptively thinned, for the correlative search
  core::PointCloud2 refine;  // voxel-filtered, for the refinement and the overlap
};

// One match: its inputs, its grid and its result slot.
struct MatchTask {
  // `to`'s points against `from`'s grid around `guess` (from_to), in the window.
  const core::Submap* from = nullptr;
  const core::Submap* to = nullptr;
  const MatchPoints* points = nullptr;  // of `to`
  core::Pose2 guess;
  double linear_window_m = 0, angular_window_rad = 0;
  double min_score = 0, min_overlap_mean = 0, min_overlap_fraction = 0;
  // Set by RunMatches.
  std::shared_ptr<const CachedGrid> grid;  // held while the task lives; null: unusable submap
  bool matched = false;
  ConstraintProposal proposal;  // when matched
  // Counters and times of this match, merged into LoopClosureStats by CommitMatches.
  struct Stats {
    int64_t candidates = 0, rejected_overlap = 0, budget_exhausted = 0;
    double seconds_search = 0, seconds_refine = 0;
  } stats;
};

class MatchRunner {
 public:
  // Starts options.matcher_threads - 1 threads. `options`, `cache` and `stats` must outlive it.
  MatchRunner(const LoopClosureOptions& options, GridCache* cache, LoopClosureStats* stats);
  ~MatchRunner();

  MatchPoints PointsFor(const core::Submap& submap) const;
  // Runs the tasks' matches on the pool: fetches their grids from the cache without touching it
  // (the missing ones built on the pool), then matches, each task into its own slot. Accounts
  // nothing: CommitMatches does.
  void RunMatches(std::vector<MatchTask>* tasks);
  // Accounts the first `n` tasks as the serial search would have run them, in order: the grid
  // cache's lookups and insertions (LRU, evictions), the counters.
  void CommitMatches(const std::vector<MatchTask>& tasks, size_t n);

 private:
  // One match, reading only the task, its grid and the options (so tasks can run concurrently).
  void Match(MatchTask* task) const;
  // Its steps: the correlative search in the task's window (a pose above min_score), then the
  // refinement of that pose.
  bool Search(MatchTask* task, core::CorrelativeMatch* coarse) const;
  bool Refine(MatchTask* task, const core::CorrelativeMatch& coarse,
              core::ScanMatchResult* fine) const;

  const LoopClosureOptions& options_;
  GridCache& cache_;
  LoopClosureStats& stats_;
  std::unique_ptr<core::ThreadPool> pool_;
};

}  // namespace adit::backend::loop_closure
