// Joins stay revisable (backend/data_association/joins.h; issue 28 item 2): a join accepted on
// corroborated evidence is revised when later evidence contradicts it. Robot 0 drives a straight
// 30 m corridor, robot 1 a stretch of it; a corridor aliases along its axis, so three mutually
// consistent matches can place robot 1 five metres from where it is.
#include <cmath>
#include <cstdint>
#include <memory>
#include <utility>
#include <vector>

#include <gtest/gtest.h>

#include "backend/ceres_optimizer.h"
#include "backend/data_association/data_association.h"
#include "backend/loop_closure/join_evidence.h"
#include "backend/map_builder.h"

namespace adit::backend {
namespace {

using core::Pose2;
using core::SubmapId;

Constraint Edge(int64_t id, SubmapId from, SubmapId to, const Pose2& from_to,
                const Eigen::Matrix3d& information, ConstraintType type) {
  Constraint c;
  c.id = core::ConstraintId{id};
  c.from = from;
  c.to = to;
  c.from_to = from_to;
  c.information = information;
  c.type = type;
  c.status = ConstraintStatus::kCandidate;
  return c;
}

Eigen::Matrix3d Tight() { return Eigen::Vector3d(2500, 2500, 10000).asDiagonal(); }  // 2 cm, 0.01 rad

class JoinRevisionTest : public ::testing::Test {
 protected:
  // Robot 0: 30 nodes along x, 1 m apart. Robot 1 (truth: robot 0's node 5 + k) with
  // `robot1_steps` as its odometry (its own frame), information `robot1_info`.
  // `loose_step` > 0: robot 1's odometry step into that node has `loose_info` instead.
  void Build(const std::vector<Pose2>& robot1_steps, const Eigen::Matrix3d& robot1_info,
             const Eigen::Matrix3d& robot0_info = Tight(), int loose_step = 0,
             const Eigen::Matrix3d& loose_info = Tight()) {
    search_ = std::make_unique<DataAssociation>(&optimizer_, options_);
    for (int k = 0; k < 30; ++k) AddNode(0, k, Pose2(k, 0, 0), Pose2(1, 0, 0), robot0_info);
    Pose2 p;
    for (size_t k = 0; k < robot1_steps.size() + 1; ++k) {
      AddNode(1, int(k), p, k > 0 ? robot1_steps[k - 1] : Pose2(),
              int(k) == loose_step ? loose_info : robot1_info);
      if (k < robot1_steps.size()) p = p * robot1_steps[k];
    }
  }
  void AddNode(int robot, int k, const Pose2& pose, const Pose2& step, const Eigen::Matrix3d& info) {
    const SubmapId id{robot, k};
    if (k == 0) {
      search_->AddNode(id, pose);
      return;
    }
    ASSERT_TRUE(search_
                    ->AddNode(id, pose,
                             Edge(next_id_++, SubmapId{robot, k - 1}, id, step, info,
                                  ConstraintType::kSequential))
                    .ok());
  }
  // Robot 0's node i sees robot 1's node j at `from_to` (each its own level).
  int64_t Propose(SubmapId from, SubmapId to, const Pose2& from_to) {
    Hypothesis h;
    h.constraint = Edge(next_id_, from, to, from_to, Tight(),
                        from.robot == to.robot ? ConstraintType::kLoopClosure
                                               : ConstraintType::kInterRobot);
    EXPECT_TRUE(search_->Decide({{h}}).ok());
    return next_id_++;
  }
  // The join: robot 1's node k seen at robot 0's node `offset` + k, for each k.
  std::vector<int64_t> Join(int offset, const std::vector<int>& ks) {
    std::vector<int64_t> ids;
    for (int k : ks) ids.push_back(Propose(SubmapId{0, offset + k}, SubmapId{1, k}, Pose2()));
    return ids;
  }
  ConstraintStatus StatusOf(int64_t id) const {
    return search_->hypotheses().at(core::ConstraintId{id}).constraint.status;
  }
  Pose2 PoseOf(int robot, int k) const { return *optimizer_.Pose(SubmapId{robot, k}); }

