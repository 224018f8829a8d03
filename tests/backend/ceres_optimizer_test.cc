#include "backend/ceres_optimizer.h"

#include <cmath>
#include <map>
#include <memory>
#include <numbers>
#include <random>

#include <ceres/ceres.h>
#include <gtest/gtest.h>

#include "backend/pose_graph.h"

namespace adit::backend {
namespace {

using core::Pose2;
using core::SubmapId;

Eigen::Matrix3d NonDiagonalInformation() {
  Eigen::Matrix3d omega;
  omega << 40, 12, -5,  //
      12, 25, 7,        //
      -5, 7, 90;
  return omega;
}

struct Evaluated {
  Eigen::Vector3d r;
  Eigen::Matrix<double, 3, 3, Eigen::RowMajor> ja, jb;
};

Evaluated Evaluate(const ceres::CostFunction& f, const double* a, const double* b) {
  Evaluated out;
  const double* params[2] = {a, b};
  double* jac[2] = {out.ja.data(), out.jb.data()};
  EXPECT_TRUE(f.Evaluate(params, out.r.data(), jac));
  return out;
}

TEST(PoseGraph2dCostTest, SquaredResidualIsG2oChi2WithNonDiagonalInformation) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-3, 3);
  const Eigen::Matrix3d omega = NonDiagonalInformation();
  for (int trial = 0; trial < 50; ++trial) {
    const Pose2 z(u(rng), u(rng), u(rng));
    const Pose2 xa(u(rng), u(rng), u(rng)), xb(u(rng), u(rng), u(rng));
    std::unique_ptr<ceres::CostFunction> f(CreatePoseGraph2dCostFunction(z, omega));
    const double a[3] = {xa.x(), xa.y(), xa.theta()}, b[3] = {xb.x(), xb.y(), xb.theta()};
    const Evaluated ev = Evaluate(*f, a, b);
    // Reference: e = t2v(Z⁻¹·(X_a⁻¹·X_b)) from plain Pose2 algebra.
    const Pose2 d = z.inverse() * (xa.inverse() * xb);
    const Eigen::Vector3d e(d.x(), d.y(), d.theta());
    EXPECT_NEAR(ev.r.squaredNorm(), e.dot(omega * e), 1e-9 * (1 + e.dot(omega * e)));
    EXPECT_TRUE(ConstraintError(xa, xb, z).isApprox(e, 1e-12) || (ConstraintError(xa, xb, z) - e).norm() < 1e-12);
  }
}

TEST(PoseGraph2dCostTest, AngleErrorIsWrappedNearPlusMinusPi) {
  const Eigen::Matrix3d omega = NonDiagonalInformation();
  // Measured rotation +179°, estimate −179°: the true error is 2°, not 358°.
  const Pose2 z(1, 0.5, std::numbers::pi - 0.0174533);
  const double a[3] = {0.3, -0.2, 0.1};
  const double b_theta = 0.1 + (-std::numbers::pi + 0.0174533);
  const double b[3] = {2.0, 1.0, b_theta};
  std::unique_ptr<ceres::CostFunction> f(CreatePoseGraph2dCostFunction(z, omega));
  const Evaluated ev = Evaluate(*f, a, b);
  const Pose2 d = z.inverse() * (Pose2(a[0], a[1], a[2]).inverse() * Pose2(b[0], b[1], b[2]));
  const Eigen::Vector3d e(d.x(), d.y(), d.theta());
  EXPECT_NEAR(std::abs(e.z()), 2 * 0.0174533, 1e-6);
  EXPECT_NEAR(ev.r.squaredNorm(), e.dot(omega * e), 1e-9);
  // Unwrapped parameters (θ + 2πk) give the same residual.
  const double b_shifted[3] = {b[0], b[1], b[2] + 4 * std::numbers::pi};
  const double a_shifted[3] = {a[0], a[1], a[2] - 2 * std::numbers::pi};
  const Evaluated ev2 = Evaluate(*f, a_shifted, b_shifted);
  EXPECT_NEAR((ev2.r - ev.r).norm(), 0, 1e-9);
}

