// The join's neighbourhood check (backend/loop_closure/map_agreement.h): points on the old map's
// walls agree, points where it saw free space contradict, points where it saw nothing are
// unknown; the dilation is the brute-force window maximum.
#include "backend/loop_closure/map_agreement.h"

#include <random>

#include <gtest/gtest.h>

namespace adit::backend {
namespace {

// 4 × 4 m at 5 cm: free (byte 30, p ≈ 0.11) for x < 2 m, a wall (byte 230) in the column at
// x ∈ [2.00, 2.05), unknown (0) beyond.
struct WallGrid {
  core::GridGeometry geometry{0.05, Eigen::Vector2d(0, 0), 80, 80};
  std::vector<uint8_t> cells = std::vector<uint8_t>(80 * 80, 0);
  WallGrid() {
    for (int y = 0; y < 80; ++y) {
      for (int x = 0; x <= 40; ++x) cells[size_t(y) * 80 + size_t(x)] = x == 40 ? 230 : 30;
    }
  }
};

core::PointCloud2 WallPoints(double x_m) {
  core::PointCloud2 points;
  for (int i = 0; i < 60; ++i) points.push_back(core::Point2(float(x_m), float(0.5 + 0.05 * i)));
  return points;
}

TEST(MapAgreementTest, WallPointsAgreeFreeSpaceContradictsUnknownIsNotCounted) {
  const WallGrid old;
  // The old submap placed at (1, 1) in the old side's frame; the new side's submap at (0.5, 0)
  // in the new side's frame, so its points at x = 1.525 lie at the old submap's x = 2.025.
  const std::vector<PlacedCells> olds{{core::Pose2(1, 1, 0), &old.geometry, old.cells.data()}};
  const core::PointCloud2 wall = WallPoints(1.525);
  const std::vector<PlacedPoints> news{{core::Pose2(0.5, 0, 0), &wall}};
  const core::Pose2 right(1, 1, 0);  // old_from_new

  const MapAgreement on = EvaluateMapAgreement(right, news, olds);
  EXPECT_EQ(on.points, 60);
  EXPECT_EQ(on.known, 60);
  EXPECT_EQ(on.contradicted, 0);
  EXPECT_NEAR(on.mean(), (230 - 1) / 254.0, 1e-9);

  // Half a metre short: every point on cells the old map saw free.
  const MapAgreement free = EvaluateMapAgreement(right * core::Pose2(-0.5, 0, 0), news, olds);
  EXPECT_EQ(free.known, 60);
  EXPECT_DOUBLE_EQ(free.contradicted_fraction(), 1.0);

  // Half a metre beyond: nothing known there.
  const MapAgreement beyond = EvaluateMapAgreement(right * core::Pose2(0.5, 0, 0), news, olds);
  EXPECT_EQ(beyond.known, 0);
  EXPECT_EQ(beyond.known_fraction(), 0.0);
  EXPECT_EQ(beyond.contradicted_fraction(), 0.0);

  // One cell short (5 cm): contradicted on the raw cells, agreeing on cells dilated by one.
  const MapAgreement near = EvaluateMapAgreement(right * core::Pose2(-0.05, 0, 0), news, olds);
  EXPECT_EQ(near.contradicted, 60);
  const std::vector<uint8_t> dilated = DilateCells(old.geometry, old.cells, 1);
  const std::vector<PlacedCells> tolerant{{core::Pose2(1, 1, 0), &old.geometry, dilated.data()}};
  EXPECT_EQ(EvaluateMapAgreement(right * core::Pose2(-0.05, 0, 0), news, tolerant).contradicted, 0);

  // The best of several old submaps counts: a second one that saw the wall's cells free does
  // not turn the agreement into a contradiction.
  WallGrid other;
  for (uint8_t& c : other.cells) c = c == 0 ? 0 : 30;
  const std::vector<PlacedCells> both{olds[0], {core::Pose2(1, 1, 0), &other.geometry, other.cells.data()}};
  EXPECT_EQ(EvaluateMapAgreement(right, news, both).contradicted, 0);
}

TEST(MapAgreementTest, DilationIsTheWindowMaximum) {
  std::mt19937 rng(7);
  const core::GridGeometry g{0.05, Eigen::Vector2d(0, 0), 37, 23};
  std::vector<uint8_t> cells(size_t(g.width) * size_t(g.height));
  std::uniform_int_distribution<int> byte(0, 255), zero(0, 3);
  for (uint8_t& c : cells) c = zero(rng) == 0 ? 0 : uint8_t(byte(rng));
  for (const int r : {0, 1, 2, 5}) {
    const std::vector<uint8_t> d = DilateCells(g, cells, r);
    ASSERT_EQ(d.size(), cells.size());
    for (int y = 0; y < g.height; ++y) {
      for (int x = 0; x < g.width; ++x) {
        uint8_t best = 0;
        for (int v = std::max(0, y - r); v <= std::min(g.height - 1, y + r); ++v) {
          for (int u = std::max(0, x - r); u <= std::min(g.width - 1, x + r); ++u) {
            best = std::max(best, cells[size_t(v) * size_t(g.width) + size_t(u)]);
          }
        }
        ASSERT_EQ(d[size_t(y) * size_t(g.width) + size_t(x)], best) << "r " << r << " at " << x << "," << y;
      }
    }
  }
}

}  // namespace
}  // namespace adit::backend
