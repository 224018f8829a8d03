// A sparse lattice of tiles keyed by integer (tx, ty), each behind a shared pointer: the one
// tile container of the particles' maps (core::TiledOccupancyGrid) and the server's live map
// (backend::TiledMap), issue 11. Copying a table copies only its pointers, so copies share
// every tile; Mutable unshares (copies) a tile that another holder still refers to before
// handing it out for writing (copy on write), and writes in place a tile the table holds alone.
// Lookup is O(1): the tiles sit in a dense table over their bounding box (plus a margin), grown
// when a tile lands outside it (the RBPF's likelihood looks a tile up per beam end). A table
// whose box would be mostly empty slots (tiles far apart: a submap placed kilometres away) keeps
// its tiles in an ordered map instead, for good: lookup O(log n), memory O(tiles).
// Iteration visits the present tiles in (tx, ty) lexicographic order (tx first), the order of
// std::map<std::pair<int32_t, int32_t>, ...>, which TiledMap::ChangedSince and the wire use.
// Thread-safety: const access from many threads. Distinct tables may be written concurrently
// even when they share tiles (a shared tile is never written in place); one writer per table.
#pragma once

#include <algorithm>
#include <atomic>
#include <cstddef>
#include <cstdint>
#include <iterator>
#include <map>
#include <memory>
#include <stdexcept>
#include <unordered_set>
#include <utility>
#include <vector>

namespace adit::core {

using TileKey = std::pair<int32_t, int32_t>;  // (tx, ty)

template <class Tile>
class TileTable {
 public:
  using Ptr = std::shared_ptr<const Tile>;

  // The tile at (tx, ty); nullptr when absent.
  const Tile* Find(int32_t tx, int32_t ty) const {
    // The differences modulo 2^32 (no overflow), exact because the dense box lies within
    // ±kMaxDenseTile (< 2^30): 0 <= c < n only for a tile inside it.
    const int32_t cx = int32_t(uint32_t(tx) - uint32_t(x0_));
    const int32_t cy = int32_t(uint32_t(ty) - uint32_t(y0_));
    if (cx < 0 || cy < 0 || cx >= nx_ || cy >= ny_) {
      return sparse_mode_ ? FindSparse(tx, ty).get() : nullptr;
    }
    return dense_[size_t(cy) * size_t(nx_) + size_t(cx)].get();
  }
  // The pointer held at (tx, ty); an empty pointer when absent.
  const Ptr& Get(int32_t tx, int32_t ty) const {
    const int64_t i = DenseIndex(tx, ty);
    if (i < 0) return sparse_mode_ ? FindSparse(tx, ty) : kNone();
    return dense_[size_t(i)];
  }
  const Ptr& Get(const TileKey& key) const { return Get(key.first, key.second); }

  // The tile for writing: created (value-initialised) when absent, copied first when another
  // holder shares it. A tile given to Set is written in place once this table is its only
  // holder, so it must not have been created as a const object.
  Tile* Mutable(int32_t tx, int32_t ty) {
    Ptr& slot = Slot(tx, ty);
    if (slot == nullptr) {
      slot = std::make_shared<Tile>();
      ++size_;
    } else if (slot.use_count() != 1) {
      slot = std::make_shared<Tile>(*slot);  // copy on write: the other holders keep the original
    } else {
      // Sole holder: pairs with the release of the other holders' reference drops, so their
      // reads of this tile happen before our writes.
      std::atomic_thread_fence(std::memory_order_acquire);
    }
    return const_cast<Tile*>(slot.get());
  }
  // Places `tile` at (tx, ty) (nullptr erases).
  void Set(int32_t tx, int32_t ty, Ptr tile) {
    if (tile == nullptr) return Erase(tx, ty);
    Ptr& slot = Slot(tx, ty);
    size_ += slot == nullptr;
    slot = std::move(tile);
  }
  void Set(const TileKey& key, Ptr tile) { Set(key.first, key.second, std::move(tile)); }
  // Drops the tile at (tx, ty), if any (the table does not shrink).
  void Erase(int32_t tx, int32_t ty) {
    if (sparse_mode_) {
      size_ -= sparse_.erase(TileKey(tx, ty));
      return;
    }
    const int64_t i = DenseIndex(tx, ty);
    if (i < 0) return;
    Ptr& slot = dense_[size_t(i)];
    size_ -= slot != nullptr;
    slot.reset();
  }
  void clear() { *this = TileTable(); }

