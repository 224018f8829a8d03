// sim::World ray casting against known distances, worlds from a map_server YAML + image, and the
// built-in worlds: closed, the start free, every leg of the default route through free space.
#include "sim/world.h"

#include <cmath>
#include <fstream>
#include <string>

#include <gtest/gtest.h>

#include "core/map_io.h"
#include "sim/builtin_worlds.h"

namespace adit::sim {
namespace {

TEST(WorldTest, RayCastsInABoxMeasureTheDistanceToTheWalls) {
  // Inner walls at x = ±2, y = ±1 (5 cm thick centred on the outline: inner faces 2.5 cm in).
  World world({-3, -2}, {3, 2}, 0.01);
  world.AddRectangleOutline({-2, -1}, {2, 1}, 0.05);
  const Eigen::Vector2d o(0.5, 0.25);
  EXPECT_NEAR(world.CastRay(o, 0, 10), 2 - 0.025 - 0.5, 0.011);
  EXPECT_NEAR(world.CastRay(o, M_PI, 10), 2 - 0.025 + 0.5, 0.011);
  EXPECT_NEAR(world.CastRay(o, M_PI / 2, 10), 1 - 0.025 - 0.25, 0.011);
  EXPECT_NEAR(world.CastRay(o, -M_PI / 2, 10), 1 - 0.025 + 0.25, 0.011);
  // Diagonal to the corner region: the x wall is hit first at 45° from (0.5, 0.25).
  EXPECT_NEAR(world.CastRay(o, M_PI / 4, 10), (1 - 0.025 - 0.25) * std::sqrt(2.0), 0.02);
  // Beyond max range: max range.
  EXPECT_EQ(world.CastRay(o, 0, 1.0), 1.0);
}

TEST(WorldTest, CarvedWorldIsRockExceptTheClearedRectangle) {
  World world({0, 0}, {4, 4}, 0.02);
  world.Fill();
  world.ClearRectangle({1, 1}, {3, 2});
  EXPECT_TRUE(world.IsOccupied({0.5, 0.5}));
  EXPECT_FALSE(world.IsOccupied({2, 1.5}));
  EXPECT_NEAR(world.CastRay({2, 1.5}, 0, 10), 1.0, 0.021);
  EXPECT_NEAR(world.CastRay({2, 1.5}, M_PI / 2, 10), 0.5, 0.021);
}

TEST(WorldTest, WorldFromRosMapKeepsOriginResolutionAndOccupiedPixels) {
  core::MapImage image;
  image.width = 40;
  image.height = 20;
  image.resolution_m = 0.1;
  image.origin_m = {-1.0, 2.0};
  image.pixels.assign(size_t(image.width * image.height), 254);
  // A wall column at image x = 30 (world x = -1 + 3.0 .. 3.1), unknown pixels at x = 10.
  for (int row = 0; row < image.height; ++row) {
    image.pixels[size_t(row * image.width + 30)] = 0;
    image.pixels[size_t(row * image.width + 10)] = 205;
  }
  const std::string yaml = ::testing::TempDir() + "/adit_sim_world.yaml";
  ASSERT_TRUE(core::WriteRosMap(image, yaml).ok());
  absl::StatusOr<World> world = World::FromRosMap(yaml);
  ASSERT_TRUE(world.ok()) << world.status();
  EXPECT_NEAR(world->min_m().x(), -1.0, 1e-9);
  EXPECT_NEAR(world->min_m().y(), 2.0, 1e-9);
  EXPECT_NEAR(world->max_m().x(), 3.0, 1e-9);
  EXPECT_TRUE(world->IsOccupied({2.05, 3.0}));
  EXPECT_FALSE(world->IsOccupied({0.05, 3.0}));  // unknown is free space
  // From x = -0.5 along +x: through the unknown column to the wall's face at x = 2.0.
  EXPECT_NEAR(world->CastRay({-0.5, 3.0}, 0, 20), 2.5, 1e-6);

  // The same map as PNG (the YAML names the image).
  const std::string png_yaml = ::testing::TempDir() + "/adit_sim_world_png.yaml";
  ASSERT_TRUE(core::WritePng(image, ::testing::TempDir() + "/adit_sim_world.png").ok());
  {
    std::ofstream out(png_yaml);
    out << core::MapYaml(image, "adit_sim_world.png");
  }
  absl::StatusOr<World> from_png = World::FromRosMap(png_yaml);
  ASSERT_TRUE(from_png.ok()) << from_png.status();
  EXPECT_NEAR(from_png->CastRay({-0.5, 3.0}, 0, 20), 2.5, 1e-6);

  const absl::StatusOr<World> missing = World::FromRosMap(::testing::TempDir() + "/adit_no.yaml");
  EXPECT_FALSE(missing.ok());
  EXPECT_NE(missing.status().message().find("adit_no.yaml"), std::string::npos);
}

// Every leg of the route (start -> waypoint 0 -> ...) stays 0.4 m clear of walls on both sides.
void ExpectRouteClear(const SimWorld& w) {
  Eigen::Vector2d at = w.start.translation();
  for (size_t i = 0; i < w.route.size(); ++i) {
    const Eigen::Vector2d to = w.route[i];
    const double len = (to - at).norm();
    for (double s = 0; s <= len; s += 0.05) {
      const Eigen::Vector2d p = at + (to - at) * (len > 0 ? s / len : 0.0);
      for (double a = 0; a < 2 * M_PI; a += M_PI / 8) {
        ASSERT_GT(w.world.CastRay(p, a, 1.0), 0.4)
            << w.name << " leg " << i << " at (" << p.x() << ", " << p.y() << ")";
      }
    }
    at = to;
  }
}

TEST(WorldTest, BuiltinWorldsAreClosedAndTheirRoutesRunThroughFreeSpace) {
  ASSERT_EQ(BuiltinWorlds().size(), 4u);
  for (const BuiltinWorldInfo& info : BuiltinWorlds()) {
    for (uint64_t seed : {1u, 2u}) {
      absl::StatusOr<SimWorld> w = MakeBuiltinWorld(info.name, seed);
      ASSERT_TRUE(w.ok()) << w.status();
      EXPECT_EQ(w->name, info.name);
      EXPECT_FALSE(w->world.IsOccupied(w->start.translation())) << info.name;
      EXPECT_GE(w->route.size(), 4u) << info.name;
      EXPECT_GT(RouteLength(*w), 80.0) << info.name;
      ExpectRouteClear(*w);
      // Closed: a ray in any direction from the start hits a wall within the world.
      for (double a = 0; a < 2 * M_PI; a += M_PI / 16) {
        EXPECT_LT(w->world.CastRay(w->start.translation(), a, 500), 500) << info.name;
      }
    }
  }
}

TEST(WorldTest, BuiltinWorldsDependOnTheSeedOnlyInTheirFeatures) {
  absl::StatusOr<SimWorld> a = MakeBuiltinWorld("corridor_loop", 1);
  absl::StatusOr<SimWorld> b = MakeBuiltinWorld("corridor_loop", 1);
  absl::StatusOr<SimWorld> c = MakeBuiltinWorld("corridor_loop", 2);
  ASSERT_TRUE(a.ok() && b.ok() && c.ok());
  int differ_ab = 0, differ_ac = 0;
  for (double x = 3; x < 38; x += 0.1) {
    const double ra = a->world.CastRay({x, 0}, M_PI / 2, 5), rb = b->world.CastRay({x, 0}, M_PI / 2, 5);
    const double rc = c->world.CastRay({x, 0}, M_PI / 2, 5);
    differ_ab += ra != rb;
    differ_ac += std::abs(ra - rc) > 0.05;
  }
  EXPECT_EQ(differ_ab, 0);
  EXPECT_GT(differ_ac, 10);
  EXPECT_EQ(a->route, c->route);
}

TEST(WorldTest, UnknownBuiltinWorldIsNotFoundAndListsTheNames) {
  const absl::StatusOr<SimWorld> w = MakeBuiltinWorld("atlantis", 1);
  ASSERT_FALSE(w.ok());
  EXPECT_EQ(w.status().code(), absl::StatusCode::kNotFound);
  EXPECT_NE(w.status().message().find("mine_grid"), std::string::npos);
}

}  // namespace
}  // namespace adit::sim
