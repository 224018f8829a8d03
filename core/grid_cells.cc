#include "core/grid_cells.h"

#include <zlib.h>

#include <cstdlib>
#include <cstdio>
#include <limits>
#include <string>

#include "absl/strings/str_cat.h"

namespace adit::core {
namespace {

// Compression and decompression of bytes this process produced can only fail on memory
// exhaustion or a programming error; neither is recoverable here.
[[noreturn]] void Fail(const char* what, int code) {
  std::fprintf(stderr, "adit: GridCells %s failed (zlib %d)\n", what, code);
  std::abort();
}

std::shared_ptr<const std::string> Compress(const uint8_t* data, size_t size) {
  // One deflate call: a grid has at most 4 Gi cells (far above any limit of the server).
  if (size > std::numeric_limits<uInt>::max()) Fail("compress (more than 4 Gi cells)", Z_BUF_ERROR);
  z_stream z{};
  // Level 1 with Z_RLE: runs of unknown/free cells are what the grids hold; measured on
  // fr-campus it compresses better (11x) and as fast as the default strategy at level 1 (9x).
  // The window and zlib's internal buffers are sized to the grid (2^bits >= cells, up to zlib's
  // largest, which every grid above 16 Ki cells gets): the largest take ~384 KiB to allocate and
  // clear per call, far more than compressing a small grid (a 64-cell grid took ~0.1 ms under
  // ASan, nearly all of it in deflateInit2/deflateReset). Z_RLE only looks one byte back, and the
  // literal buffer (2^bits symbols) holds nearly the whole grid, so the compressed size is
  // unchanged but for a block boundary now and then; the parameters depend only on the size, so
  // equal cells still compress to equal bytes, and inflate reads any window size.
  int bits = 9;  // zlib's smallest deflate window
  while (bits < 15 && (size_t{1} << bits) < size) ++bits;
  const int mem_level = bits - 6;  // 3 .. 9: literal buffer of 2^bits symbols
  int rc = deflateInit2(&z, 1, Z_DEFLATED, bits, mem_level, Z_RLE);
  if (rc != Z_OK) Fail("deflateInit2", rc);
  std::string out(deflateBound(&z, uLong(size)), '\0');
  z.next_in = const_cast<Bytef*>(data);
  z.avail_in = uInt(size);
  z.next_out = reinterpret_cast<Bytef*>(out.data());
  z.avail_out = uInt(out.size());
  rc = deflate(&z, Z_FINISH);
  if (rc != Z_STREAM_END) Fail("deflate", rc);
  out.resize(z.total_out);
  out.shrink_to_fit();
  deflateEnd(&z);
  return std::make_shared<const std::string>(std::move(out));
}

}  // namespace

GridCells::GridCells(std::string_view cells)
    : compressed_(cells.empty() ? nullptr
                                : Compress(reinterpret_cast<const uint8_t*>(cells.data()), cells.size())),
      cell_count_(cells.size()) {}

GridCells::GridCells(const std::vector<uint8_t>& cells)
    : compressed_(cells.empty() ? nullptr : Compress(cells.data(), cells.size())),
      cell_count_(cells.size()) {}

void GridCells::DecodeTo(uint8_t* out) const {
  if (cell_count_ == 0) return;
  z_stream z{};
  int rc = inflateInit(&z);
  if (rc != Z_OK) Fail("inflateInit", rc);
  z.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(compressed_->data()));
  z.avail_in = uInt(compressed_->size());
  z.next_out = out;
  z.avail_out = uInt(cell_count_);
  rc = inflate(&z, Z_FINISH);
  if (rc != Z_STREAM_END || z.total_out != cell_count_) Fail("inflate", rc);
  inflateEnd(&z);
}

std::vector<uint8_t> GridCells::Decode() const {
  std::vector<uint8_t> cells;
  DecodeInto(&cells);
  return cells;
}

void GridCells::DecodeInto(std::vector<uint8_t>* cells) const {
  cells->resize(cell_count_);
  DecodeTo(cells->data());
}

std::string GridCells::DecodeToString() const {
  std::string cells(cell_count_, '\0');
  DecodeTo(reinterpret_cast<uint8_t*>(cells.data()));
  return cells;
}

absl::StatusOr<std::vector<uint8_t>> InflateCells(std::string_view zlib, size_t cell_count) {
  if (zlib.size() > std::numeric_limits<uInt>::max() ||
      cell_count >= std::numeric_limits<uInt>::max()) {
    return absl::InvalidArgumentError("zlib cells: larger than 4 GiB");
  }
  std::vector<uint8_t> cells(cell_count + 1);  // one spare byte: a longer stream is noticed
  z_stream z{};
  if (inflateInit(&z) != Z_OK) return absl::ResourceExhaustedError("zlib cells: inflateInit");
  z.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(zlib.data()));
  z.avail_in = uInt(zlib.size());
  z.next_out = cells.data();
  z.avail_out = uInt(cells.size());
  const int rc = inflate(&z, Z_FINISH);
  const size_t out = z.total_out;
  const std::string message = z.msg != nullptr ? std::string(", ") + z.msg : "";
  inflateEnd(&z);
  if (rc != Z_STREAM_END) {
    return absl::InvalidArgumentError(absl::StrCat(
        "zlib cells: ", rc == Z_BUF_ERROR && out > cell_count ? "more than" : "not a complete stream of",
        " ", cell_count, " cells (zlib ", rc, message, ")"));
  }
  if (out != cell_count) {
    return absl::InvalidArgumentError(
        absl::StrCat("zlib cells: ", out, " cells, expected ", cell_count));
  }
  cells.resize(cell_count);
  return cells;
}

bool operator==(const GridCells& a, const GridCells& b) {
  if (a.cell_count_ != b.cell_count_) return false;
  if (a.compressed_ == b.compressed_) return true;
  // The same cells compress to the same bytes (same zlib, same parameters); different
  // compressed bytes can still only come from different cells for this one encoder.
  return *a.compressed_ == *b.compressed_;
}

}  // namespace adit::core
