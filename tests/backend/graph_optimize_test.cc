#include "backend/graph_optimize.h"

#include <cmath>
#include <fstream>
#include <numbers>
#include <random>

#include <gtest/gtest.h>

#include "backend/chordal_initializer.h"
#include "backend/graph_corrupt.h"
#include "core/covariance.h"
#include "core/g2o_io.h"
#include "testing/source_dir.h"

namespace adit::backend {
namespace {

std::string TestData(const std::string& name) { return std::string(ADIT_SOURCE_DIR) + "/data/test/" + name; }

GraphOptimizeOptions WithInit(InitMethod init) {
  GraphOptimizeOptions o;
  o.init = init;
  return o;
}

// data/test/manhattan300_rotnoise.g2o.gz: a 300-node slice of Olson's Manhattan world with
// measurements redrawn from the ground truth with σ_θ = 0.5 rad (header of the file). Started from
// the ground truth, LM reaches 367.689; chordal + LM reaches 367.840; the odometry spanning tree
// + LM is stuck at 623.7.
TEST(GraphOptimizeTest, ChordalInitReachesOptimumWhereOdometryInitGetsStuck) {
  absl::StatusOr<GraphOptimizeResult> chordal =
      OptimizeGraphFile(TestData("manhattan300_rotnoise.g2o.gz"), WithInit(InitMethod::kChordal));
  ASSERT_TRUE(chordal.ok()) << chordal.status();
  absl::StatusOr<GraphOptimizeResult> odometry =
      OptimizeGraphFile(TestData("manhattan300_rotnoise.g2o.gz"), WithInit(InitMethod::kOdometry));
  ASSERT_TRUE(odometry.ok()) << odometry.status();
  EXPECT_EQ(chordal->vertices, 300);
  EXPECT_EQ(chordal->edges, 432);
  EXPECT_NEAR(chordal->final_chi2, 367.840, 0.01);
  EXPECT_GT(odometry->final_chi2, 1.3 * chordal->final_chi2);
  EXPECT_LT(chordal->initial_chi2, odometry->initial_chi2);
}

TEST(GraphOptimizeTest, EveryInitReachesTheKnownOptimumOfVertigoIntel) {
  for (InitMethod init : {InitMethod::kChordal, InitMethod::kOdometry, InitMethod::kGiven}) {
    absl::StatusOr<GraphOptimizeResult> r = OptimizeGraphFile(TestData("vertigo_intel.g2o.gz"), WithInit(init));
    ASSERT_TRUE(r.ok()) << r.status();
    EXPECT_EQ(r->vertices, 943);
    EXPECT_EQ(r->edges, 1837);
    EXPECT_NEAR(r->final_chi2, 546.4611, 1e-3) << ToString(init);
    EXPECT_TRUE(r->converged);
    EXPECT_GT(r->given_chi2, r->final_chi2);
    if (init == InitMethod::kChordal) {
      EXPECT_LE(r->iterations, 3);
    }
  }
}

TEST(GraphOptimizeTest, RingReachesItsOptimumFromChordal) {
  absl::StatusOr<GraphOptimizeResult> r = OptimizeGraphFile(TestData("vertigo_ring.g2o.gz"), {});
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(r->vertices, 434);
  EXPECT_NEAR(r->final_chi2, 11.1631, 1e-3);
}

TEST(GraphOptimizeTest, ChordalInitIsExactOnNoiseFreeGraphs) {
  // A random walk with loop closures, noise-free measurements, no vertices.
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-1, 1);
  std::vector<core::Pose2> truth{core::Pose2()};
  for (int i = 1; i < 200; ++i) truth.push_back(truth.back() * core::Pose2(1 + 0.3 * u(rng), 0.2 * u(rng), 1.2 * u(rng)));
  core::PoseGraphFile file;
  Eigen::Matrix3d omega;
  omega << 30, 4, 2, 4, 20, -3, 2, -3, 50;
  for (int i = 1; i < 200; ++i) file.edges.push_back({i - 1, i, truth[i - 1].between(truth[i]), omega});
  for (int i = 10; i < 200; i += 7) file.edges.push_back({i - 10, i, truth[i - 10].between(truth[i]), omega});
  absl::StatusOr<PoseGraph> graph = PoseGraphFromFile(file);
  ASSERT_TRUE(graph.ok());
  ASSERT_TRUE(ChordalInitialize(&*graph).ok());
  EXPECT_LT(graph->Chi2(), 1e-16);
  for (int i = 0; i < 200; ++i) {
    const core::Pose2& p = graph->nodes.at(core::SubmapId{0, i}).pose;
    EXPECT_NEAR(p.x(), truth[i].x(), 1e-9);
    EXPECT_NEAR(p.y(), truth[i].y(), 1e-9);
    EXPECT_NEAR(core::NormalizeAngle(p.theta() - truth[i].theta()), 0, 1e-10);
  }
}

TEST(GraphOptimizeTest, WrittenResultReadsBackWithTheSameChi2) {
  absl::StatusOr<GraphOptimizeResult> r = OptimizeGraphFile(TestData("vertigo_ring.g2o.gz"), {});
  ASSERT_TRUE(r.ok());
  const std::string path = ::testing::TempDir() + "/graph_optimize_test_out.g2o";
  ASSERT_TRUE(core::WriteG2oFile(path, PoseGraphToFile(r->graph)).ok());
  absl::StatusOr<core::PoseGraphFile> back = core::ReadPoseGraphFile(path);
  ASSERT_TRUE(back.ok());
  absl::StatusOr<PoseGraph> graph = PoseGraphFromFile(*back);
  ASSERT_TRUE(graph.ok());
  EXPECT_EQ(graph->Chi2(), r->graph.Chi2());  // 17 significant digits: exact
  EXPECT_NEAR(graph->Chi2(), r->final_chi2, 1e-9);
}

TEST(GraphOptimizeTest, GivenInitNeedsVertices) {
  core::PoseGraphFile file;
  file.edges.push_back({0, 1, core::Pose2(1, 0, 0), Eigen::Matrix3d::Identity()});
  absl::StatusOr<PoseGraph> graph = PoseGraphFromFile(file);
  ASSERT_TRUE(graph.ok());
  EXPECT_EQ(OptimizeGraph(*graph, WithInit(InitMethod::kGiven)).status().code(),
            absl::StatusCode::kFailedPrecondition);
  EXPECT_FALSE(ParseInitMethod("spanning").ok());
  EXPECT_EQ(*ParseRobustMode("cauchy"), RobustMode::kCauchy);
}

TEST(GraphOptimizeTest, ComponentsAreAnchoredSeparately) {
  core::PoseGraphFile file;
  file.edges.push_back({0, 1, core::Pose2(1, 0, 0), Eigen::Matrix3d::Identity()});
  file.edges.push_back({5, 6, core::Pose2(0, 2, 0), Eigen::Matrix3d::Identity()});
  file.vertices[5] = core::Pose2(10, 10, 0.5);
  file.fixed.insert(5);
  absl::StatusOr<PoseGraph> graph = PoseGraphFromFile(file);
  ASSERT_TRUE(graph.ok());
  EXPECT_EQ(graph->ConnectedComponents().size(), 2u);
  absl::StatusOr<GraphOptimizeResult> r = OptimizeGraph(*graph, {});
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_LT(r->final_chi2, 1e-18);
  const core::Pose2 p5 = r->graph.nodes.at(core::SubmapId{0, 5}).pose;
  const core::Pose2 p6 = r->graph.nodes.at(core::SubmapId{0, 6}).pose;
  EXPECT_NEAR(p5.x(), 10, 1e-12);  // the fixed vertex keeps its pose
  EXPECT_NEAR(p6.x(), 10 - 2 * std::sin(0.5), 1e-9);
  EXPECT_NEAR(p6.y(), 10 + 2 * std::cos(0.5), 1e-9);
  EXPECT_NEAR(r->graph.nodes.at(core::SubmapId{0, 1}).pose.x(), 1, 1e-9);
}

// Issue 27, item 10: an optimisation that starts or ends with a χ² or a pose that is not finite is
// an error naming it, never "converged". The graphs are built in memory (the file readers refuse
// such numbers: tests/core/field_ranges_test.cc); before, the first optimised to "final_chi2":
// null, "converged": true, the second ended in Ceres' own message.
TEST(GraphOptimizeTest, NonFiniteChi2IsAnErrorNeverConverged) {
  core::PoseGraphFile far;
  far.edges.push_back({0, 1, core::Pose2(1e308, 1e308, 1e308), Eigen::Matrix3d::Identity()});
  core::PoseGraphFile triangle;
  triangle.edges.push_back({0, 1, core::Pose2(1, 0, 0), Eigen::Matrix3d::Identity()});
  triangle.edges.push_back({1, 2, core::Pose2(1, 0, 0), Eigen::Matrix3d::Identity()});
  triangle.edges.push_back(
      {0, 2, core::Pose2(1.7976931348623157e308, 0, 0), Eigen::Matrix3d::Identity()});
  for (const core::PoseGraphFile* file : {&far, &triangle}) {
    for (InitMethod init : {InitMethod::kChordal, InitMethod::kOdometry}) {
      absl::StatusOr<PoseGraph> graph = PoseGraphFromFile(*file);
      ASSERT_TRUE(graph.ok());
      if (file == &far && init == InitMethod::kOdometry) continue;  // exact: χ² = 0, finite
      absl::StatusOr<GraphOptimizeResult> r = OptimizeGraph(*graph, WithInit(init));
      ASSERT_FALSE(r.ok()) << ToString(init) << " final_chi2 " << r->final_chi2;
      EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument) << r.status();
      EXPECT_NE(r.status().message().find("not finite"), std::string::npos) << r.status();
    }
  }
  // Odometry init of the triangle: node 2 lands at 1.8e308 m, so the closing edge's term is
  // named.
  absl::StatusOr<PoseGraph> graph = PoseGraphFromFile(triangle);
  ASSERT_TRUE(graph.ok());
  const absl::Status s = OptimizeGraph(*graph, WithInit(InitMethod::kOdometry)).status();
  EXPECT_NE(s.message().find("solve: the χ² of constraint 1 (0/1 -> 0/2) is not finite before the "
                             "solve"),
            std::string::npos)
      << s;
}

