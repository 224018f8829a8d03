// Joining robots with unrelated frames (backend/data_association/: DecideJoin / ActivateJoining,
// backend/types/map_snapshot.h robot_component): two robots drive the same square, each in its own
// odometry frame; inter-robot hypotheses between them are decided only in consistent pairs, and a
// join moves the second robot's component rigidly into the first's frame.
#include <cmath>
#include <cstdint>
#include <vector>

#include <gtest/gtest.h>

#include "backend/ceres_optimizer.h"
#include "backend/data_association/data_association.h"
#include "backend/map_builder.h"

namespace adit::backend {
namespace {

using core::Pose2;
using core::SubmapId;

// Ground truth: a 4 m square walked in 1 m steps (16 nodes), heading along the side.
std::vector<Pose2> Square() {
  std::vector<Pose2> out;
  Pose2 p;
  for (int k = 0; k < 16; ++k) {
    out.push_back(p);
    const bool corner = k % 4 == 3;
    p = p * Pose2(1.0, 0.0, corner ? M_PI / 2 : 0.0);
  }
  return out;
}

Eigen::Matrix3d Info() { return Eigen::Vector3d(2500, 2500, 10000).asDiagonal(); }  // 2 cm, 0.01 rad

Constraint Edge(int64_t id, SubmapId from, SubmapId to, const Pose2& from_to, ConstraintType type) {
  Constraint c;
  c.id = core::ConstraintId{id};
  c.from = from;
  c.to = to;
  c.from_to = from_to;
  c.information = Info();
  c.type = type;
  c.status = ConstraintStatus::kCandidate;
  return c;
}

// Robot 0 walks the square from node 0; robot 1 from node 6 (its truth = truth[6 + k]), each
// chain in its own frame (robot 1's first node at the origin).
class JoinTest : public ::testing::Test {
 protected:
  void SetUp() override {
    truth_ = Square();
    for (int r = 0; r < 2; ++r) {
      const int offset = r == 0 ? 0 : 6;
      const Pose2 frame = truth_[offset].inverse();  // own frame: first node at the origin
      for (int k = 0; k < 10; ++k) {
        const SubmapId id{r, k};
        search_.AddNode(id, frame * truth_[offset + k]);
        if (k > 0) {
          ASSERT_TRUE(search_
                          .AddFixedConstraint(Edge(next_id_++, SubmapId{r, k - 1}, id,
                                                   truth_[offset + k - 1].between(truth_[offset + k]),
                                                   ConstraintType::kSequential))
                          .ok());
        }
      }
    }
  }
  // Hypothesis: robot 0's node i sees robot 1's node j (truth j ↔ 6 + j), displaced by `error`.
  std::vector<Hypothesis> Proposal(int i, int j, const Pose2& error = Pose2()) {
    Hypothesis h;
    h.constraint = Edge(next_id_++, SubmapId{0, i}, SubmapId{1, j},
                        truth_[i].between(truth_[6 + j]) * error, ConstraintType::kInterRobot);
    return {h};
  }
  // The other orientation: robot 1's node j sees robot 0's node i (as the join search of robot
  // 0's new submaps proposes).
  std::vector<Hypothesis> ReverseProposal(int j, int i, const Pose2& error = Pose2()) {
    Hypothesis h;
    h.constraint = Edge(next_id_++, SubmapId{1, j}, SubmapId{0, i},
                        truth_[6 + j].between(truth_[i]) * error, ConstraintType::kInterRobot);
    return {h};
  }
  ConstraintStatus StatusOf(int64_t id) const {
    return search_.hypotheses().at(core::ConstraintId{id}).constraint.status;
  }
  // Robot 1's poses in robot 0's frame equal the truth.
  void ExpectJoined() const {
    for (int k = 0; k < 10; ++k) {
      const Pose2 p = *optimizer_.Pose(SubmapId{1, k});
      EXPECT_NEAR(p.x(), truth_[6 + k].x(), 1e-6) << k;
      EXPECT_NEAR(p.y(), truth_[6 + k].y(), 1e-6) << k;
      EXPECT_NEAR(std::remainder(p.theta() - truth_[6 + k].theta(), 2 * M_PI), 0, 1e-6) << k;
    }
  }