  // Present tiles.
  size_t size() const { return size_; }
  bool empty() const { return size_ == 0; }
  // std::map's look-ups, for callers that hold keys.
  size_t count(const TileKey& key) const { return Find(key.first, key.second) != nullptr; }
  const Ptr& at(const TileKey& key) const {
    const Ptr& tile = Get(key);
    if (tile == nullptr) throw std::out_of_range("TileTable::at: no tile there");
    return tile;
  }

  // Bytes of the table itself (slots or map nodes), without the tiles.
  int64_t TableBytes() const {
    return sparse_mode_ ? int64_t(sparse_.size()) * kSparseNodeBytes
                        : int64_t(dense_.size() * sizeof(Ptr));
  }
  // Bytes held by a set of tables: every table, plus each distinct tile once (tile_bytes(tile)).
  template <class TileBytes>
  static int64_t SharedBytes(const std::vector<const TileTable*>& tables, TileBytes tile_bytes) {
    std::unordered_set<const Tile*> distinct;
    int64_t bytes = 0;
    for (const TileTable* table : tables) {
      bytes += table->TableBytes();
      for (const auto& [key, tile] : *table) {
        if (distinct.insert(tile.get()).second) bytes += int64_t(tile_bytes(*tile));
      }
    }
    return bytes;
  }
  static int64_t SharedBytes(const std::vector<const TileTable*>& tables) {
    return SharedBytes(tables, [](const Tile&) { return sizeof(Tile); });
  }

  // Present tiles in (tx, ty) order; *it is a (key, pointer) pair by value.
  class const_iterator {
   public:
    using value_type = std::pair<TileKey, const Ptr&>;
    using reference = value_type;
    using difference_type = std::ptrdiff_t;
    using iterator_category = std::input_iterator_tag;  // *it is a value, not a reference
    const_iterator() = default;
    value_type operator*() const {
      if (table_->sparse_mode_) return {map_it_->first, map_it_->second};
      return {TileKey(int32_t(table_->x0_ + cx_), int32_t(table_->y0_ + cy_)),
              table_->DenseSlot(cx_, cy_)};
    }
    const_iterator& operator++() {
      if (table_->sparse_mode_) {
        ++map_it_;
      } else {
        ++cy_;
        SkipEmpty();
      }
      return *this;
    }
    const_iterator operator++(int) {
      const_iterator before = *this;
      ++*this;
      return before;
    }
    bool operator==(const const_iterator& o) const {
      return table_->sparse_mode_ ? map_it_ == o.map_it_ : cx_ == o.cx_ && cy_ == o.cy_;
    }

   private:
    friend class TileTable;
    // Column-major over the dense table: (tx, ty) order.
    void SkipEmpty() {
      while (cx_ < table_->nx_) {
        for (; cy_ < table_->ny_; ++cy_) {
          if (table_->DenseSlot(cx_, cy_) != nullptr) return;
        }
        cy_ = 0, ++cx_;
      }
    }
    const TileTable* table_ = nullptr;
    int64_t cx_ = 0, cy_ = 0;  // dense: the slot; end is (nx_, 0)
    typename std::map<TileKey, Ptr>::const_iterator map_it_{};
  };
  const_iterator begin() const { return Iterator(/*at_end=*/false); }
  const_iterator end() const { return Iterator(/*at_end=*/true); }

  // Extra tiles on each side when the dense table grows.
  static constexpr int kGrowMarginTiles = 2;
  // The dense table may hold this many slots whatever the tiles (1 MiB of pointers) ...
  static constexpr int64_t kDenseMinSlots = int64_t{1} << 16;
  // ... and beyond it at most this many slots per present tile; a growth past both goes sparse.
  static constexpr int64_t kDenseSlotsPerTile = 64;
  // The dense box stays within [-kMaxDenseTile, kMaxDenseTile]²; a tile beyond goes sparse.
  static constexpr int64_t kMaxDenseTile = (int64_t{1} << 30) - 1;

 private:
  static constexpr int64_t kSparseNodeBytes = 64;  // a std::map node of (key, pointer), roughly

