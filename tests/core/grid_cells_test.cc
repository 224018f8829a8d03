#include "core/grid_cells.h"

#include <random>

#include <gtest/gtest.h>

namespace adit::core {
namespace {

TEST(GridCellsTest, DecodesWhatItWasGiven) {
  std::mt19937 rng(7);
  std::vector<uint8_t> cells(300 * 200, 0);
  // A submap-like grid: unknown border, free runs, a few occupied and random cells.
  for (int y = 20; y < 180; ++y)
    for (int x = 30; x < 270; ++x) cells[y * 300 + x] = (x % 50 == 0) ? 250 : 20;
  for (int i = 0; i < 500; ++i) cells[rng() % cells.size()] = uint8_t(rng() % 256);
  const GridCells grid(cells);
  EXPECT_EQ(grid.size(), cells.size());
  EXPECT_EQ(grid.Decode(), cells);
  const std::string as_string = grid.DecodeToString();
  EXPECT_EQ(std::vector<uint8_t>(as_string.begin(), as_string.end()), cells);
  // Runs compress: far below one byte per cell.
  EXPECT_LT(grid.compressed_bytes(), cells.size() / 5);
}

TEST(GridCellsTest, FromStringEqualsFromVectorAndCopiesShare) {
  const std::vector<uint8_t> cells = {0, 1, 2, 255, 255, 255, 0, 0};
  const GridCells a(cells);
  const GridCells b(std::string_view(reinterpret_cast<const char*>(cells.data()), cells.size()));
  EXPECT_EQ(a, b);
  const GridCells copy = a;
  EXPECT_EQ(copy, a);
  EXPECT_EQ(copy.Decode(), cells);
  std::vector<uint8_t> other = cells;
  other[3] = 254;
  EXPECT_FALSE(GridCells(other) == a);
  EXPECT_FALSE(GridCells(std::vector<uint8_t>(cells.begin(), cells.end() - 1)) == a);
}

TEST(GridCellsTest, EverySizeAroundTheWindowSteps) {
  // The deflate window and buffers follow the size (powers of two from 512 to 32 Ki cells): each
  // side of every step round-trips, random bytes (no runs) as well as runs, and compresses the
  // same twice; a peer's InflateCells reads the stream.
  std::mt19937 rng(11);
  for (size_t size : {size_t{1}, size_t{2}, size_t{64}, size_t{511}, size_t{512}, size_t{513},
                      size_t{4095}, size_t{4096}, size_t{4097}, size_t{16384}, size_t{16385},
                      size_t{32768}, size_t{32769}, size_t{100000}}) {
    for (bool runs : {false, true}) {
      std::vector<uint8_t> cells(size);
      for (size_t i = 0; i < size; ++i) cells[i] = runs ? uint8_t(i / 300 % 3 * 100) : uint8_t(rng());
      const GridCells grid(cells);
      ASSERT_EQ(grid.Decode(), cells) << size << " cells, runs " << runs;
      EXPECT_EQ(grid.zlib(), GridCells(cells).zlib()) << size;
      absl::StatusOr<std::vector<uint8_t>> inflated = InflateCells(grid.zlib(), size);
      ASSERT_TRUE(inflated.ok()) << size << ": " << inflated.status();
      EXPECT_EQ(*inflated, cells) << size;
      if (runs && size >= 4096) EXPECT_LT(grid.compressed_bytes(), size / 20) << size;
    }
  }
}

TEST(GridCellsTest, EmptyDecodesToEmpty) {
  const GridCells empty;
  EXPECT_TRUE(empty.empty());
  EXPECT_EQ(empty.size(), 0u);
  EXPECT_TRUE(empty.Decode().empty());
  EXPECT_EQ(empty, GridCells(std::vector<uint8_t>{}));
}

}  // namespace
}  // namespace adit::core

namespace adit::core {
namespace {

TEST(InflateCellsTest, DecodesAPeersStreamAndRefusesWhatDoesNotFit) {
  std::vector<uint8_t> cells(1000);
  for (size_t i = 0; i < cells.size(); ++i) cells[i] = uint8_t(i % 7 == 0 ? 0 : 1 + i % 200);
  const GridCells sent(cells);
  const std::string zlib(sent.zlib());
  absl::StatusOr<std::vector<uint8_t>> got = InflateCells(zlib, cells.size());
  ASSERT_TRUE(got.ok()) << got.status();
  EXPECT_EQ(*got, cells);
  EXPECT_EQ(InflateCells(zlib, cells.size() + 1).status().code(),
            absl::StatusCode::kInvalidArgument);  // shorter than announced
  EXPECT_EQ(InflateCells(zlib, cells.size() - 1).status().code(),
            absl::StatusCode::kInvalidArgument);  // longer than announced
  EXPECT_EQ(InflateCells(zlib.substr(0, zlib.size() / 2), cells.size()).status().code(),
            absl::StatusCode::kInvalidArgument);  // truncated
  EXPECT_EQ(InflateCells("not zlib", 10).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_TRUE(InflateCells("", 0).status().code() == absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace adit::core