TEST(PoseGraph2dCostTest, AnalyticJacobiansMatchAutomaticDifferentiation) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-3, 3);
  const Eigen::Matrix3d omega = NonDiagonalInformation();
  for (int trial = 0; trial < 100; ++trial) {
    const Pose2 z(u(rng), u(rng), u(rng));
    const double a[3] = {u(rng), u(rng), u(rng)}, b[3] = {u(rng), u(rng), u(rng)};
    std::unique_ptr<ceres::CostFunction> analytic(CreatePoseGraph2dCostFunction(z, omega));
    std::unique_ptr<ceres::CostFunction> autodiff(CreateAutoDiffPoseGraph2dCostFunction(z, omega));
    const Evaluated x = Evaluate(*analytic, a, b);
    const Evaluated y = Evaluate(*autodiff, a, b);
    EXPECT_LT((x.r - y.r).norm(), 1e-10);
    EXPECT_LT((x.ja - y.ja).norm(), 1e-9) << "trial " << trial;
    EXPECT_LT((x.jb - y.jb).norm(), 1e-9) << "trial " << trial;
  }
}

// A square loop of 4 poses with noisy odometry and one loop closure.
void AddSquare(CeresOptimizer* opt, int robot) {
  const Pose2 step(1.0, 0.0, std::numbers::pi / 2);
  Pose2 x;
  for (int i = 0; i < 4; ++i) {
    opt->SetPose(SubmapId{robot, i}, x);
    x = x * Pose2(1.05, 0.02, std::numbers::pi / 2 + 0.03);  // drifted initial guess
  }
  for (int i = 0; i < 4; ++i) {
    Constraint c;
    c.id = core::ConstraintId{robot * 100 + i};
    c.from = SubmapId{robot, i};
    c.to = SubmapId{robot, (i + 1) % 4};
    c.from_to = step;
    c.information = NonDiagonalInformation();
    ASSERT_TRUE(opt->AddConstraint(c).ok());
  }
}

TEST(CeresOptimizerTest, ConsistentLoopConvergesToZeroChi2AndKeepsGaugeNode) {
  CeresOptimizer opt;
  AddSquare(&opt, 0);
  absl::StatusOr<SolveSummary> s = opt.Solve();
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_GT(s->initial_chi2, 1.0);
  EXPECT_LT(s->final_chi2, 1e-12);
  const Pose2 p0 = *opt.Pose(SubmapId{0, 0});
  EXPECT_EQ(p0.x(), 0.0);
  EXPECT_EQ(p0.theta(), 0.0);
  const Pose2 p2 = *opt.Pose(SubmapId{0, 2});
  EXPECT_NEAR(p2.x(), 1.0, 1e-6);
  EXPECT_NEAR(p2.y(), 1.0, 1e-6);
}

TEST(CeresOptimizerTest, EachComponentKeepsItsFirstNodeUntilJoined) {
  CeresOptimizer opt;
  AddSquare(&opt, 0);
  AddSquare(&opt, 1);
  opt.SetPose(SubmapId{1, 0}, Pose2(10, 5, 0.5));
  ASSERT_TRUE(opt.Solve().ok());
  EXPECT_NEAR(opt.Pose(SubmapId{1, 0})->x(), 10, 1e-12);
  EXPECT_NEAR(opt.Pose(SubmapId{1, 0})->theta(), 0.5, 1e-12);
  // Join: robot 1's first node is 3 m ahead of robot 0's first node.
  Constraint join;
  join.id = core::ConstraintId{999};
  join.from = SubmapId{0, 0};
  join.to = SubmapId{1, 0};
  join.from_to = Pose2(3, 0, 0);
  join.type = ConstraintType::kInterRobot;
  ASSERT_TRUE(opt.AddConstraint(join).ok());
  absl::StatusOr<SolveSummary> s = opt.Solve();
  ASSERT_TRUE(s.ok());
  EXPECT_LT(s->final_chi2, 1e-10);
  EXPECT_NEAR(opt.Pose(SubmapId{0, 0})->x(), 0, 1e-12);  // gauge: smallest id of the component
  EXPECT_NEAR(opt.Pose(SubmapId{1, 0})->x(), 3, 1e-6);
  EXPECT_NEAR(opt.Pose(SubmapId{1, 0})->theta(), 0, 1e-6);
}

