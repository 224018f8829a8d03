// The cells of a submap's grid (OccupancyGrid::ToBytes() encoding, row-major) held
// deflate-compressed in memory (zlib, run-length strategy). A submap's grid is its scans'
// bounding box and mostly unknown or free: fr-campus's 555 submaps (82 m beams) take 554 MB as
// bytes and 50 MB compressed, so every holder of submaps (the server's snapshots, the client's
// upload queue) keeps ~11x less. Decoding costs ~2 ms per MB of cells; the matcher decodes once per
// grid it caches, the global map once per submap it draws.
// Thread-safety: immutable after construction; copies share the compressed bytes.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/statusor.h"

namespace adit::core {

class GridCells {
 public:
  GridCells() = default;
  explicit GridCells(std::string_view cells);
  explicit GridCells(const std::vector<uint8_t>& cells);

  // The cells as they were given.
  std::vector<uint8_t> Decode() const;
  void DecodeInto(std::vector<uint8_t>* cells) const;
  std::string DecodeToString() const;

  size_t size() const { return cell_count_; }  // number of cells
  bool empty() const { return cell_count_ == 0; }
  size_t compressed_bytes() const { return compressed_ ? compressed_->size() : 0; }
  // The compressed bytes: a zlib stream (RFC 1950) of the cells; empty for no cells.
  std::string_view zlib() const {
    return compressed_ ? std::string_view(*compressed_) : std::string_view();
  }

  friend bool operator==(const GridCells& a, const GridCells& b);

 private:
  void DecodeTo(uint8_t* out) const;
  std::shared_ptr<const std::string> compressed_;
  size_t cell_count_ = 0;
};

// Cells received as a zlib stream (GridCells::zlib() of a peer, e.g. a WatchMap tile): exactly
// `cell_count` bytes, or InvalidArgument saying why not (corrupt, truncated or longer).
absl::StatusOr<std::vector<uint8_t>> InflateCells(std::string_view zlib, size_t cell_count);

}  // namespace adit::core
