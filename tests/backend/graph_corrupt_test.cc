// Tests of backend/graph_corrupt.h (Vertigo-style false loop closures) on small synthetic graphs.
#include "backend/graph_corrupt.h"

#include <cmath>
#include <numbers>
#include <random>
#include <set>
#include <utility>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "core/g2o_io.h"
#include "core/pose2.h"

namespace adit::backend {
namespace {

using ::testing::HasSubstr;

Eigen::Matrix3d Diagonal(double xy, double theta) {
  return Eigen::Vector3d(xy, xy, theta).asDiagonal();
}

// Two and a bit laps of a 7 x 7 m square (28 vertices a lap, 1 m steps, noisy odometry), vertices
// chained from the odometry, loop closures i-28 → i every 7 vertices of the second lap, all with
// one information matrix except one odd closure.
core::PoseGraphFile SquareGraph(int vertices = 60) {
  std::mt19937 rng(7);
  std::normal_distribution<double> noise(0.0, 0.02);
  core::PoseGraphFile file;
  file.vertices[0] = core::Pose2();
  file.fixed.insert(0);
  std::vector<core::Pose2> truth{core::Pose2()};
  for (int i = 1; i < vertices; ++i) {
    const bool corner = i % 7 == 0;
    const core::Pose2 step(1.0, 0.0, corner ? std::numbers::pi / 2 : 0.0);
    truth.push_back(truth.back() * step);
    const core::Pose2 measured(step.x() + noise(rng), step.y() + noise(rng),
                               step.theta() + noise(rng));
    file.edges.push_back({i - 1, i, measured, Diagonal(100, 400)});
    file.vertices[i] = file.vertices[i - 1] * measured;
  }
  for (int i = 28; i < vertices; i += 7) {
    file.edges.push_back({i - 28, i, truth[i - 28].between(truth[i]), Diagonal(50, 200)});
  }
  if (vertices > 33) {
    file.edges.push_back({3, 33, truth[3].between(truth[33]), Diagonal(10, 20)});  // the odd one
  }
  return file;
}

std::pair<int64_t, int64_t> Key(int64_t a, int64_t b) { return {std::min(a, b), std::max(a, b)}; }

CorruptOptions Options(OutlierMode mode, int outliers, uint64_t seed = 1) {
  CorruptOptions o;
  o.mode = mode;
  o.outliers = outliers;
  o.seed = seed;
  return o;
}

void ExpectPoseNear(const core::Pose2& a, const core::Pose2& b, double tolerance) {
  EXPECT_NEAR(a.x(), b.x(), tolerance);
  EXPECT_NEAR(a.y(), b.y(), tolerance);
  EXPECT_NEAR(core::NormalizeAngle(a.theta() - b.theta()), 0.0, tolerance);
}

TEST(GraphCorruptTest, AppendsFalseEdgesAndKeepsTheOriginalsInOrder) {
  const core::PoseGraphFile in = SquareGraph();
  absl::StatusOr<CorruptResult> r = CorruptGraph(in, Options(OutlierMode::kRandom, 20));
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(r->vertices, 60);
  ASSERT_EQ(r->graph.edges.size(), in.edges.size() + 20);
  for (size_t i = 0; i < in.edges.size(); ++i) {
    EXPECT_EQ(r->graph.edges[i].from, in.edges[i].from);
    EXPECT_EQ(r->graph.edges[i].to, in.edges[i].to);
    EXPECT_EQ(r->graph.edges[i].measurement.vector(), in.edges[i].measurement.vector());
    EXPECT_EQ(r->graph.edges[i].information, in.edges[i].information);
  }
  EXPECT_EQ(r->graph.vertices.size(), in.vertices.size());
  for (const auto& [id, pose] : in.vertices) {
    EXPECT_EQ(r->graph.vertices.at(id).vector(), pose.vector());
  }
  EXPECT_EQ(r->graph.fixed, in.fixed);
  ASSERT_EQ(r->false_edges.size(), 20u);
  ASSERT_EQ(r->false_edge_indices.size(), 20u);
  for (size_t k = 0; k < 20; ++k) {
    EXPECT_EQ(r->false_edge_indices[k], in.edges.size() + k);
    EXPECT_EQ(r->graph.edges[r->false_edge_indices[k]].from, r->false_edges[k].from);
    EXPECT_EQ(r->graph.edges[r->false_edge_indices[k]].to, r->false_edges[k].to);
  }
}

TEST(GraphCorruptTest, FalseEdgesSkipConsecutiveAndAlreadyConnectedPairs) {
  const core::PoseGraphFile in = SquareGraph();
  std::set<std::pair<int64_t, int64_t>> original;
  for (const auto& e : in.edges) original.insert(Key(e.from, e.to));
  for (OutlierMode mode : {OutlierMode::kRandom, OutlierMode::kLocal, OutlierMode::kGroup,
                           OutlierMode::kLocalGroup}) {
    absl::StatusOr<CorruptResult> r = CorruptGraph(in, Options(mode, 200));
    ASSERT_TRUE(r.ok()) << ToString(mode) << ": " << r.status();
    ASSERT_EQ(r->false_edges.size(), 200u) << ToString(mode);
    std::set<std::pair<int64_t, int64_t>> added;
    for (const FalseEdge& e : r->false_edges) {
      EXPECT_LT(e.from, e.to) << ToString(mode);
      EXPECT_GT(e.to - e.from, 1) << ToString(mode);
      EXPECT_TRUE(in.vertices.contains(e.from) && in.vertices.contains(e.to));
      EXPECT_FALSE(original.contains(Key(e.from, e.to)))
          << ToString(mode) << ": " << e.from << " " << e.to;
      EXPECT_TRUE(added.insert(Key(e.from, e.to)).second)
          << ToString(mode) << ": duplicate " << e.from << " " << e.to;
    }
  }
}

TEST(GraphCorruptTest, SameSeedGivesTheSameGraphAnotherSeedAnother) {
  const core::PoseGraphFile in = SquareGraph();
  for (OutlierMode mode : {OutlierMode::kRandom, OutlierMode::kLocal, OutlierMode::kGroup,
                           OutlierMode::kLocalGroup}) {
    absl::StatusOr<CorruptResult> a = CorruptGraph(in, Options(mode, 30, 42));
    absl::StatusOr<CorruptResult> b = CorruptGraph(in, Options(mode, 30, 42));
    absl::StatusOr<CorruptResult> c = CorruptGraph(in, Options(mode, 30, 43));
    ASSERT_TRUE(a.ok() && b.ok() && c.ok());
    EXPECT_EQ(core::ToG2oString(a->graph), core::ToG2oString(b->graph)) << ToString(mode);
    EXPECT_NE(core::ToG2oString(a->graph), core::ToG2oString(c->graph)) << ToString(mode);
  }
}

TEST(GraphCorruptTest, LocalModeStaysWithinTheWindow) {
  CorruptOptions o = Options(OutlierMode::kLocal, 100);
  o.local_window = 5;
  absl::StatusOr<CorruptResult> r = CorruptGraph(SquareGraph(), o);
  ASSERT_TRUE(r.ok()) << r.status();
  std::set<int64_t> spans;
  for (const FalseEdge& e : r->false_edges) {
    EXPECT_GE(e.to - e.from, 2);
    EXPECT_LE(e.to - e.from, 5);
    spans.insert(e.to - e.from);
  }
  EXPECT_EQ(spans, (std::set<int64_t>{2, 3, 4, 5}));
}

// Vertigo's --local with --groupsize: groups of consecutive pairs whose first pair lies 2 to
// window vertices apart, one false alignment per group.
TEST(GraphCorruptTest, LocalGroupsStayWithinTheWindowAndShareOneAlignment) {
  const core::PoseGraphFile in = SquareGraph();
  CorruptOptions o = Options(OutlierMode::kLocalGroup, 30);
  o.group_size = 5;
  o.local_window = 6;
  absl::StatusOr<CorruptResult> r = CorruptGraph(in, o);
  ASSERT_TRUE(r.ok()) << r.status();
  ASSERT_EQ(r->false_edges.size(), 30u);
  std::set<int64_t> spans;
  for (size_t k = 0; k < r->false_edges.size(); ++k) {
    const FalseEdge& e = r->false_edges[k];
    const FalseEdge& first = r->false_edges[k - k % 5];
    EXPECT_EQ(e.group, static_cast<int>(k / 5));
    EXPECT_EQ(e.from - first.from, static_cast<int64_t>(k % 5));
    EXPECT_EQ(e.to - e.from, first.to - first.from);
    EXPECT_GE(e.to - e.from, 2);
    EXPECT_LE(e.to - e.from, 6);
    spans.insert(e.to - e.from);
    const auto alignment = [&](const FalseEdge& f, size_t index) {
      const core::Pose2& z = r->graph.edges[r->false_edge_indices[index]].measurement;
      return in.vertices.at(f.from) * z * in.vertices.at(f.to).inverse();
    };
    ExpectPoseNear(alignment(e, k), alignment(first, k - k % 5), 1e-9);
  }
  EXPECT_GT(spans.size(), 1u);
}

TEST(GraphCorruptTest, GroupsAreConsecutivePairsConsistentWithOneFalseAlignment) {
  const core::PoseGraphFile in = SquareGraph();
  CorruptOptions o = Options(OutlierMode::kGroup, 25);
  o.group_size = 10;
  absl::StatusOr<CorruptResult> r = CorruptGraph(in, o);
  ASSERT_TRUE(r.ok()) << r.status();
  ASSERT_EQ(r->false_edges.size(), 25u);
  // Groups of 10, 10 and the remaining 5.
  const std::vector<size_t> starts{0, 10, 20, 25};
  for (size_t g = 0; g + 1 < starts.size(); ++g) {
    const FalseEdge& first = r->false_edges[starts[g]];
    for (size_t k = starts[g]; k < starts[g + 1]; ++k) {
      const FalseEdge& e = r->false_edges[k];
      const int64_t offset = static_cast<int64_t>(k - starts[g]);
      EXPECT_EQ(e.group, static_cast<int>(g));
      EXPECT_EQ(e.from, first.from + offset);
      EXPECT_EQ(e.to, first.to + offset);
      const core::Pose2& z = r->graph.edges[r->false_edge_indices[k]].measurement;
      // One rigid alignment for the whole group: map_from_b = map_from_a(from) · Z · (to)⁻¹.
      const core::Pose2 alignment = in.vertices.at(e.from) * z * in.vertices.at(e.to).inverse();
      const core::Pose2& z0 = r->graph.edges[r->false_edge_indices[starts[g]]].measurement;
      const core::Pose2 alignment0 =
          in.vertices.at(first.from) * z0 * in.vertices.at(first.to).inverse();
      ExpectPoseNear(alignment, alignment0, 1e-9);
      if (k + 1 < starts[g + 1]) {
        // Z_{k+1} = odometry(from → from+1)⁻¹ · Z_k · odometry(to → to+1).
        const core::Pose2& odo_from = in.edges[e.from].measurement;  // edge i is i → i+1
        const core::Pose2& odo_to = in.edges[e.to].measurement;
        ASSERT_EQ(in.edges[e.from].from, e.from);
        ASSERT_EQ(in.edges[e.to].from, e.to);
        const core::Pose2& next = r->graph.edges[r->false_edge_indices[k + 1]].measurement;
        ExpectPoseNear(odo_from.inverse() * z * odo_to, next, 1e-9);
      }
    }
  }
  // The steps come from the odometry edges: without vertex lines the groups are the same.
  core::PoseGraphFile edges_only = in;
  edges_only.vertices.clear();
  edges_only.fixed.clear();
  absl::StatusOr<CorruptResult> r2 = CorruptGraph(edges_only, o);
  ASSERT_TRUE(r2.ok()) << r2.status();
  for (size_t k = 0; k < r->false_edges.size(); ++k) {
    const auto& a = r->graph.edges[r->false_edge_indices[k]];
    const auto& b = r2->graph.edges[r2->false_edge_indices[k]];
    EXPECT_EQ(a.from, b.from);
    EXPECT_EQ(a.to, b.to);
    EXPECT_EQ(a.measurement.vector(), b.measurement.vector());
  }
}

TEST(GraphCorruptTest, InformationIsTheTypicalInlierLoopClosures) {
  for (OutlierMode mode : {OutlierMode::kRandom, OutlierMode::kLocal, OutlierMode::kGroup,
                           OutlierMode::kLocalGroup}) {
    absl::StatusOr<CorruptResult> r = CorruptGraph(SquareGraph(), Options(mode, 20));
    ASSERT_TRUE(r.ok());
    EXPECT_EQ(r->information, Diagonal(50, 200));
    for (size_t index : r->false_edge_indices) {
      EXPECT_EQ(r->graph.edges[index].information, Diagonal(50, 200)) << ToString(mode);
    }
  }
  // Loop closures with a matrix each: the one of median determinant.
  core::PoseGraphFile distinct = SquareGraph(20);
  const std::vector<double> scales{1, 9, 5, 3, 7};
  for (int i = 0; i < 5; ++i) {
    distinct.edges.push_back({i, i + 10, core::Pose2(), scales[i] * Eigen::Matrix3d::Identity()});
  }
  absl::StatusOr<CorruptResult> median = CorruptGraph(distinct, Options(OutlierMode::kRandom, 5));
  ASSERT_TRUE(median.ok());
  EXPECT_EQ(median->graph.edges.back().information, 5 * Eigen::Matrix3d::Identity());
  // Without loop closures: the sequential edges' information.
  core::PoseGraphFile odometry_only = SquareGraph(20);
  absl::StatusOr<CorruptResult> r = CorruptGraph(odometry_only, Options(OutlierMode::kRandom, 5));
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->graph.edges.back().information, Diagonal(100, 400));
}

TEST(GraphCorruptTest, MeasurementsFollowVertigosSpread) {
  // A 400-vertex chain has room for 2000 random false edges.
  core::PoseGraphFile chain;
  for (int i = 1; i < 400; ++i) {
    chain.edges.push_back({i - 1, i, core::Pose2(1, 0, 0), Diagonal(1, 1)});
  }
  absl::StatusOr<CorruptResult> r = CorruptGraph(chain, Options(OutlierMode::kRandom, 2000));
  ASSERT_TRUE(r.ok()) << r.status();
  Eigen::Vector3d sum = Eigen::Vector3d::Zero(), sum_sq = Eigen::Vector3d::Zero();
  for (size_t index : r->false_edge_indices) {
    const Eigen::Vector3d v = r->graph.edges[index].measurement.vector();
    sum += v;
    sum_sq += v.cwiseProduct(v);
  }
  const Eigen::Vector3d mean = sum / 2000.0;
  const Eigen::Vector3d sd = (sum_sq / 2000.0 - mean.cwiseProduct(mean)).cwiseSqrt();
  EXPECT_NEAR(mean.x(), 0.0, 0.03);
  EXPECT_NEAR(mean.y(), 0.0, 0.03);
  EXPECT_NEAR(mean.z(), 0.0, 0.02);
  EXPECT_NEAR(sd.x(), 0.3, 0.03);
  EXPECT_NEAR(sd.y(), 0.3, 0.03);
  EXPECT_NEAR(sd.z(), 10.0 * std::numbers::pi / 180.0, 0.02);
}

TEST(GraphCorruptTest, FillsANearlyFullGraphAndSaysWhenItCannot) {
  // A 6-vertex chain: 15 pairs, 5 connected, 10 left.
  core::PoseGraphFile chain;
  for (int i = 1; i < 6; ++i) {
    chain.edges.push_back({i - 1, i, core::Pose2(1, 0, 0), Diagonal(1, 1)});
  }
  absl::StatusOr<CorruptResult> full = CorruptGraph(chain, Options(OutlierMode::kRandom, 10));
  ASSERT_TRUE(full.ok()) << full.status();
  std::set<std::pair<int64_t, int64_t>> pairs;
  for (const FalseEdge& e : full->false_edges) pairs.insert({e.from, e.to});
  EXPECT_EQ(pairs.size(), 10u);
  absl::StatusOr<CorruptResult> over = CorruptGraph(chain, Options(OutlierMode::kRandom, 11));
  EXPECT_EQ(over.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(over.status().message(), HasSubstr("only 10 of 11"));
  // 200 vertices connected pairwise but for three pairs: random draws hit them rarely (6 in
  // 40 000), so the edges come from the enumeration of what is left.
  core::PoseGraphFile dense;
  const std::set<std::pair<int64_t, int64_t>> free_pairs{{10, 50}, {20, 150}, {100, 199}};
  for (int64_t i = 0; i < 200; ++i) {
    for (int64_t j = i + 1; j < 200; ++j) {
      if (!free_pairs.contains({i, j})) {
        dense.edges.push_back({i, j, core::Pose2(), Diagonal(1, 1)});
      }
    }
  }
  absl::StatusOr<CorruptResult> last = CorruptGraph(dense, Options(OutlierMode::kRandom, 3));
  ASSERT_TRUE(last.ok()) << last.status();
  std::set<std::pair<int64_t, int64_t>> found;
  for (const FalseEdge& e : last->false_edges) found.insert({e.from, e.to});
  EXPECT_EQ(found, free_pairs);
  EXPECT_THAT(CorruptGraph(dense, Options(OutlierMode::kRandom, 4)).status().message(),
              HasSubstr("only 3 of 4"));
  // Groups of 3: anchors (0,2), (0,3) and (1,3); (1,3) shares the pair (1,3) with (0,2), so two
  // groups fit whatever the order.
  CorruptOptions group = Options(OutlierMode::kGroup, 9);
  group.group_size = 3;
  absl::StatusOr<CorruptResult> groups = CorruptGraph(chain, group);
  EXPECT_EQ(groups.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(groups.status().message(), HasSubstr("only 6 of 9"));
}

TEST(GraphCorruptTest, RejectsBadOptionsAndTinyGraphs) {
  const core::PoseGraphFile in = SquareGraph();
  CorruptOptions o = Options(OutlierMode::kRandom, -1);
  EXPECT_THAT(CorruptGraph(in, o).status().message(), HasSubstr("outliers"));
  o = Options(OutlierMode::kGroup, 10);
  o.group_size = 0;
  EXPECT_THAT(CorruptGraph(in, o).status().message(), HasSubstr("group size"));
  o.group_size = 59;
  EXPECT_THAT(CorruptGraph(in, o).status().message(), HasSubstr("does not fit"));
  o = Options(OutlierMode::kLocal, 10);
  o.local_window = 1;
  EXPECT_THAT(CorruptGraph(in, o).status().message(), HasSubstr("local window"));
  EXPECT_THAT(CorruptGraph(in, Options(OutlierMode::kRandom, 2'000'000'000)).status().message(),
              HasSubstr("has only 1770 vertex pairs"));
  core::PoseGraphFile tiny;
  tiny.edges.push_back({0, 1, core::Pose2(1, 0, 0), Diagonal(1, 1)});
  tiny.edges.push_back({1, 2, core::Pose2(1, 0, 0), Diagonal(1, 1)});
  absl::StatusOr<CorruptResult> r = CorruptGraph(tiny, Options(OutlierMode::kRandom, 1));
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(r.status().message(), HasSubstr("at least 4"));
  core::PoseGraphFile no_edges;
  for (int i = 0; i < 5; ++i) no_edges.vertices[i] = core::Pose2(i, 0, 0);
  EXPECT_THAT(CorruptGraph(no_edges, Options(OutlierMode::kRandom, 1)).status().message(),
              HasSubstr("no edges"));
  // Zero outliers is a copy.
  absl::StatusOr<CorruptResult> none = CorruptGraph(in, Options(OutlierMode::kRandom, 0));
  ASSERT_TRUE(none.ok());
  EXPECT_EQ(core::ToG2oString(none->graph), core::ToG2oString(in));
}

TEST(GraphCorruptTest, ParsesAndNamesModes) {
  for (OutlierMode mode : {OutlierMode::kRandom, OutlierMode::kLocal, OutlierMode::kGroup,
                           OutlierMode::kLocalGroup}) {
    absl::StatusOr<OutlierMode> parsed = ParseOutlierMode(ToString(mode));
    ASSERT_TRUE(parsed.ok());
    EXPECT_EQ(*parsed, mode);
  }
  absl::StatusOr<OutlierMode> bad = ParseOutlierMode("switchable");
  EXPECT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(bad.status().message(), HasSubstr("random, local, group or local-group"));
}

}  // namespace
}  // namespace adit::backend
