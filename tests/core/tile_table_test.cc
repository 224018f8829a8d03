#include "core/tile_table.h"

#include <map>
#include <memory>
#include <random>
#include <stdexcept>
#include <vector>

#include <gtest/gtest.h>

namespace adit::core {
namespace {

struct TestTile {
  int value = 0;
};
using Table = TileTable<TestTile>;

std::vector<TileKey> Keys(const Table& table) {
  std::vector<TileKey> keys;
  for (const auto& [key, tile] : table) {
    EXPECT_NE(tile, nullptr);
    keys.push_back(key);
  }
  return keys;
}

TEST(TileTableTest, AbsentTilesAreNull) {
  Table table;
  EXPECT_EQ(table.Find(0, 0), nullptr);
  EXPECT_EQ(table.Get(3, -4), nullptr);
  EXPECT_EQ(table.size(), 0u);
  EXPECT_TRUE(table.empty());
  EXPECT_EQ(table.begin(), table.end());
  table.Mutable(1, 1)->value = 5;
  EXPECT_EQ(table.Find(1, 2), nullptr);  // inside the grown table, never written
  EXPECT_EQ(table.count(TileKey(1, 2)), 0u);
  EXPECT_THROW(table.at(TileKey(1, 2)), std::out_of_range);
  EXPECT_EQ(table.at(TileKey(1, 1))->value, 5);
}

TEST(TileTableTest, CopySharesTilesAndAWriteToASharedTileLeavesTheOtherCopyUnchanged) {
  Table a;
  a.Mutable(0, 0)->value = 1;
  a.Mutable(1, 0)->value = 2;
  const Table b = a;
  EXPECT_EQ(b.Find(0, 0), a.Find(0, 0));  // the same objects
  EXPECT_EQ(b.Find(1, 0), a.Find(1, 0));

  a.Mutable(0, 0)->value = 10;  // shared: copied first
  EXPECT_EQ(a.Find(0, 0)->value, 10);
  EXPECT_EQ(b.Find(0, 0)->value, 1);
  EXPECT_NE(a.Find(0, 0), b.Find(0, 0));
  EXPECT_EQ(a.Find(1, 0), b.Find(1, 0));  // the untouched tile stays shared

  const TestTile* sole = a.Find(0, 0);
  a.Mutable(0, 0)->value = 11;  // held by `a` alone now: written in place
  EXPECT_EQ(a.Find(0, 0), sole);
  EXPECT_EQ(sole->value, 11);
  EXPECT_EQ(b.Find(0, 0)->value, 1);
}

TEST(TileTableTest, SetSharesTheGivenTileAndMutableCopiesIt) {
  auto tile = std::make_shared<TestTile>();
  tile->value = 7;
  Table table;
  table.Set(-2, 3, tile);
  EXPECT_EQ(table.Find(-2, 3), tile.get());
  EXPECT_EQ(table.size(), 1u);
  table.Set(-2, 3, tile);  // replacing does not count twice
  EXPECT_EQ(table.size(), 1u);
  table.Mutable(-2, 3)->value = 8;  // `tile` still held here: copied
  EXPECT_EQ(tile->value, 7);
  EXPECT_EQ(table.Find(-2, 3)->value, 8);
}

TEST(TileTableTest, GrowsInEveryDirectionIncludingNegativeIndices) {
  Table table;
  const std::vector<TileKey> keys = {{0, 0},   {40, 0},   {-40, 0}, {0, 40},
                                     {0, -40}, {-90, 70}, {65, -80}, {-3, -3}};
  for (size_t i = 0; i < keys.size(); ++i) {
    table.Mutable(keys[i].first, keys[i].second)->value = int(i) + 1;
    // Every tile placed so far survives the growth.
    for (size_t j = 0; j <= i; ++j) {
      const TestTile* t = table.Find(keys[j].first, keys[j].second);
      ASSERT_NE(t, nullptr) << i << " " << j;
      EXPECT_EQ(t->value, int(j) + 1);
    }
  }
  EXPECT_EQ(table.size(), keys.size());
  EXPECT_EQ(table.Find(-89, 70), nullptr);
  EXPECT_EQ(table.Find(1000, 1000), nullptr);
  EXPECT_EQ(table.Find(-1000, -1000), nullptr);
  // A dense table over the box (a few slots of margin), not a sparse one.
  EXPECT_GE(table.TableBytes(), int64_t(156 * 151 * sizeof(Table::Ptr)));
  EXPECT_LT(table.TableBytes(), int64_t(170 * 165 * sizeof(Table::Ptr)));
}

TEST(TileTableTest, IteratesInKeyOrderLikeAStdMap) {
  std::mt19937 rng(11);
  std::uniform_int_distribution<int> coordinate(-30, 30);
  Table table;
  std::map<TileKey, int> expected;
  for (int i = 0; i < 300; ++i) {
    const TileKey key(coordinate(rng), coordinate(rng));
    table.Mutable(key.first, key.second)->value = i;
    expected[key] = i;
  }
  ASSERT_EQ(table.size(), expected.size());
  auto want = expected.begin();
  for (const auto& [key, tile] : table) {
    ASSERT_NE(want, expected.end());
    EXPECT_EQ(key, want->first);
    EXPECT_EQ(tile->value, want->second);
    ++want;
  }
  EXPECT_EQ(want, expected.end());
}

TEST(TileTableTest, EraseDropsATileFromLookUpIterationAndSize) {
  Table table;
  table.Mutable(0, 0)->value = 1;
  table.Mutable(0, 1)->value = 2;
  table.Mutable(2, -1)->value = 3;
  const Table copy = table;
  table.Erase(0, 1);
  table.Erase(50, 50);  // absent, beyond the table: nothing happens
  table.Erase(1, 1);    // absent, inside the table
  EXPECT_EQ(table.Find(0, 1), nullptr);
  EXPECT_EQ(table.size(), 2u);
  EXPECT_EQ(Keys(table), (std::vector<TileKey>{{0, 0}, {2, -1}}));
  EXPECT_EQ(copy.Find(0, 1)->value, 2);  // the copy keeps it
  table.Set(0, 0, nullptr);  // Set(nullptr) erases too
  EXPECT_EQ(Keys(table), (std::vector<TileKey>{{2, -1}}));
  table.Erase(2, -1);
  EXPECT_TRUE(table.empty());
  EXPECT_EQ(table.begin(), table.end());
}

TEST(TileTableTest, SharedBytesCountsEveryDistinctTileOnce) {
  Table a;
  for (int i = 0; i < 4; ++i) a.Mutable(i, 0)->value = i;
  Table b = a;
  b.Mutable(0, 0)->value = 9;  // one tile of its own
  b.Mutable(9, 0)->value = 9;  // and one new
  const int64_t tile = int64_t(sizeof(TestTile));
  EXPECT_EQ(Table::SharedBytes({&a}), a.TableBytes() + 4 * tile);
  EXPECT_EQ(Table::SharedBytes({&a, &b}), a.TableBytes() + b.TableBytes() + 6 * tile);
  EXPECT_EQ(Table::SharedBytes({&a, &a}), 2 * a.TableBytes() + 4 * tile);
  // A custom size per tile (a tile with its own buffers).
  EXPECT_EQ(Table::SharedBytes({&a, &b}, [](const TestTile&) { return 100; }),
            a.TableBytes() + b.TableBytes() + 600);
}

TEST(TileTableTest, FarApartTilesAreKeptSparselyWithTheSameBehaviour) {
  constexpr int32_t kFar = int32_t{1} << 30;
  Table table;
  table.Mutable(0, 0)->value = 1;
  table.Mutable(kFar, -kFar)->value = 2;  // a dense box would be 2^62 slots
  table.Mutable(-kFar, 5)->value = 3;
  EXPECT_EQ(table.size(), 3u);
  EXPECT_LT(table.TableBytes(), 1024);
  EXPECT_EQ(table.Find(0, 0)->value, 1);
  EXPECT_EQ(table.Find(kFar, -kFar)->value, 2);
  EXPECT_EQ(table.Find(-kFar, 5)->value, 3);
  EXPECT_EQ(table.Find(1, 0), nullptr);
  EXPECT_EQ(Keys(table), (std::vector<TileKey>{{-kFar, 5}, {0, 0}, {kFar, -kFar}}));

  const Table copy = table;
  table.Mutable(kFar, -kFar)->value = 20;
  EXPECT_EQ(copy.Find(kFar, -kFar)->value, 2);
  EXPECT_EQ(copy.Find(0, 0), table.Find(0, 0));
  table.Erase(0, 0);
  EXPECT_EQ(table.size(), 2u);
  EXPECT_EQ(copy.size(), 3u);
  EXPECT_EQ(Keys(table), (std::vector<TileKey>{{-kFar, 5}, {kFar, -kFar}}));
}

TEST(TileTableTest, AFewTilesOverAWideBoxStayDenseUpToTheSlotFloor) {
  Table table;
  table.Mutable(0, 0);
  table.Mutable(200, 200);  // 205² slots < kDenseMinSlots: dense
  EXPECT_EQ(table.TableBytes(), int64_t(205 * 205 * sizeof(Table::Ptr)));
  table.Mutable(2000, 2000);  // 2005² slots for 3 tiles: sparse
  EXPECT_EQ(table.TableBytes(), 3 * 64);
  EXPECT_EQ(Keys(table), (std::vector<TileKey>{{0, 0}, {200, 200}, {2000, 2000}}));
}

}  // namespace
}  // namespace adit::core
