#include "backend/loop_closure/grid_cache.h"

#include <algorithm>
#include <utility>

#include "backend/loop_closure/loop_closure_finder.h"

namespace adit::backend::loop_closure {

CachedGrid::CachedGrid(core::ProbabilityGrid g, int depth)
    : grid(std::move(g)), matcher(grid, depth) {
  bytes = grid.cells().capacity() * sizeof(uint16_t) + matcher.memory_bytes();
}

std::shared_ptr<const CachedGrid> CachedGrid::Build(const core::Submap& submap, int depth) {
  auto grid = core::ProbabilityGrid::FromBytes(submap.grid_geometry, submap.grid_cells.Decode());
  if (!grid.ok() || grid->empty()) return nullptr;
  return std::make_shared<const CachedGrid>(std::move(*grid), depth);
}

GridCache::GridCache(const LoopClosureOptions& options, LoopClosureStats* stats)
    : options_(options), stats_(*stats) {}

std::shared_ptr<const CachedGrid> GridCache::Peek(const core::SubmapId& id) const {
  const auto it = cache_.find(id);
  return it != cache_.end() ? it->second.grid : nullptr;
}

void GridCache::Touch(const core::SubmapId& id, const std::shared_ptr<const CachedGrid>& grid) {
  const auto it = cache_.find(id);
  if (it != cache_.end()) {
    lru_.splice(lru_.begin(), lru_, it->second.lru_it);
    return;
  }
  if (grid == nullptr) return;
  ++stats_.grids_built;
  lru_.push_front(id);
  cache_bytes_ += grid->bytes;
  cache_[id] = CacheEntry{grid, lru_.begin()};
  const double max_bytes = options_.cache.max_mb * 1024.0 * 1024.0;
  while (cache_.size() > 1 && (int(cache_.size()) > std::max(1, options_.cache.capacity) ||
                               double(cache_bytes_) > max_bytes)) {
    auto victim = cache_.find(lru_.back());
    cache_bytes_ -= victim->second.grid->bytes;
    cache_.erase(victim);
    lru_.pop_back();
  }
}

}  // namespace adit::backend::loop_closure
