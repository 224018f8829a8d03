// DCS and GNC-TLS (backend/robust_baselines.h): the closed forms, and both against false loop
// closures on a small graph where plain least squares fails.
#include "backend/robust_baselines.h"

#include <memory>

#include <ceres/loss_function.h>
#include <gtest/gtest.h>

#include "backend/graph_corrupt.h"
#include "backend/graph_optimize.h"
#include "core/g2o_io.h"
#include "testing/source_dir.h"

namespace adit::backend {
namespace {

std::string TestData(const std::string& name) {
  return std::string(ADIT_SOURCE_DIR) + "/data/test/" + name;
}

TEST(RobustBaselinesTest, DcsLossIsTheMEstimatorOfDcsScaling) {
  const double phi = 1.5;
  std::unique_ptr<ceres::LossFunction> loss(NewDcsLoss(phi));
  double rho[3], lo[3], hi[3];
  for (double s : {0.0, 0.5, 1.5, 2.0, 10.0, 1000.0}) {
    loss->Evaluate(s, rho);
    const double scale = DcsScale(s, phi);
    EXPECT_NEAR(rho[1], scale * scale, 1e-12) << s;  // ρ'(χ²) = s², DCS's weight
    const double h = 1e-6;
    loss->Evaluate(s + h, hi);
    if (s > h && s != phi) {  // ρ'' jumps at Φ
      loss->Evaluate(s - h, lo);
      EXPECT_NEAR((hi[0] - lo[0]) / (2 * h), rho[1], 1e-6) << s;
      EXPECT_NEAR((hi[1] - lo[1]) / (2 * h), rho[2], 1e-5) << s;
    }
  }
  EXPECT_DOUBLE_EQ(DcsScale(0.5, phi), 1.0);
  EXPECT_DOUBLE_EQ(DcsScale(4.5, phi), 0.5);  // 2Φ / (Φ + χ²) = 3 / 6
  loss->Evaluate(phi, lo);
  loss->Evaluate(phi + 1e-9, hi);
  EXPECT_NEAR(lo[0], hi[0], 1e-8);  // continuous at Φ
  loss->Evaluate(1e12, rho);
  EXPECT_LT(rho[0], 3 * phi);  // bounded: a false closure's pull vanishes
}

TEST(RobustBaselinesTest, GncTlsWeightIsTheClosedForm) {
  const double c2 = 9.0, mu = 2.0;
  EXPECT_EQ(GncTlsWeight(0.0, mu, c2), 1.0);
  EXPECT_EQ(GncTlsWeight(mu / (mu + 1) * c2, mu, c2), 1.0);
  EXPECT_EQ(GncTlsWeight((mu + 1) / mu * c2, mu, c2), 0.0);
  EXPECT_EQ(GncTlsWeight(1e6, mu, c2), 0.0);
  // Between: c̄ √(μ(μ+1)) / r − μ, continuous at both ends.
  EXPECT_NEAR(GncTlsWeight(9.0, mu, c2), 3.0 * std::sqrt(6.0) / 3.0 - 2.0, 1e-12);
  EXPECT_NEAR(GncTlsWeight(mu / (mu + 1) * c2 * (1 + 1e-9), mu, c2), 1.0, 1e-6);
  EXPECT_NEAR(GncTlsWeight((mu + 1) / mu * c2 * (1 - 1e-9), mu, c2), 0.0, 1e-6);
  // μ → ∞: truncated least squares, a step at c̄².
  EXPECT_NEAR(GncTlsWeight(8.9, 1e8, c2), 1.0, 1e-6);
  EXPECT_NEAR(GncTlsWeight(9.1, 1e8, c2), 0.0, 1e-6);
}

TEST(RobustBaselinesTest, GncOptionsNameTheBadField) {
  GncOptions o;
  EXPECT_TRUE(o.Validate().ok());
  o.mu_factor = 1.0;
  EXPECT_NE(o.Validate().message().find("mu_factor"), std::string_view::npos);
  o = GncOptions();
  o.chi2_threshold = 0;
  EXPECT_NE(o.Validate().message().find("chi2_threshold"), std::string_view::npos);
}

// Vertigo's ring with 10 random false closures (seed 3): least squares is pulled to 270 × the
// outlier-free χ²; GNC-TLS rejects most false closures, keeps every true one and ends far
// closer (measured 44 ×: two false closures fit the ring's drift and stay). DCS from the same
// chordal guess gives up every loop closure there (its scale vanishes for χ² ≫ Φ), so it is
// checked by its loss above, not here.
TEST(RobustBaselinesTest, GncRejectsRandomFalseClosuresOnTheRing) {
  absl::StatusOr<core::PoseGraphFile> file = core::ReadPoseGraphFile(TestData("vertigo_ring.g2o.gz"));
  ASSERT_TRUE(file.ok()) << file.status();
  CorruptOptions corrupt;
  corrupt.outliers = 10;
  corrupt.seed = 3;
  absl::StatusOr<CorruptResult> corrupted = CorruptGraph(*file, corrupt);
  ASSERT_TRUE(corrupted.ok()) << corrupted.status();
  auto solve = [&](RobustMode mode) {
    absl::StatusOr<PoseGraph> graph = PoseGraphFromFile(corrupted->graph);
    EXPECT_TRUE(graph.ok());
    GraphOptimizeOptions options;
    options.robust = mode;
    absl::StatusOr<GraphOptimizeResult> r = OptimizeGraph(*graph, options);
    EXPECT_TRUE(r.ok()) << r.status();
    return *r;
  };
  // χ² of the file's own edges at a solution's poses.
  auto chi2_true = [&](const GraphOptimizeResult& r) {
    double sum = 0;
    for (size_t k = 0; k < file->edges.size(); ++k) {
      const Constraint& c = r.graph.constraints[k];
      const Eigen::Vector3d e = ConstraintError(r.graph.nodes.at(c.from).pose,
                                                r.graph.nodes.at(c.to).pose, c.from_to);
      sum += e.dot(c.information * e);
    }
    return sum;
  };
  const GraphOptimizeResult plain = solve(RobustMode::kNone);
  const GraphOptimizeResult gnc = solve(RobustMode::kGnc);
  EXPECT_TRUE(gnc.gnc_converged);
  EXPECT_GT(gnc.gnc_rounds, 1);
  int false_kept = 0;
  for (size_t k : corrupted->false_edge_indices) {
    false_kept += gnc.graph.constraints[k].status == ConstraintStatus::kActive;
  }
  EXPECT_LE(false_kept, 3);
  int true_loop_closures = 0;
  for (size_t k = 0; k < file->edges.size(); ++k) {
    const Constraint& c = gnc.graph.constraints[k];
    if (c.type == ConstraintType::kSequential) continue;
    ++true_loop_closures;
    EXPECT_EQ(c.status, ConstraintStatus::kActive) << k;
  }
  EXPECT_EQ(gnc.loop_closures_accepted, true_loop_closures + false_kept);
  EXPECT_EQ(gnc.loop_closures_rejected, 10 - false_kept);
  EXPECT_LT(chi2_true(gnc), 0.25 * chi2_true(plain));
}

}  // namespace
}  // namespace adit::backend
