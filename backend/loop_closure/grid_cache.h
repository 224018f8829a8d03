// The loop-closure search's cache of candidate grids (internal to backend/loop_closure): each
// older submap's probability grid with its branch-and-bound search stack, built once and kept,
// the least recently used evicted beyond cache_capacity entries or cache_max_mb bytes. A cached
// grid is immutable and shared (shared_ptr) by the matches that use it, so an eviction never frees
// a grid in use. The match runner (match_runner.h) looks grids up without touching the cache,
// then replays the serial search's accesses (Touch) in candidate order.
// Thread-safety: one thread at a time (the graph worker); a CachedGrid may be read concurrently.
#pragma once

#include <cstddef>
#include <list>
#include <memory>
#include <unordered_map>

#include "backend/loop_closure/loop_closure_finder.h"
#include "core/matching/correlative_scan_matcher.h"
#include "core/matching/probability_grid.h"

namespace adit::backend::loop_closure {

// A grid and its search stack: immutable, shared by concurrent matches.
struct CachedGrid {
  core::ProbabilityGrid grid;
  core::FastCorrelativeScanMatcher matcher;  // searched with the const Match (own scratch)
  size_t bytes = 0;
  CachedGrid(core::ProbabilityGrid g, int depth);
  // `submap`'s decoded grid with its search stack of `depth` levels; null when the grid is
  // unusable (undecodable or empty).
  static std::shared_ptr<const CachedGrid> Build(const core::Submap& submap, int depth);
};

class GridCache {
 public:
  // `options` and `stats` (grids_built) must outlive the cache.
  GridCache(const LoopClosureOptions& options, LoopClosureStats* stats);

  // The cached grid of `id`, or null; leaves the cache as it is.
  std::shared_ptr<const CachedGrid> Peek(const core::SubmapId& id) const;
  // The serial search's cache access for `id`: a hit moves it to the front; a miss inserts
  // `grid` (if usable) and evicts the least recently used beyond the bounds.
  void Touch(const core::SubmapId& id, const std::shared_ptr<const CachedGrid>& grid);

 private:
  struct CacheEntry {
    std::shared_ptr<const CachedGrid> grid;
    std::list<core::SubmapId>::iterator lru_it;
  };
  const LoopClosureOptions& options_;
  LoopClosureStats& stats_;
  std::list<core::SubmapId> lru_;
  std::unordered_map<core::SubmapId, CacheEntry> cache_;
  size_t cache_bytes_ = 0;
};

}  // namespace adit::backend::loop_closure
