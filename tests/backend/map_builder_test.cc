#include "backend/map_builder.h"

#include <cmath>
#include <map>
#include <numbers>
#include <random>

#include <gtest/gtest.h>

#include "backend/graph_optimize.h"
#include "backend/pose_graph.h"
#include "core/covariance.h"

namespace adit::backend {
namespace {

using core::Pose2;
using core::SubmapId;

// Proposes the scripted constraints when the given submap is added.
class ScriptedFinder : public ConstraintFinder {
 public:
  explicit ScriptedFinder(std::map<SubmapId, std::vector<Constraint>>* script) : script_(script) {}
  std::vector<ConstraintProposal> FindConstraints(const SubmapId& new_submap,
                                                  const MapSnapshot& estimate) override {
    EXPECT_TRUE(estimate.submap_poses.count(new_submap));  // predicted pose present
    std::vector<ConstraintProposal> out;
    const auto it = script_->find(new_submap);
    if (it == script_->end()) return out;
    for (const Constraint& c : it->second) out.push_back({c, 0.9, -1.0});
    return out;
  }

 private:
  std::map<SubmapId, std::vector<Constraint>>* script_;
};

// A robot driving `laps` laps of a 10 m × 10 m square, one submap per 2.5 m, with odometry noise.
struct Trajectory {
  std::vector<Pose2> truth;
  std::vector<Pose2> odometry;  // previous_from_this as measured
  Eigen::Matrix3d covariance = core::DiagonalCovariance(0.05, 0.05, 0.02);
};

Trajectory MakeSquare(int laps, uint32_t seed) {
  Trajectory t;
  std::mt19937 rng(seed);
  std::normal_distribution<double> n(0, 1);
  Pose2 x;
  const int per_lap = 16;
  t.truth.push_back(x);
  t.odometry.push_back(Pose2());
  for (int k = 1; k <= laps * per_lap; ++k) {
    const bool corner = k % 4 == 0;
    const Pose2 step(2.5, 0, corner ? std::numbers::pi / 2 : 0);
    x = x * step;
    t.truth.push_back(x);
    // Biased heading noise so the chain drifts visibly.
    t.odometry.push_back(step * Pose2(0.05 * n(rng), 0.05 * n(rng), 0.02 + 0.01 * n(rng)));
  }
  return t;
}

std::shared_ptr<core::Submap> MakeSubmap(int robot, int index, const Trajectory& t) {
  auto s = std::make_shared<core::Submap>();
  s->id = SubmapId{robot, index};
  s->previous_from_this = t.odometry[index];
  s->covariance = t.covariance;
  return s;
}

Constraint TrueLoopClosure(const Trajectory& t, int robot, int from, int to) {
  Constraint c;
  c.from = SubmapId{robot, from};
  c.to = SubmapId{robot, to};
  c.from_to = t.truth[from].between(t.truth[to]);
  c.information = core::InverseSpd(core::DiagonalCovariance(0.02, 0.02, 0.005));
  c.type = ConstraintType::kLoopClosure;
  c.status = ConstraintStatus::kCandidate;
  return c;
}

std::vector<Pose2> ChainedOdometry(const Trajectory& t) {
  std::vector<Pose2> out{t.odometry[0]};
  for (size_t k = 1; k < t.odometry.size(); ++k) out.push_back(out.back() * t.odometry[k]);
  return out;
}

double PositionError(const Pose2& a, const Pose2& b) { return std::hypot(a.x() - b.x(), a.y() - b.y()); }

// The builder's mechanics with scripted single closures: without the data-association search's
// support rule (a lone closure in a loose map would wait for a partner; see
// LoneClosureWaitsForSupportWhenSupportIsRequired) and without the variance factor (the
// server's defaults, spelled out).
MapBuilderOptions Mechanics() {
  MapBuilderOptions o;
  o.association.require_support = false;
  o.association.estimate_scale = false;
  return o;
}

TEST(MapBuilderTest, LoneClosureWaitsForSupportWhenSupportIsRequired) {
  const Trajectory t = MakeSquare(1, 2);
  const int last = static_cast<int>(t.odometry.size()) - 1;
  std::map<SubmapId, std::vector<Constraint>> script;
  script[SubmapId{0, last}] = {TrueLoopClosure(t, 0, 0, last)};
  MapBuilderOptions options;
  options.association.require_support = true;
  MapBuilder builder(options);
  builder.SetConstraintFinder(std::make_unique<ScriptedFinder>(&script));
  for (int k = 0; k <= last; ++k) ASSERT_TRUE(builder.AddSubmap(MakeSubmap(0, k, t)).ok());
  const auto snapshot = builder.snapshot();
  int candidates = 0;
  for (const Constraint& c : snapshot->constraints) {
    if (c.type == ConstraintType::kLoopClosure) candidates += c.status == ConstraintStatus::kCandidate;
  }
  EXPECT_EQ(candidates, 1);
  EXPECT_EQ(snapshot->stats.association.waiting, 1);
  // An operator's full optimisation decides what still waits, with the map as it is.
  ASSERT_TRUE(builder.Optimize().ok());
  EXPECT_EQ(builder.snapshot()->stats.association.waiting, 0);
  EXPECT_EQ(builder.snapshot()->stats.association.accepted, 1);
}

TEST(MapBuilderTest, ChainingWithoutLoopClosuresReproducesOdometryPoses) {
  const Trajectory t = MakeSquare(1, 1);
  MapBuilder builder;
  for (int k = 0; k < static_cast<int>(t.odometry.size()); ++k) {
    ASSERT_TRUE(builder.AddSubmap(MakeSubmap(0, k, t)).ok());
    EXPECT_EQ(builder.snapshot()->stats.last_iterations, 0);  // nothing to optimise
  }
  const std::vector<Pose2> chained = ChainedOdometry(t);
  const auto snap = builder.snapshot();
  ASSERT_EQ(snap->submap_poses.size(), chained.size());
  for (size_t k = 0; k < chained.size(); ++k) {
    const Pose2& p = snap->submap_poses.at(SubmapId{0, static_cast<int64_t>(k)});
    EXPECT_NEAR(PositionError(p, chained[k]), 0, 1e-9) << k;
    EXPECT_NEAR(core::NormalizeAngle(p.theta() - chained[k].theta()), 0, 1e-9) << k;
  }
  EXPECT_EQ(snap->constraints.size(), chained.size() - 1);
  EXPECT_NEAR(snap->stats.final_chi2, 0, 1e-12);
  EXPECT_GT(snap->stats.last_update_s, 0);
  ASSERT_TRUE(builder.Optimize().ok());  // a full solve does not move an exact chain
  EXPECT_NEAR(PositionError(builder.snapshot()->submap_poses.at(SubmapId{0, 16}), chained[16]), 0, 1e-9);
}

TEST(MapBuilderTest, LoopClosurePullsDriftedChainBackAndRemovingItRestoresOdometry) {
  const Trajectory t = MakeSquare(1, 2);
  const int last = static_cast<int>(t.odometry.size()) - 1;  // back at the start
  std::map<SubmapId, std::vector<Constraint>> script;
  script[SubmapId{0, last}] = {TrueLoopClosure(t, 0, 0, last)};
  MapBuilder builder(Mechanics());
  builder.SetConstraintFinder(std::make_unique<ScriptedFinder>(&script));
  const std::vector<Pose2> chained = ChainedOdometry(t);
  for (int k = 0; k <= last; ++k) ASSERT_TRUE(builder.AddSubmap(MakeSubmap(0, k, t)).ok());
  const auto closed = builder.snapshot();
  const double drift = PositionError(chained[last], t.truth[last]);
  const double corrected = PositionError(closed->submap_poses.at(SubmapId{0, last}), t.truth[last]);
  EXPECT_GT(drift, 1.0);
  EXPECT_LT(corrected, 0.1 * drift);
  EXPECT_EQ(closed->stats.association.accepted, 1);
  // The accepted proposal is an active loop closure in the snapshot.
  const Constraint* loop = nullptr;
  for (const Constraint& c : closed->constraints) {
    if (c.type == ConstraintType::kLoopClosure) loop = &c;
  }
  ASSERT_NE(loop, nullptr);
  EXPECT_EQ(loop->status, ConstraintStatus::kActive);

  ASSERT_TRUE(builder.RemoveConstraint(loop->id).ok());
  EXPECT_LT(builder.snapshot()->stats.final_chi2, closed->stats.final_chi2);  // bounded work
  ASSERT_TRUE(builder.Optimize().ok());
  const auto open = builder.snapshot();
  for (int k = 0; k <= last; ++k) {
    const Pose2& p = open->submap_poses.at(SubmapId{0, k});
    EXPECT_NEAR(PositionError(p, chained[k]), 0, 1e-6) << k;
    EXPECT_NEAR(core::NormalizeAngle(p.theta() - chained[k].theta()), 0, 1e-7) << k;
  }
  // The earlier snapshot is immutable: it still holds the loop-closed solution.
  EXPECT_NEAR(PositionError(closed->submap_poses.at(SubmapId{0, last}), t.truth[last]), corrected, 1e-12);
  EXPECT_LT(closed->version, open->version);
  for (const Constraint& c : open->constraints) {
    if (c.id == loop->id) {
      EXPECT_EQ(c.status, ConstraintStatus::kRejected);
    }
  }
}

TEST(MapBuilderTest, WarmStartNeedsFewerIterationsThanCold) {
  const Trajectory t = MakeSquare(3, 3);
  const int n = static_cast<int>(t.odometry.size());
  std::map<SubmapId, std::vector<Constraint>> script;
  for (int k = 16; k < n; ++k) {
    if (k % 2 == 0) script[SubmapId{0, k}] = {TrueLoopClosure(t, 0, k - 16, k)};
  }
  MapBuilder builder(Mechanics());
  builder.SetConstraintFinder(std::make_unique<ScriptedFinder>(&script));
  for (int k = 0; k < n; ++k) ASSERT_TRUE(builder.AddSubmap(MakeSubmap(0, k, t)).ok());
  const auto snap = builder.snapshot();
  const int warm = snap->stats.last_iterations;
  EXPECT_GT(warm, 0);

  // Cold: the same graph solved from the odometry chain.
  PoseGraph graph;
  for (const auto& [id, pose] : snap->submap_poses) graph.nodes[id] = PoseGraphNode{};
  graph.constraints = snap->constraints;
  GraphOptimizeOptions options;
  options.init = InitMethod::kOdometry;
  absl::StatusOr<GraphOptimizeResult> cold = OptimizeGraph(graph, options);
  ASSERT_TRUE(cold.ok()) << cold.status();
  EXPECT_LT(warm, cold->iterations);
  // Both reach the same optimum (the warm one within its bounded work).
  EXPECT_NEAR(snap->stats.final_chi2, cold->final_chi2, 1e-3 * (1 + cold->final_chi2));
}

TEST(MapBuilderTest, EachRobotIsItsOwnComponentUntilAnInterRobotConstraintJoinsThem) {
  const Trajectory a = MakeSquare(1, 4);
  Trajectory b = MakeSquare(1, 5);
  b.odometry[0] = Pose2(100, 50, 1.0);  // robot 1 starts in its own odometry frame
  MapBuilder builder;
  for (int k = 0; k < 6; ++k) {
    ASSERT_TRUE(builder.AddSubmap(MakeSubmap(0, k, a)).ok());
    ASSERT_TRUE(builder.AddSubmap(MakeSubmap(1, k, b)).ok());
  }
  EXPECT_NEAR(PositionError(builder.snapshot()->submap_poses.at(SubmapId{1, 0}), Pose2(100, 50, 1.0)), 0, 1e-12);
  // Robot 1's first submap is 1 m to the left of robot 0's first submap.
  Constraint join;
  join.from = SubmapId{0, 0};
  join.to = SubmapId{1, 0};
  join.from_to = Pose2(0, 1, 0);
  join.type = ConstraintType::kInterRobot;
  absl::StatusOr<core::ConstraintId> id = builder.AddConstraint(join);
  ASSERT_TRUE(id.ok()) << id.status();
  ASSERT_TRUE(builder.Optimize().ok());
  const auto snap = builder.snapshot();
  const Pose2 r0 = snap->submap_poses.at(SubmapId{0, 0});
  const Pose2 r1 = snap->submap_poses.at(SubmapId{1, 0});
  EXPECT_NEAR(PositionError(r0, Pose2()), 0, 1e-9);  // gauge: robot 0's first submap
  EXPECT_NEAR(PositionError(r0.between(r1), Pose2(0, 1, 0)), 0, 1e-6);
  EXPECT_NEAR(core::NormalizeAngle(r1.theta() - r0.theta()), 0, 1e-6);
}

TEST(MapBuilderTest, RejectsOutOfOrderDuplicateAndBadSubmaps) {
  const Trajectory t = MakeSquare(1, 6);
  MapBuilder builder;
  EXPECT_EQ(builder.AddSubmap(MakeSubmap(0, 1, t)).code(), absl::StatusCode::kFailedPrecondition);
  ASSERT_TRUE(builder.AddSubmap(MakeSubmap(0, 0, t)).ok());
  EXPECT_EQ(builder.AddSubmap(MakeSubmap(0, 0, t)).code(), absl::StatusCode::kAlreadyExists);
  auto bad = MakeSubmap(0, 1, t);
  bad->covariance = -Eigen::Matrix3d::Identity();
  EXPECT_EQ(builder.AddSubmap(bad).code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(builder.snapshot()->submaps.size(), 1u);
  EXPECT_TRUE(builder.AddSubmap(MakeSubmap(0, 1, t)).ok());
  EXPECT_EQ(builder.RemoveConstraint(core::ConstraintId{12345}).code(), absl::StatusCode::kNotFound);
}

TEST(MapBuilderTest, RestoreRebuildsTheDecisionsWithoutSearching) {
  const Trajectory t = MakeSquare(2, 7);
  const int n = static_cast<int>(t.odometry.size());
  std::map<SubmapId, std::vector<Constraint>> script;
  const int lap = n / 2;
  for (int k = lap; k < n; k += 3) script[SubmapId{0, k}] = {TrueLoopClosure(t, 0, k - lap, k)};
  // A false closure: "the same place" between two far-apart submaps.
  Constraint wrong = TrueLoopClosure(t, 0, lap / 2, n - 2);
  wrong.from_to = Pose2(0.1, 0, 0.05);
  script[SubmapId{0, n - 2}].push_back(wrong);
  MapBuilder builder(Mechanics());
  builder.SetConstraintFinder(std::make_unique<ScriptedFinder>(&script));
  std::vector<std::shared_ptr<const core::Submap>> submaps;
  for (int k = 0; k < n; ++k) {
    submaps.push_back(MakeSubmap(0, k, t));
    ASSERT_TRUE(builder.AddSubmap(submaps.back()).ok());
  }
  ASSERT_TRUE(builder.Optimize().ok());
  const auto original = builder.snapshot();
  int active = 0, rejected = 0;
  for (const Constraint& c : original->constraints) {
    if (c.type != ConstraintType::kLoopClosure) continue;
    EXPECT_GE(c.level, 0);
    (c.status == ConstraintStatus::kActive ? active : rejected) += 1;
  }
  EXPECT_GT(active, 3);
  EXPECT_EQ(rejected, 1);  // the false closure

  MapBuilder restored(Mechanics());  // no finder at all: nothing can be searched again
  ASSERT_TRUE(restored.Restore(submaps, original->constraints).ok());
  const auto again = restored.snapshot();
  EXPECT_EQ(again->stats.association.solves, 0);
  EXPECT_EQ(again->stats.association.accepted, active);
  EXPECT_EQ(again->stats.association.rejected, rejected);
  ASSERT_EQ(again->constraints.size(), original->constraints.size());
  for (size_t k = 0; k < again->constraints.size(); ++k) {
    EXPECT_EQ(again->constraints[k].id, original->constraints[k].id);
    EXPECT_EQ(again->constraints[k].status, original->constraints[k].status);
    EXPECT_EQ(again->constraints[k].level, original->constraints[k].level);
    EXPECT_DOUBLE_EQ(again->constraints[k].accept_cost, original->constraints[k].accept_cost);
  }
  for (const auto& [id, pose] : original->submap_poses) {
    EXPECT_LT(PositionError(again->submap_poses.at(id), pose), 1e-4) << id.ToString();
  }
  EXPECT_NEAR(again->stats.final_chi2, original->stats.final_chi2, 1e-6 * (1 + original->stats.final_chi2));
  // Restore is for an empty builder only; a stored constraint naming a missing submap is refused.
  EXPECT_EQ(restored.Restore(submaps, {}).code(), absl::StatusCode::kFailedPrecondition);
  MapBuilder partial(Mechanics());
  std::vector<std::shared_ptr<const core::Submap>> half(submaps.begin(), submaps.begin() + lap);
  EXPECT_EQ(partial.Restore(half, original->constraints).code(), absl::StatusCode::kInvalidArgument);
  // Nothing of a refused restore is applied: the submaps can still be added one by one.
  EXPECT_TRUE(partial.snapshot()->submaps.empty());
  EXPECT_TRUE(partial.AddSubmap(submaps[0]).ok());
}


// Deferred solves (the graph worker behind several robots): updates added with defer_solve run
// no bounded solve; the next update that does not defer settles what they owe, and the graph
// ends at the optimum of the per-submap path.
TEST(MapBuilderTest, DeferredSolveIsSettledByTheNextUpdate) {
  const Trajectory t = MakeSquare(2, 5);
  const int per_lap = 16;
  std::map<SubmapId, std::vector<Constraint>> script;
  script[SubmapId{0, per_lap}] = {TrueLoopClosure(t, 0, 0, per_lap)};
  // Then one per submap, each well predicted by the closed map (accepted by the search's bound,
  // which leaves the solve to the update).
  for (int k = per_lap + 1; k <= per_lap + 6; ++k) script[SubmapId{0, k}] = {TrueLoopClosure(t, 0, k - per_lap, k)};
  const int last = static_cast<int>(t.odometry.size()) - 1;

  MapBuilder plain(Mechanics());
  plain.SetConstraintFinder(std::make_unique<ScriptedFinder>(&script));
  MapBuilder deferring(Mechanics());
  deferring.SetConstraintFinder(std::make_unique<ScriptedFinder>(&script));
  int plain_solves_where_deferred = 0;
  for (int k = 0; k <= last; ++k) {
    ASSERT_TRUE(plain.AddSubmap(MakeSubmap(0, k, t)).ok());
    // Defer every update of the second lap up to submap per_lap + 6.
    const bool defer = k >= per_lap && k <= per_lap + 6;
    if (defer && plain.snapshot()->stats.last_optimize_s > 0) ++plain_solves_where_deferred;
    ASSERT_TRUE(deferring.AddSubmap(MakeSubmap(0, k, t), defer).ok());
    // A deferred update runs no bounded solve of its own (the search's evaluations may solve).
    if (defer) {
      EXPECT_EQ(deferring.snapshot()->stats.last_optimize_s, 0) << k;
    }
  }
  EXPECT_GE(plain_solves_where_deferred, 5);  // there were solves to defer
  ASSERT_TRUE(plain.Optimize().ok());
  ASSERT_TRUE(deferring.Optimize().ok());
  const auto a = plain.snapshot();
  const auto b = deferring.snapshot();
  EXPECT_EQ(b->stats.association.accepted, 7);
  EXPECT_EQ(a->stats.association.accepted, 7);
  for (int k = 0; k <= last; ++k) {
    EXPECT_NEAR(PositionError(a->submap_poses.at(SubmapId{0, k}), b->submap_poses.at(SubmapId{0, k})), 0, 1e-4)
        << k;
  }
}

// After an update's bounded solve the search knows the estimate is settled: the updates after
// it that bring no constraint (a new node at the end of the chain) solve nothing. (Before, the
// search kept counting the estimate as unsettled after a closure its bound had accepted, and
// every later update solved the whole graph again.)
TEST(MapBuilderTest, UpdatesWithoutNewConstraintsAfterASolveDoNotSolveAgain) {
  const Trajectory t = MakeSquare(2, 5);
  const int per_lap = 16;
  std::map<SubmapId, std::vector<Constraint>> script;
  script[SubmapId{0, per_lap}] = {TrueLoopClosure(t, 0, 0, per_lap)};
  for (int k = per_lap + 1; k <= per_lap + 3; ++k) script[SubmapId{0, k}] = {TrueLoopClosure(t, 0, k - per_lap, k)};
  const int last = static_cast<int>(t.odometry.size()) - 1;
  ASSERT_GT(last, per_lap + 6);
  MapBuilder builder(Mechanics());
  builder.SetConstraintFinder(std::make_unique<ScriptedFinder>(&script));
  for (int k = 0; k <= last; ++k) {
    ASSERT_TRUE(builder.AddSubmap(MakeSubmap(0, k, t)).ok());
    if (k > per_lap + 4) {
      EXPECT_EQ(builder.snapshot()->stats.last_optimize_s, 0) << k;
      EXPECT_EQ(builder.snapshot()->stats.last_iterations, 0) << k;
    }
  }
  EXPECT_GE(builder.snapshot()->stats.association.accepted_by_upper_bound, 1);
  EXPECT_EQ(builder.snapshot()->stats.association.accepted, 4);
}

}  // namespace
}  // namespace adit::backend