// A local solve moves only its window (the rest is held for that solve only), lowers the χ² it
// reports over every constraint, and the next plain solve moves everything again.
TEST(CeresOptimizerTest, LocalSolveMovesOnlyItsWindow) {
  CeresOptimizer opt;
  AddSquare(&opt, 0);
  const std::map<SubmapId, Pose2> before = opt.Poses();
  const double chi2_before = opt.Chi2();
  SolveOptions local;
  local.variable_nodes = {SubmapId{0, 1}, SubmapId{0, 2}, SubmapId{7, 7}};  // unknown ids ignored
  absl::StatusOr<SolveSummary> s = opt.Solve(local);
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_EQ(s->initial_chi2, chi2_before);
  EXPECT_LT(s->final_chi2, chi2_before);
  EXPECT_NEAR(s->final_chi2, opt.Chi2(), 1e-12 * (1 + s->final_chi2));
  EXPECT_GT(s->final_chi2, 1e-6);  // node 3 held: the loop cannot close exactly
  const std::map<SubmapId, Pose2> after = opt.Poses();
  EXPECT_EQ(after.at(SubmapId{0, 3}).vector(), before.at(SubmapId{0, 3}).vector());
  EXPECT_EQ(after.at(SubmapId{0, 0}).vector(), before.at(SubmapId{0, 0}).vector());
  EXPECT_NE(after.at(SubmapId{0, 1}).vector(), before.at(SubmapId{0, 1}).vector());
  EXPECT_NE(after.at(SubmapId{0, 2}).vector(), before.at(SubmapId{0, 2}).vector());
  // A window of the gauge node alone has nothing to move.
  local.variable_nodes = {SubmapId{0, 0}};
  s = opt.Solve(local);
  ASSERT_TRUE(s.ok());
  EXPECT_EQ(s->iterations, 0);
  EXPECT_EQ(opt.Poses().at(SubmapId{0, 3}).vector(), before.at(SubmapId{0, 3}).vector());
  // Everything moves again afterwards.
  s = opt.Solve();
  ASSERT_TRUE(s.ok());
  EXPECT_LT(s->final_chi2, 1e-12);
}

TEST(CeresOptimizerTest, RemovedConstraintNoLongerActs) {
  CeresOptimizer opt;
  AddSquare(&opt, 0);
  Constraint wrong;
  wrong.id = core::ConstraintId{50};
  wrong.from = SubmapId{0, 0};
  wrong.to = SubmapId{0, 2};
  wrong.from_to = Pose2(5, 5, 0);
  ASSERT_TRUE(opt.AddConstraint(wrong).ok());
  ASSERT_TRUE(opt.Solve().ok());
  EXPECT_GT(opt.Chi2(), 1.0);
  ASSERT_TRUE(opt.RemoveConstraint(wrong.id).ok());
  EXPECT_FALSE(opt.HasConstraint(wrong.id));
  absl::StatusOr<SolveSummary> s = opt.Solve();
  ASSERT_TRUE(s.ok());
  EXPECT_LT(s->final_chi2, 1e-10);
  EXPECT_EQ(opt.RemoveConstraint(wrong.id).code(), absl::StatusCode::kNotFound);
}

