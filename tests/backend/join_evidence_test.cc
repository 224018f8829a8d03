// The join's evidence (backend/loop_closure/join_evidence.h): the pairwise-consistency test of
// two inter-robot matches through both chains, the maximum clique, and the structure test.
#include "backend/loop_closure/join_evidence.h"

#include <cmath>
#include <vector>

#include <gtest/gtest.h>

#include "backend/loop_closure/loop_closure_options.h"

namespace adit::backend {
namespace {

constexpr double kDeg = M_PI / 180.0;
using core::Pose2;

// Robot A's and B's frames, B's start at a_from_b_frame; a match between A's submap at a and B's
// at b (both in their own frames) is a⁻¹ · T · b.
const Pose2 kAFromBFrame(30.0, -12.0, 40 * kDeg);

JoinMatch Match(const Pose2& a, const Pose2& b, const Pose2& error = Pose2()) {
  JoinMatch m;
  m.a_from_b = a.between(kAFromBFrame * b) * error;
  m.covariance = Eigen::Vector3d(0.05 * 0.05, 0.05 * 0.05, std::pow(0.5 * kDeg, 2)).asDiagonal();
  m.b_heading_in_a = (kAFromBFrame * b).theta();
  return m;
}

JoinChain Chain(const Pose2& from, const Pose2& to, double path_m) { return {from.between(to), path_m}; }

TEST(JoinEvidenceTest, TrueMatchesAreConsistent) {
  const JoinSearchOptions o;
  const Pose2 a1(0, 0, 0), a2(20, 5, 90 * kDeg), b1(3, 1, 10 * kDeg), b2(-15, 8, -80 * kDeg);
  // Slightly noisy matches (2 cm, 0.3°) and chains: well within the gate.
  const double chi2 = JoinCycleChi2(o, Match(a1, b1, Pose2(0.02, -0.01, 0.3 * kDeg)), Match(a2, b2),
                                    Chain(a1, a2 * Pose2(0.1, 0, 0.5 * kDeg), 25), Chain(b1, b2, 30));
  EXPECT_LT(chi2, o.consistency_chi2);
}

TEST(JoinEvidenceTest, AMatchShiftedAlongTheCorridorOrTurnedIsInconsistent) {
  const JoinSearchOptions o;
  const Pose2 a1(0, 0, 0), a2(20, 0, 0), b1(3, 1, 0), b2(23, 1, 0);
  // The second match 4 m off along the corridor (the aliasing of a corridor's axis).
  EXPECT_GT(JoinCycleChi2(o, Match(a1, b1), Match(a2, b2, Pose2(4, 0, 0)), Chain(a1, a2, 20), Chain(b1, b2, 20)),
            o.consistency_chi2);
  // Or turned by 90° about the submap (an orthogonal building's aliasing).
  EXPECT_GT(JoinCycleChi2(o, Match(a1, b1), Match(a2, b2, Pose2(0, 0, 90 * kDeg)), Chain(a1, a2, 20),
                          Chain(b1, b2, 20)),
            o.consistency_chi2);
  // The chains' covariance grows with the path: the same 4 m after 2 km is within it.
  EXPECT_LT(JoinCycleChi2(o, Match(a1, b1), Match(a2, b2, Pose2(4, 0, 0)), Chain(a1, a2, 1000),
                          Chain(b1, b2, 1000)),
            o.consistency_chi2);
}

// Up to the first-order model (a chain's covariance sits at its end, so a reversed chain's is
// placed differently): within 10 %.
TEST(JoinEvidenceTest, TheCycleHardlyDependsOnTheOrderOfItsMatches) {
  const JoinSearchOptions o;
  const Pose2 a1(0, 0, 0), a2(10, 10, 1.0), b1(2, 2, 0.5), b2(-5, 3, -1.0);
  const JoinMatch m1 = Match(a1, b1, Pose2(0.2, 0.1, 1 * kDeg)), m2 = Match(a2, b2);
  const double forward = JoinCycleChi2(o, m1, m2, Chain(a1, a2, 20), Chain(b1, b2, 20));
  EXPECT_GT(forward, 0.05);
  EXPECT_NEAR(forward, JoinCycleChi2(o, m2, m1, Chain(a2, a1, 20), Chain(b2, b1, 20)), 0.1 * forward);
}

TEST(JoinEvidenceTest, MaximumClique) {
  // 0-1-2 a triangle, 2-3-4-5 a 4-clique, 6 alone.
  std::vector<std::vector<bool>> g(7, std::vector<bool>(7, false));
  const auto edge = [&](int a, int b) { g[size_t(a)][size_t(b)] = g[size_t(b)][size_t(a)] = true; };
  edge(0, 1), edge(1, 2), edge(0, 2);
  for (int a = 2; a <= 5; ++a) {
    for (int b = a + 1; b <= 5; ++b) edge(a, b);
  }
  EXPECT_EQ(MaximumClique(g), (std::vector<int>{2, 3, 4, 5}));
  EXPECT_EQ(MaximumClique({}), std::vector<int>{});
  EXPECT_EQ(MaximumClique({{false}}), std::vector<int>{0});
}

TEST(JoinEvidenceTest, ACorridorAloneLacksStructureTwoAtRightAnglesHaveIt) {
  JoinSearchOptions o;
  JoinMatch corridor;  // well fixed across (y), loose along (x): information ratio 0.0025
  corridor.covariance = Eigen::Vector3d(1.0, 0.05 * 0.05, 0.01).asDiagonal();
  EXPECT_NEAR(JoinStructureRatio({corridor}), 0.0025, 1e-9);
  EXPECT_FALSE(JoinGroupHasStructure(o, {corridor, corridor, corridor}));
  JoinMatch across = corridor;
  across.b_heading_in_a = 90 * kDeg;  // the same corridor turned: fixes x
  EXPECT_TRUE(JoinGroupHasStructure(o, {corridor, across}));
  JoinMatch room;
  room.covariance = Eigen::Vector3d(0.04 * 0.04, 0.05 * 0.05, 0.01).asDiagonal();
  EXPECT_TRUE(JoinGroupHasStructure(o, {corridor, room}));
  EXPECT_FALSE(JoinGroupHasStructure(o, {}));
}

}  // namespace
}  // namespace adit::backend