  const_iterator Iterator(bool at_end) const {
    const_iterator it;
    it.table_ = this;
    if (sparse_mode_) {
      it.map_it_ = at_end ? sparse_.end() : sparse_.begin();
    } else if (at_end) {
      it.cx_ = nx_;
    } else {
      it.SkipEmpty();
    }
    return it;
  }
  static const Ptr& kNone() {
    static const Ptr none;
    return none;
  }
  // Out of line, cold and pure: inlined, the map's look-up costs the dense look-up's callers
  // registers (the RBPF's likelihood loop spilled and ran 4 % more instructions); as a call
  // not known to leave memory alone, it keeps them from hoisting the table's fields.
  [[gnu::noinline, gnu::cold, gnu::pure]] const Ptr& FindSparse(int32_t tx, int32_t ty) const {
    const auto it = sparse_.find(TileKey(tx, ty));
    return it == sparse_.end() ? kNone() : it->second;
  }
  // The index of (tx, ty) in the dense table; -1 outside it.
  int64_t DenseIndex(int32_t tx, int32_t ty) const {
    const int64_t cx = int64_t(tx) - x0_, cy = int64_t(ty) - y0_;
    if (cx < 0 || cy < 0 || cx >= nx_ || cy >= ny_) return -1;
    return cy * int64_t(nx_) + cx;
  }
  const Ptr& DenseSlot(int64_t cx, int64_t cy) const {
    return dense_[size_t(cy) * size_t(nx_) + size_t(cx)];
  }
  // The slot of (tx, ty), the dense table grown (or the table made sparse) to hold it.
  Ptr& Slot(int32_t tx, int32_t ty) {
    if (sparse_mode_) return sparse_[TileKey(tx, ty)];
    int64_t i = DenseIndex(tx, ty);
    if (i < 0) {
      const int64_t m = kGrowMarginTiles;
      const bool none = nx_ == 0;
      const int64_t x0 = none ? tx - m : std::min<int64_t>(x0_, tx - m);
      const int64_t y0 = none ? ty - m : std::min<int64_t>(y0_, ty - m);
      const int64_t x1 = none ? tx + m + 1 : std::max<int64_t>(int64_t(x0_) + nx_, tx + m + 1);
      const int64_t y1 = none ? ty + m + 1 : std::max<int64_t>(int64_t(y0_) + ny_, ty + m + 1);
      const bool beyond = x0 < -kMaxDenseTile || y0 < -kMaxDenseTile || x1 > kMaxDenseTile ||
                          y1 > kMaxDenseTile;
      const int64_t slots = beyond ? 0 : (x1 - x0) * (y1 - y0);  // < 2^62
      if (beyond || (slots > kDenseMinSlots && slots > kDenseSlotsPerTile * int64_t(size_ + 1))) {
        MakeSparse();
        return sparse_[TileKey(tx, ty)];
      }
      std::vector<Ptr> grown(size_t(x1 - x0) * size_t(y1 - y0));
      for (int64_t y = 0; y < ny_; ++y) {
        for (int64_t x = 0; x < nx_; ++x) {
          grown[size_t(y + y0_ - y0) * size_t(x1 - x0) + size_t(x + x0_ - x0)] =
              std::move(dense_[size_t(y) * size_t(nx_) + size_t(x)]);
        }
      }
      dense_ = std::move(grown);
      x0_ = int32_t(x0), y0_ = int32_t(y0), nx_ = int32_t(x1 - x0), ny_ = int32_t(y1 - y0);
      i = DenseIndex(tx, ty);
    }
    return dense_[size_t(i)];
  }
  void MakeSparse() {
    for (int64_t y = 0; y < ny_; ++y) {
      for (int64_t x = 0; x < nx_; ++x) {
        Ptr& slot = dense_[size_t(y) * size_t(nx_) + size_t(x)];
        if (slot != nullptr) sparse_.emplace(TileKey(int32_t(x0_ + x), int32_t(y0_ + y)), std::move(slot));
      }
    }
    dense_.clear();
    dense_.shrink_to_fit();
    x0_ = y0_ = nx_ = ny_ = 0;
    sparse_mode_ = true;
  }

  // Dense table over [x0_, x0_ + nx_) × [y0_, y0_ + ny_), row-major (a row per ty).
  int32_t x0_ = 0, y0_ = 0, nx_ = 0, ny_ = 0;
  std::vector<Ptr> dense_;
  // Sparse mode (the dense table is then empty).
  bool sparse_mode_ = false;
  std::map<TileKey, Ptr> sparse_;
  size_t size_ = 0;
};

}  // namespace adit::core