TEST(CeresOptimizerTest, RejectsBadConstraints) {
  CeresOptimizer opt;
  opt.SetPose(SubmapId{0, 0}, Pose2());
  opt.SetPose(SubmapId{0, 1}, Pose2());
  Constraint c;
  c.id = core::ConstraintId{1};
  c.from = SubmapId{0, 0};
  c.to = SubmapId{0, 1};
  c.information = -Eigen::Matrix3d::Identity();
  EXPECT_EQ(opt.AddConstraint(c).code(), absl::StatusCode::kInvalidArgument);
  c.information.setIdentity();
  c.to = SubmapId{0, 7};
  EXPECT_EQ(opt.AddConstraint(c).code(), absl::StatusCode::kNotFound);
  c.to = SubmapId{0, 1};
  ASSERT_TRUE(opt.AddConstraint(c).ok());
  EXPECT_EQ(opt.AddConstraint(c).code(), absl::StatusCode::kAlreadyExists);
  EXPECT_EQ(opt.SetFixed(SubmapId{3, 3}, true).code(), absl::StatusCode::kNotFound);
}

TEST(CeresOptimizerTest, RobustLossLimitsAnOutliersPull) {
  // Two copies of the square, one with a gross false loop closure; with Cauchy the good part
  // stays closer to the truth than without.
  auto run = [](RobustLoss::Kind kind) {
    CeresOptimizer opt;
    AddSquare(&opt, 0);
    Constraint wrong;
    wrong.id = core::ConstraintId{50};
    wrong.from = SubmapId{0, 0};
    wrong.to = SubmapId{0, 2};
    wrong.from_to = Pose2(4, -3, 1.0);
    wrong.information = NonDiagonalInformation();
    EXPECT_TRUE(opt.AddConstraint(wrong, RobustLoss{kind, 1.0}).ok());
    EXPECT_TRUE(opt.Solve().ok());
    const Pose2 p2 = *opt.Pose(SubmapId{0, 2});
    return std::hypot(p2.x() - 1.0, p2.y() - 1.0);
  };
  const double plain = run(RobustLoss::Kind::kNone);
  const double cauchy = run(RobustLoss::Kind::kCauchy);
  EXPECT_GT(plain, 0.5);
  EXPECT_LT(cauchy, 0.1);
}

// Issue 27, item 10: a χ² that is not finite is an error naming the constraint, never a summary
// with "converged".
TEST(CeresOptimizerTest, SolveRefusesAChi2ThatIsNotFinite) {
  CeresOptimizer opt;
  opt.SetPose(SubmapId{0, 0}, Pose2());
  opt.SetPose(SubmapId{0, 1}, Pose2(1, 0, 0));
  Constraint c;
  c.id = core::ConstraintId{7};
  c.from = SubmapId{0, 0};
  c.to = SubmapId{0, 1};
  c.from_to = Pose2(1e300, 0, 0);
  c.information = 1e20 * Eigen::Matrix3d::Identity();
  ASSERT_TRUE(opt.AddConstraint(c).ok());
  for (int iterations : {0, 50}) {
    SolveOptions o;
    o.max_iterations = iterations;
    absl::StatusOr<SolveSummary> s = opt.Solve(o);
    ASSERT_FALSE(s.ok()) << "converged " << s->converged << " final_chi2 " << s->final_chi2;
    EXPECT_EQ(s.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_NE(s.status().message().find("the χ² of constraint 7 (0/0 -> 0/1) is not finite"),
              std::string::npos)
        << s.status();
  }
  // A node whose pose is not finite is named first.
  opt.SetPose(SubmapId{0, 1}, Pose2(std::nan(""), 0, 0));
  EXPECT_NE(opt.Solve().status().message().find("the pose of node 0/1"), std::string::npos);
  // Once the constraint is gone and the pose finite, the solve is fine again.
  ASSERT_TRUE(opt.RemoveConstraint(c.id).ok());
  opt.SetPose(SubmapId{0, 1}, Pose2(1, 0, 0));
  EXPECT_TRUE(opt.Solve().ok());
}

}  // namespace
}  // namespace adit::backend
