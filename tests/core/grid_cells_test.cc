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
