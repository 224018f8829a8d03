#include "core/map_io.h"

#include <filesystem>
#include <fstream>
#include <sstream>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

namespace adit::core {
namespace {

using ::testing::HasSubstr;

std::string TempDir(const std::string& name) {
  const std::string dir = ::testing::TempDir() + "/adit_map_" + name;
  std::filesystem::create_directories(dir);
  return dir;
}

// A 4 x 3 grid at 0.1 m, origin (-1, 2): cell (0, 2) (top-left, high y) occupied, (3, 0)
// (bottom-right) free, (1, 1) known with p = 0.5, the rest unknown.
OccupancyGrid SmallGrid() {
  GridGeometry g;
  g.resolution_m = 0.1;
  g.origin_m = {-1.0, 2.0};
  g.width = 4;
  g.height = 3;
  OccupancyGrid grid(OccupancyGridOptions{}, g);
  grid.SetLogOdds(0, 2, 3.0f);   // p = 0.95
  grid.SetLogOdds(3, 0, -3.0f);  // p = 0.05
  grid.SetLogOdds(1, 1, 0.0f);   // p = 0.5
  return grid;
}

MapImage Gradient(int w, int h) {
  MapImage m;
  m.width = w;
  m.height = h;
  m.resolution_m = 0.05;
  m.origin_m = {-12.345678901234567, 3.25};
  for (int i = 0; i < w * h; ++i) m.pixels.push_back(uint8_t((i * 37) % 256));
  return m;
}

TEST(MapIoTest, RenderUsesRosValuesAndPutsHighYInTheTopRow) {
  const MapImage m = RenderMap(SmallGrid());
  ASSERT_EQ(m.width, 4);
  ASSERT_EQ(m.height, 3);
  EXPECT_DOUBLE_EQ(m.resolution_m, 0.1);
  EXPECT_DOUBLE_EQ(m.origin_m.x(), -1.0);
  EXPECT_DOUBLE_EQ(m.origin_m.y(), 2.0);
  const std::vector<uint8_t> expected = {
      0,   205, 205, 205,   // image row 0 = grid row iy = 2
      205, 205, 205, 205,   // (1, 1) p = 0.5: between the thresholds -> unknown
      205, 205, 205, 254};  // image row 2 = grid row iy = 0
  EXPECT_EQ(m.pixels, expected);
  const MapImage grey = RenderMap(SmallGrid(), {.trinary = false});
  EXPECT_EQ(grey.pixels[0], 12);        // round(255 * 0.0474)
  EXPECT_EQ(grey.pixels[4 + 1], 128);   // p = 0.5
  EXPECT_EQ(grey.pixels[11], 243);      // round(255 * 0.9526)
  EXPECT_EQ(grey.pixels[1], 205);       // unknown
}

TEST(MapIoTest, PgmYamlRoundTripKeepsPixelsResolutionAndOrigin) {
  const MapImage m = Gradient(7, 5);
  const std::string dir = TempDir("pgm");
  const std::string yaml = dir + "/map.yaml";
  ASSERT_TRUE(WriteRosMap(m, yaml).ok());
  ASSERT_TRUE(std::filesystem::exists(dir + "/map.pgm"));
  std::ifstream in(yaml);
  std::stringstream text;
  text << in.rdbuf();
  EXPECT_THAT(text.str(), HasSubstr("image: map.pgm\n"));
  EXPECT_THAT(text.str(), HasSubstr("resolution: 0.050000000000000003\n"));
  EXPECT_THAT(text.str(), HasSubstr("origin: [-12.345678901234567, 3.25, 0.0]\n"));
  EXPECT_THAT(text.str(), HasSubstr("negate: 0\n"));
  EXPECT_THAT(text.str(), HasSubstr("occupied_thresh: 0.65000000000000002\n"));
  EXPECT_THAT(text.str(), HasSubstr("free_thresh: 0.19600000000000001\n"));
  absl::StatusOr<MapImage> back = ReadRosMap(yaml);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->width, 7);
  EXPECT_EQ(back->height, 5);
  EXPECT_EQ(back->pixels, m.pixels);
  EXPECT_EQ(back->resolution_m, m.resolution_m);
  EXPECT_EQ(back->origin_m, m.origin_m);
  const std::string pgm = EncodePgm(m);
  EXPECT_EQ(pgm.rfind("P5\n", 0), 0u);
  absl::StatusOr<MapImage> decoded = DecodePgm(pgm);
  ASSERT_TRUE(decoded.ok());
  EXPECT_EQ(decoded->pixels, m.pixels);
}

TEST(MapIoTest, PngEncodeDecodeRoundTrip) {
  const MapImage m = Gradient(33, 17);
  absl::StatusOr<std::string> png = EncodePng(m);
  ASSERT_TRUE(png.ok()) << png.status();
  EXPECT_EQ(png->substr(1, 3), "PNG");
  absl::StatusOr<MapImage> back = DecodePng(*png);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->width, 33);
  EXPECT_EQ(back->height, 17);
  EXPECT_EQ(back->pixels, m.pixels);
  const std::string path = TempDir("png") + "/map.png";
  ASSERT_TRUE(WritePng(m, path).ok());
  EXPECT_EQ(std::filesystem::file_size(path), png->size());
  EXPECT_FALSE(DecodePng("not a png").ok());
}

TEST(MapIoTest, ReadRosMapReportsBadInputAndHandlesNegateAndPngImages) {
  const std::string dir = TempDir("bad");
  const MapImage m = Gradient(3, 2);
  ASSERT_TRUE(WritePng(m, dir + "/m.png").ok());
  std::ofstream(dir + "/neg.yaml") << "image: m.png\nresolution: 0.1\norigin: [1.0, 2.0, 0.0]\n"
                                      "negate: 1\noccupied_thresh: 0.65\nfree_thresh: 0.196\n";
  absl::StatusOr<MapImage> neg = ReadRosMap(dir + "/neg.yaml");
  ASSERT_TRUE(neg.ok()) << neg.status();
  for (size_t i = 0; i < m.pixels.size(); ++i) EXPECT_EQ(neg->pixels[i], 255 - m.pixels[i]);
  EXPECT_DOUBLE_EQ(neg->resolution_m, 0.1);

  std::ofstream(dir + "/nores.yaml") << "image: m.png\norigin: [1.0, 2.0, 0.0]\n";
  EXPECT_THAT(std::string(ReadRosMap(dir + "/nores.yaml").status().message()), HasSubstr("resolution"));
  std::ofstream(dir + "/badorigin.yaml") << "image: m.png\nresolution: 0.1\norigin: [1.0, x, 0.0]\n";
  EXPECT_THAT(std::string(ReadRosMap(dir + "/badorigin.yaml").status().message()),
              HasSubstr("badorigin.yaml:3: "));
  std::ofstream(dir + "/noimage.yaml") << "image: none.pgm\nresolution: 0.1\norigin: [0, 0, 0]\n";
  EXPECT_EQ(ReadRosMap(dir + "/noimage.yaml").status().code(), absl::StatusCode::kNotFound);
  std::string truncated = EncodePgm(m);
  truncated.pop_back();
  EXPECT_THAT(std::string(DecodePgm(truncated).status().message()), HasSubstr("truncated"));
}

}  // namespace
}  // namespace adit::core
