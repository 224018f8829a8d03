#include "core/g2o_io.h"
#include "testing/source_dir.h"

#include <cstdio>
#include <fstream>
#include <numbers>
#include <random>
#include <string>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

namespace adit::core {
namespace {

std::string TempPath(const std::string& name) {
  return ::testing::TempDir() + "/g2o_io_test_" + name;
}

std::string WriteText(const std::string& name, const std::string& text) {
  const std::string path = TempPath(name);
  std::ofstream(path) << text;
  return path;
}

TEST(G2oIoTest, RoundTripKeepsEveryNumberExactly) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-100, 100);
  PoseGraphFile g;
  for (int i = 0; i < 50; ++i) g.vertices[i] = Pose2(u(rng), u(rng), u(rng) / 30.0);
  for (int i = 0; i + 1 < 50; ++i) {
    PoseGraphFile::Edge e;
    e.from = i;
    e.to = (i % 5 == 0 && i + 3 < 50) ? i + 3 : i + 1;
    e.measurement = Pose2(u(rng) / 7.0, u(rng) / 11.0, u(rng) / 33.0);
    Eigen::Matrix3d a = Eigen::Matrix3d::Random() * 3.0;
    const Eigen::Matrix3d m = a * a.transpose() + Eigen::Matrix3d::Identity() * (1.0 / 3.0);
    e.information = 0.5 * (m + m.transpose());  // exactly symmetric
    g.edges.push_back(e);
  }
  g.fixed = {0, 7};
  for (const std::string name : {"rt.g2o", "rt.g2o.gz"}) {
    const std::string path = TempPath(name);
    ASSERT_TRUE(WriteG2oFile(path, g).ok());
    absl::StatusOr<PoseGraphFile> back = ReadPoseGraphFile(path);
    ASSERT_TRUE(back.ok()) << back.status();
    ASSERT_EQ(back->vertices.size(), g.vertices.size());
    for (const auto& [id, p] : g.vertices) {
      const Pose2& q = back->vertices.at(id);
      EXPECT_EQ(p.x(), q.x());
      EXPECT_EQ(p.y(), q.y());
      EXPECT_EQ(p.theta(), q.theta());
    }
    ASSERT_EQ(back->edges.size(), g.edges.size());
    for (size_t k = 0; k < g.edges.size(); ++k) {
      EXPECT_EQ(back->edges[k].from, g.edges[k].from);
      EXPECT_EQ(back->edges[k].to, g.edges[k].to);
      EXPECT_EQ(back->edges[k].measurement.x(), g.edges[k].measurement.x());
      EXPECT_EQ(back->edges[k].measurement.y(), g.edges[k].measurement.y());
      EXPECT_EQ(back->edges[k].measurement.theta(), g.edges[k].measurement.theta());
      // Symmetrised upper triangle: the stored matrix is symmetric, so all entries match.
      EXPECT_EQ(back->edges[k].information, g.edges[k].information);
    }
    EXPECT_EQ(back->fixed, g.fixed);
    EXPECT_EQ(ToG2oString(*back), ToG2oString(g));
  }
}

TEST(G2oIoTest, ReadsG2oUpperTriangleRowMajor) {
  const std::string path = WriteText("upper.g2o",
                                     "# comment\n\nVERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\n"
                                     "EDGE_SE2 0 1 1 2 0.5  10 1 2 20 3 30\nFIX 0\n");
  absl::StatusOr<PoseGraphFile> g = ReadPoseGraphFile(path);
  ASSERT_TRUE(g.ok()) << g.status();
  ASSERT_EQ(g->edges.size(), 1u);
  Eigen::Matrix3d expected;
  expected << 10, 1, 2, 1, 20, 3, 2, 3, 30;
  EXPECT_EQ(g->edges[0].information, expected);
  EXPECT_EQ(g->edges[0].measurement.y(), 2.0);
  EXPECT_EQ(g->fixed, std::set<int64_t>{0});
}

TEST(G2oIoTest, ReadsToroInformationInItsOwnOrder) {
  // EDGE2 i j x y th Ixx Ixy Iyy Itt Ixt Iyt
  const std::string path = WriteText("toro.graph",
                                     "VERTEX2 0 0 0 0\nVERTEX2 1 1 0 0\n"
                                     "EDGE2 0 1 1 0 0  10 1 20 30 2 3\n");
  absl::StatusOr<PoseGraphFile> g = ReadPoseGraphFile(path);
  ASSERT_TRUE(g.ok()) << g.status();
  ASSERT_EQ(g->edges.size(), 1u);
  Eigen::Matrix3d expected;
  expected << 10, 1, 2, 1, 20, 3, 2, 3, 30;
  EXPECT_EQ(g->edges[0].information, expected);
  EXPECT_EQ(g->vertices.size(), 2u);
}