TEST(GraphOptimizeTest, FileWithAMeasurementBeyondItsRangeIsRefusedWithFileAndLine) {
  const std::string path = ::testing::TempDir() + "/adit_graph_far.g2o";
  std::ofstream(path) << "EDGE_SE2 0 1 1 0 0 1 0 0 1 0 1\nEDGE_SE2 1 2 1 0 0 1 0 0 1 0 1\n"
                         "EDGE_SE2 0 2 1.7976931348623157e308 0 0 1 0 0 1 0 1\n";
  for (InitMethod init : {InitMethod::kChordal, InitMethod::kOdometry}) {
    absl::StatusOr<GraphOptimizeResult> r = OptimizeGraphFile(path, WithInit(init));
    ASSERT_FALSE(r.ok());
    EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_NE(r.status().message().find(path + ":3: EDGE_SE2: field 3 (x)"), std::string::npos)
        << r.status();
  }
}

// Grouped false loop closures (groups of 10 mutually consistent edges) support each other, so the
// search's per-hypothesis tests accept them; judged as clusters against the rest of the graph
// (DataAssociationOptions::judge_clusters) some are rejected as a whole. On Vertigo's ring with
// 50 grouped (seed 1) the search accepts 25; with the judgement 15 (measured).
TEST(GraphOptimizeTest, GroupJudgementRejectsGroupedFalseClosuresAsClusters) {
  absl::StatusOr<core::PoseGraphFile> file =
      core::ReadPoseGraphFile(TestData("vertigo_ring.g2o.gz"));
  ASSERT_TRUE(file.ok()) << file.status();
  CorruptOptions corrupt;
  corrupt.outliers = 50;
  corrupt.mode = OutlierMode::kGroup;
  corrupt.seed = 1;
  absl::StatusOr<CorruptResult> corrupted = CorruptGraph(*file, corrupt);
  ASSERT_TRUE(corrupted.ok()) << corrupted.status();
  struct Outcome {
    int false_accepted = 0;
    int64_t clusters_rejected = 0;
  };
  auto run = [&](bool judge) {
    absl::StatusOr<PoseGraph> graph = PoseGraphFromFile(corrupted->graph);
    EXPECT_TRUE(graph.ok());
    GraphOptimizeOptions options;
    options.robust = RobustMode::kLazy;
    options.association.judge_clusters = judge;
    absl::StatusOr<GraphOptimizeResult> r = OptimizeGraph(*graph, options);
    EXPECT_TRUE(r.ok()) << r.status();
    Outcome o;
    for (size_t k : corrupted->false_edge_indices) {
      o.false_accepted += r->graph.constraints[k].status == ConstraintStatus::kActive;
    }
    o.clusters_rejected = r->association.clusters_rejected;
    return o;
  };
  const Outcome without = run(false);
  const Outcome with = run(true);
  EXPECT_EQ(without.clusters_rejected, 0);
  EXPECT_GE(without.false_accepted, 20);
  EXPECT_GE(with.clusters_rejected, 1);
  EXPECT_LE(with.false_accepted, without.false_accepted - 10);  // at least one group of 10
}

}  // namespace
}  // namespace adit::backend