  std::vector<Pose2> truth_;
  CeresOptimizer optimizer_;
  DataAssociation search_{&optimizer_, ServerAssociationDefaults()};
  int64_t next_id_ = 0;
};

TEST_F(JoinTest, OneMatchAloneWaitsAndAConsistentPartnerJoins) {
  const int64_t first = next_id_;
  ASSERT_TRUE(search_.Decide({Proposal(8, 2)}).ok());
  EXPECT_EQ(StatusOf(first), ConstraintStatus::kCandidate);  // never joined on one match
  EXPECT_EQ(search_.stats().joins, 0);
  // The end of a batch does not force a join either.
  ASSERT_TRUE(search_.DecideWaiting().ok());
  EXPECT_EQ(StatusOf(first), ConstraintStatus::kCandidate);

  const int64_t second = next_id_;
  ASSERT_TRUE(search_.Decide({Proposal(9, 3)}).ok());
  EXPECT_EQ(StatusOf(second), ConstraintStatus::kActive);
  EXPECT_EQ(StatusOf(first), ConstraintStatus::kActive);  // decided by the ordinary test
  EXPECT_EQ(search_.stats().joins, 1);
  ASSERT_TRUE(search_.Settle(20).ok());
  ExpectJoined();
}

TEST_F(JoinTest, InconsistentPairDoesNotJoin) {
  const int64_t first = next_id_;
  ASSERT_TRUE(search_.Decide({Proposal(8, 2)}).ok());
  const int64_t second = next_id_;
  // The second match puts robot 1 two metres and 20° elsewhere: an aliased place.
  ASSERT_TRUE(search_.Decide({Proposal(9, 3, Pose2(2.0, 0.5, 0.35))}).ok());
  EXPECT_EQ(StatusOf(first), ConstraintStatus::kCandidate);
  EXPECT_EQ(StatusOf(second), ConstraintStatus::kCandidate);
  EXPECT_EQ(search_.stats().joins, 0);
  EXPECT_EQ(search_.stats().accepted, 0);
}

TEST_F(JoinTest, APartnerInTheOtherOrientationJoins) {
  const int64_t first = next_id_;
  ASSERT_TRUE(search_.Decide({Proposal(8, 2)}).ok());
  EXPECT_EQ(StatusOf(first), ConstraintStatus::kCandidate);
  const int64_t second = next_id_;
  ASSERT_TRUE(search_.Decide({ReverseProposal(3, 9)}).ok());
  EXPECT_EQ(search_.stats().joins, 1);
  EXPECT_EQ(StatusOf(second), ConstraintStatus::kActive);
  EXPECT_EQ(StatusOf(first), ConstraintStatus::kActive);
  ASSERT_TRUE(search_.Settle(20).ok());
  ExpectJoined();
}

TEST_F(JoinTest, AnInconsistentPartnerInTheOtherOrientationDoesNotJoin) {
  ASSERT_TRUE(search_.Decide({Proposal(8, 2)}).ok());
  ASSERT_TRUE(search_.Decide({ReverseProposal(3, 9, Pose2(2.0, 0.5, 0.35))}).ok());
  EXPECT_EQ(search_.stats().joins, 0);
  EXPECT_EQ(search_.stats().accepted, 0);
}

TEST_F(JoinTest, AfterTheJoinAWrongInterRobotClosureIsRejected) {
  ASSERT_TRUE(search_.Decide({Proposal(8, 2)}).ok());
  ASSERT_TRUE(search_.Decide({Proposal(9, 3)}).ok());
  ASSERT_EQ(search_.stats().joins, 1);
  const int64_t wrong = next_id_;
  ASSERT_TRUE(search_.Decide({Proposal(5, 0, Pose2(1.5, -1.0, 0.4))}).ok());
  EXPECT_EQ(StatusOf(wrong), ConstraintStatus::kRejected);  // now the map can check it
  ExpectJoined();
}

// The map builder publishes components; an operator's inter-robot constraint joins them (robot
// 1 moved into robot 0's frame) and removing it splits them again.
TEST(MapBuilderComponents, JoinAndSplit) {
  MapBuilderOptions options;
  options.search_loop_closures = false;
  MapBuilder builder(options);
  const std::vector<Pose2> truth = Square();
  for (int r = 0; r < 2; ++r) {
    const int offset = r == 0 ? 0 : 6;
    for (int k = 0; k < 6; ++k) {
      auto submap = std::make_shared<core::Submap>();
      submap->id = SubmapId{r, k};
      submap->previous_from_this =
          k == 0 ? Pose2() : truth[offset + k - 1].between(truth[offset + k]);
      submap->covariance = Eigen::Vector3d(0.01, 0.01, 0.0025).asDiagonal();
      ASSERT_TRUE(builder.AddSubmap(submap).ok());
    }
  }
  EXPECT_EQ(builder.snapshot()->robot_component.at(0), 0);
  EXPECT_EQ(builder.snapshot()->robot_component.at(1), 1);
  EXPECT_FALSE(builder.snapshot()->SameFrame(0, 1));
  Constraint c = Edge(-1, SubmapId{0, 5}, SubmapId{1, 0}, truth[5].between(truth[6]),
                      ConstraintType::kInterRobot);
  c.status = ConstraintStatus::kActive;
  absl::StatusOr<core::ConstraintId> id = builder.AddConstraint(c);
  ASSERT_TRUE(id.ok()) << id.status();
  std::shared_ptr<const MapSnapshot> joined = builder.snapshot();
  EXPECT_EQ(joined->robot_component.at(1), 0);
  EXPECT_TRUE(joined->SameFrame(0, 1));
  for (int k = 0; k < 6; ++k) {
    const Pose2& p = joined->submap_poses.at(SubmapId{1, k});
    EXPECT_NEAR(p.x(), truth[6 + k].x(), 1e-6);
    EXPECT_NEAR(p.y(), truth[6 + k].y(), 1e-6);
  }
  ASSERT_TRUE(builder.RemoveConstraint(*id).ok());
  EXPECT_EQ(builder.snapshot()->robot_component.at(1), 1);
}

}  // namespace
}  // namespace adit::backend