TEST(G2oIoTest, ReadsIsamSquareRootInformation) {
  // ODOMETRY i j x y th Rxx Rxy Rxt Ryy Ryt Rtt, Ω = RᵀR.
  const std::string path = WriteText("isam.txt", "ODOMETRY 0 1 1 0 0  2 1 0 3 0 4\n"
                                                 "EDGE2 1 0 -1 0 0  2 0 0 2 0 2\n");
  absl::StatusOr<PoseGraphFile> g = ReadPoseGraphFile(path);
  ASSERT_TRUE(g.ok()) << g.status();
  Eigen::Matrix3d r;
  r << 2, 1, 0, 0, 3, 0, 0, 0, 4;
  EXPECT_TRUE(g->edges[0].information.isApprox(r.transpose() * r));
  EXPECT_TRUE(g->edges[1].information.isApprox(Eigen::Matrix3d::Identity() * 4));
}

TEST(G2oIoTest, DetectsIsamGroundTruthLayoutWithoutOdometryLines) {
  // iSAM ground-truth style: EDGE2 only, "50 0 0 50 0 100" is not SPD in TORO order.
  const std::string path = WriteText("isam_gt.txt", "EDGE2 0 1 1 0 0 50 0 0 50 0 100\n");
  absl::StatusOr<PoseGraphFile> g = ReadPoseGraphFile(path);
  ASSERT_TRUE(g.ok()) << g.status();
  EXPECT_NEAR(g->edges[0].information(0, 0), 2500, 1e-9);
  EXPECT_NEAR(g->edges[0].information(2, 2), 10000, 1e-9);
  // Explicit TORO refuses it with the line.
  absl::StatusOr<PoseGraphFile> toro = ReadPoseGraphFile(path, PoseGraphFormat::kToro);
  ASSERT_FALSE(toro.ok());
  EXPECT_THAT(std::string(toro.status().message()), ::testing::HasSubstr("isam_gt.txt:1:"));
}

TEST(G2oIoTest, EdgesOnlyFileHasNoVertices) {
  const std::string path = WriteText("edges.g2o", "EDGE_SE2 0 1 1 0 0 1 0 0 1 0 1\n"
                                                  "EDGE_SE2 1 2 1 0 0 1 0 0 1 0 1\n");
  absl::StatusOr<PoseGraphFile> g = ReadPoseGraphFile(path);
  ASSERT_TRUE(g.ok()) << g.status();
  EXPECT_TRUE(g->vertices.empty());
  EXPECT_EQ(g->edges.size(), 2u);
}

struct BadCase {
  std::string text;
  std::string expected;  // substring of the message
};

TEST(G2oIoTest, MalformedLinesAreInvalidArgumentWithFileAndLine) {
  const std::vector<BadCase> cases = {
      {"VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 x 0\n", "bad.g2o:2: VERTEX_SE2: bad number 'x'"},
      {"EDGE_SE2 0 1 1 0 0 1 0 0 1 0\n", "bad.g2o:1: EDGE_SE2: expected 11 fields"},
      {"EDGE_SE2 0 1 1 0 0 1 0 0 -1 0 1\n", "bad.g2o:1: EDGE_SE2: information matrix is not symmetric positive definite"},
      {"EDGE_SE2 0 1 1 0 nan 1 0 0 1 0 1\n", "bad.g2o:1: EDGE_SE2: bad number 'nan'"},
      {"EDGE_SE2 3 3 1 0 0 1 0 0 1 0 1\n", "self-loop"},
      {"VERTEX_SE2 0 0 0 0\nVERTEX_SE2 0 0 0 0\n", "bad.g2o:2: VERTEX_SE2: duplicate vertex 0"},
      {"\n# ok\nVERTEX_XYZ 0 0 0\n", "bad.g2o:3: VERTEX_XYZ: unknown tag"},
      {"VERTEX_SE3:QUAT 0 0 0 0 0 0 0 1\n", "bad.g2o:1: VERTEX_SE3:QUAT: 3-D pose graphs are not supported"},
      {"VERTEX_SE2 0 0 0 0\nEDGE2 0 1 1 0 0 1 0 1 1 0 0\n", "may not be mixed"},
      {"EDGE_SE2 a 1 1 0 0 1 0 0 1 0 1\n", "bad vertex id 'a'"},
  };
  for (const BadCase& c : cases) {
    const std::string path = WriteText("bad.g2o", c.text);
    absl::StatusOr<PoseGraphFile> g = ReadPoseGraphFile(path);
    ASSERT_FALSE(g.ok()) << c.text;
    EXPECT_EQ(g.status().code(), absl::StatusCode::kInvalidArgument) << c.text;
    EXPECT_THAT(std::string(g.status().message()), ::testing::HasSubstr(c.expected)) << c.text;
  }
}

TEST(G2oIoTest, MissingFileIsAnError) {
  EXPECT_FALSE(ReadPoseGraphFile(TempPath("does_not_exist.g2o")).ok());
}

TEST(G2oIoTest, ReadsCommittedVertigoIntelGraph) {
  absl::StatusOr<PoseGraphFile> g =
      ReadPoseGraphFile(std::string(ADIT_SOURCE_DIR) + "/data/test/vertigo_intel.g2o.gz");
  ASSERT_TRUE(g.ok()) << g.status();
  EXPECT_EQ(g->vertices.size(), 943u);
  EXPECT_EQ(g->edges.size(), 1837u);
}

}  // namespace
}  // namespace adit::core