  CeresOptimizer optimizer_;
  DataAssociationOptions options_ = ServerAssociationDefaults();
  std::unique_ptr<DataAssociation> search_;
  int64_t next_id_ = 0;
};

// Later inter-robot evidence at the right place (5 m from the join) is rejected in the joined
// map, one match at a time; together it is an alternative join, and the search re-joins there.
TEST_F(JoinRevisionTest, ConsistentMatchesElsewhereReJoinAtTheRightPlace) {
  Build(std::vector<Pose2>(19, Pose2(1, 0, 0)), Tight());
  const std::vector<int64_t> wrong = Join(10, {2, 7, 12});  // robot 1 at robot 0's 10 + k
  ASSERT_EQ(search_->stats().joins, 1);
  for (int64_t id : wrong) ASSERT_EQ(StatusOf(id), ConstraintStatus::kActive);
  EXPECT_NEAR(PoseOf(1, 0).x(), 10, 1e-6);

  std::vector<int64_t> right;
  for (int k : {0, 4, 8, 12, 16}) {
    right.push_back(Propose(SubmapId{0, 5 + k}, SubmapId{1, k}, Pose2()));
  }
  ASSERT_TRUE(search_->Settle(20).ok());
  for (int64_t id : wrong) EXPECT_EQ(StatusOf(id), ConstraintStatus::kRejected) << id;
  for (int64_t id : right) EXPECT_EQ(StatusOf(id), ConstraintStatus::kActive) << id;
  EXPECT_EQ(search_->stats().joins_revised, 1);
  EXPECT_EQ(search_->stats().rejoins, 1);
  for (int k = 0; k < 20; ++k) {
    EXPECT_NEAR(PoseOf(1, k).x(), 5 + k, 1e-3) << k;
    EXPECT_NEAR(PoseOf(1, k).y(), 0, 1e-3) << k;
  }
}

// As many consistent matches elsewhere as the join has: one piece of evidence against another,
// the join stays.
TEST_F(JoinRevisionTest, AnAlternativeNoLargerThanTheJoinDoesNotDisplaceIt) {
  Build(std::vector<Pose2>(19, Pose2(1, 0, 0)), Tight());
  const std::vector<int64_t> join = Join(10, {2, 7, 12});
  for (int k : {0, 6, 12}) Propose(SubmapId{0, 5 + k}, SubmapId{1, k}, Pose2());
  for (int64_t id : join) EXPECT_EQ(StatusOf(id), ConstraintStatus::kActive) << id;
  EXPECT_EQ(search_->stats().joins_revised, 0);
  EXPECT_NEAR(PoseOf(1, 0).x(), 10, 1e-3);
}

// Robot 0's corridor is stiff; robot 1's odometry slipped between its nodes 7 and 8 (that step
// 0.3 m, 0.05 rad uncertain) and missed a side-step of `side_m` there. The join pins robot 1
// straight onto the corridor at its nodes 2, 7 and 12. Its own loop closures (node a + 6 seen
// from node a, side_m to the side, across the slip) contradict the join: at 0.55 m they are
// accepted and bend the map away from it (several members past the gate), at 0.9 m the exact
// test and the bounds reject them (conflicts naming the join). Either way the join is judged as
// a whole, revised, and the components split: robot 1 keeps its own frame with the side-step.
class IntraRobotContradiction : public JoinRevisionTest,
                                public ::testing::WithParamInterface<double> {
 protected:
  // The join, then the closures; their ids.
  std::pair<std::vector<int64_t>, std::vector<int64_t>> Run(const DataAssociationOptions& o) {
    options_ = o;
    const Eigen::Matrix3d stiff = Eigen::Vector3d(40000, 40000, 4e6).asDiagonal();
    const Eigen::Matrix3d slip = Eigen::Vector3d(11, 11, 400).asDiagonal();
    Build(std::vector<Pose2>(19, Pose2(1, 0, 0)), Tight(), stiff, /*loose_step=*/8, slip);
    const std::vector<int64_t> join = Join(10, {2, 7, 12});
    EXPECT_EQ(search_->stats().joins, 1);
    std::vector<int64_t> closures;
    for (int a = 3; a < 7; ++a) {
      closures.push_back(Propose(SubmapId{1, a}, SubmapId{1, a + 6}, Pose2(6, GetParam(), 0)));
    }
    EXPECT_TRUE(search_->Settle(20).ok());
    return {join, closures};
  }
};

TEST_P(IntraRobotContradiction, SplitsTheJoin) {
  const auto [join, closures] = Run(ServerAssociationDefaults());
  for (int64_t id : join) EXPECT_EQ(StatusOf(id), ConstraintStatus::kRejected) << id;
  for (int64_t id : closures) EXPECT_EQ(StatusOf(id), ConstraintStatus::kActive) << id;
  EXPECT_EQ(search_->stats().joins_revised, 1);
  EXPECT_EQ(search_->stats().rejoins, 0);
  for (int a = 3; a < 7; ++a) {
    const Pose2 rel = PoseOf(1, a).between(PoseOf(1, a + 6));
    EXPECT_NEAR(rel.x(), 6, 0.05) << a;
    EXPECT_NEAR(rel.y(), GetParam(), 0.05) << a;
  }
}

// The behaviour before joins were revisable (what SplitsTheJoin fails on without it): the join
// stays.
TEST_P(IntraRobotContradiction, WithoutRevisionTheJoinStays) {
  DataAssociationOptions o = ServerAssociationDefaults();
  o.revise_joins = false;
  const auto [join, closures] = Run(o);
  for (int64_t id : join) EXPECT_EQ(StatusOf(id), ConstraintStatus::kActive) << id;
  EXPECT_EQ(search_->stats().joins_revised, 0);
}

INSTANTIATE_TEST_SUITE_P(SideStep, IntraRobotContradiction, ::testing::Values(0.55, 0.9));

// The display of each join (SummarizeJoins) reads the decisions back from the constraints, so a
// restored map shows the same: robot 1 joined on three matches 5 m apart along both
// trajectories; robot 2's join revised (its matches rejected, its own component).
TEST(JoinSummaryTest, RestoredDecisionsShowEachJoinsStateAndSupport) {
  std::vector<std::shared_ptr<const core::Submap>> submaps;
  for (int r = 0; r < 3; ++r) {
    for (int k = 0; k < 20; ++k) {
      auto submap = std::make_shared<core::Submap>();
      submap->id = SubmapId{r, k};
      submap->previous_from_this = k == 0 ? Pose2() : Pose2(1, 0, 0);
      submap->covariance = Eigen::Vector3d(1e-4, 1e-4, 1e-4).asDiagonal();
      submaps.push_back(submap);
    }
  }
  std::vector<Constraint> constraints;
  int64_t level = 0;
  const auto add = [&](int robot, int k, ConstraintStatus status) {
    Constraint c = Edge(1000 + level, SubmapId{0, 5 + k}, SubmapId{robot, k}, Pose2(), Tight(),
                        ConstraintType::kInterRobot);
    c.status = status;
    c.level = level++;
    constraints.push_back(c);
  };
  for (int k : {2, 7, 12}) add(1, k, ConstraintStatus::kActive);
  for (int k : {3, 9}) add(2, k, ConstraintStatus::kRejected);
  MapBuilderOptions options;
  options.search_loop_closures = false;
  MapBuilder builder(options);
  ASSERT_TRUE(builder.Restore(submaps, constraints).ok());
  const std::shared_ptr<const MapSnapshot> snapshot = builder.snapshot();
  const std::vector<JoinSummary> joins = SummarizeJoins(*snapshot);
  ASSERT_EQ(joins.size(), 2u);
  EXPECT_EQ(joins[0].robot_a, 0);
  EXPECT_EQ(joins[0].robot_b, 1);
  EXPECT_EQ(joins[0].state, JoinState::kAccepted);
  EXPECT_EQ(joins[0].component_b, 0);
  EXPECT_EQ(joins[0].matches, 3);
  EXPECT_NEAR(joins[0].spread_a_m, 10, 1e-6);
  EXPECT_NEAR(joins[0].spread_b_m, 10, 1e-6);
  EXPECT_NEAR(joins[0].structure_ratio, 1, 1e-9);  // isotropic information
  EXPECT_EQ(joins[1].robot_b, 2);
  EXPECT_EQ(joins[1].state, JoinState::kRevised);
  EXPECT_EQ(joins[1].component_b, 2);
  EXPECT_EQ(joins[1].matches, 2);
  EXPECT_NEAR(joins[1].spread_b_m, 6, 1e-6);
  EXPECT_STREQ(ToString(joins[1].state), "revised");
}

}  // namespace
}  // namespace adit::backend
