// LoopClosureFinder on a simulated loop: the front-end's submaps of 1.3 laps around the loop
// world with drifting odometry, chained by their relative poses (so the loop is open by the
// drift); the finder must propose the planted closure between the end and the start with the
// true relative pose, always match the preceding submaps, and reject a wrong pairing.
// The global search: the submap descriptor recovers a known rotation and tells places apart; a
// revisit whose estimate is off by metres and tens of degrees is found only with the global
// search on; a second robot in an unrelated frame gets inter-robot proposals with the true
// relative pose.
// Parallel matching: any number of matcher threads gives bit-identical proposals, in the same
// order, and identical counters, over local, global, support and join searches, with a roomy and
// a tiny grid cache.
#include <cmath>
#include <memory>
#include <string>
#include <utility>
#include <set>
#include <vector>

#include <gtest/gtest.h>

#include "backend/loop_closure/loop_closure_finder.h"
#include "backend/loop_closure/submap_descriptor.h"
#include "backend/types/map_snapshot.h"
#include "core/covariance.h"
#include "frontend/local_slam.h"
#include "sim/laser_model.h"
#include "sim/loop_world_path.h"
#include "sim/odometry_model.h"
#include "sim/world.h"

namespace adit::backend {
namespace {

constexpr double kDeg = M_PI / 180.0;

struct Simulated {
  std::vector<std::shared_ptr<const core::Submap>> submaps;
  std::vector<core::Pose2> truth;  // per scan
  std::vector<double> times;
};

// The front-end's submaps of a robot driving `legs` corridor legs counter-clockwise around the
// loop world from corner `start_corner`, with drifting odometry.
Simulated Simulate(int32_t robot, int start_corner, int legs, uint64_t seed) {
  Simulated out;
  sim::LoopWorldPathOptions po;
  po.start_corner = start_corner;
  po.legs = legs;
  const std::vector<core::Pose2> path = sim::LoopWorldPath(po);
  const sim::World world = sim::MakeLoopWorld();
  sim::LaserModelOptions lo;
  lo.max_range_m = 20;
  lo.seed = seed;
  sim::LaserModel laser(lo);
  sim::AxisDriftOptions od;
  od.scale_x = 1.02;
  od.sigma_x_m = 0.005;
  od.scale_theta = 1.03;
  od.sigma_theta_rad = 0.003;
  od.bias_theta_rad = 0.003;
  od.seed = seed + 1;
  sim::AxisDriftOdometry drift(od);
  core::Pose2 odom = path.front();
  frontend::FrontendOptions fo;
  auto slam = frontend::LocalSlam::Create(fo, robot, [&out](std::shared_ptr<const core::Submap> s) {
    out.submaps.push_back(std::move(s));
  });
  for (size_t i = 0; i < path.size(); ++i) {
    if (i > 0) {
      odom = odom * drift.NoisyIncrement(path[i - 1].between(path[i]));
    }
    const double t = 10.0 + 0.2 * double(i);
    (void)(*slam)->AddScan(laser.Scan(world, path[i], odom, t));
    out.truth.push_back(path[i]);
    out.times.push_back(t);
  }
  (*slam)->Finish();
  return out;
}

// 1.5 laps from the bottom-left corner (robot 0).
const Simulated& LoopRun() {
  static const Simulated run = Simulate(0, 0, 6, 11);
  return run;
}

// True map_from_submap: the truth of the submap's first scan composed with its in-submap pose.
core::Pose2 TrueSubmapPose(const Simulated& run, const core::Submap& s) {
  const core::TimedPose2& first = s.scan_poses.front();
  size_t i = 0;
  while (run.times[i] != first.time_s) ++i;
  return run.truth[i] * first.pose.inverse();
}

// Submaps 0..n-1 chained by their sequential constraints (the front-end's drifted estimate),
// added to `snapshot` in the frame `map_from_robot`.
void AddChained(const Simulated& run, size_t n, const core::Pose2& map_from_robot,
                MapSnapshot* snapshot_out) {
  MapSnapshot& snapshot = *snapshot_out;
  core::Pose2 pose;
  for (size_t k = 0; k < n; ++k) {
    const auto& s = run.submaps[k];
    pose = k == 0 ? s->previous_from_this : pose * s->previous_from_this;
    snapshot.submaps[s->id] = s;
    snapshot.submap_poses[s->id] = map_from_robot * pose;
    if (k > 0) {
      Constraint c;
      c.id = core::ConstraintId{int64_t(snapshot.constraints.size())};
      c.from = run.submaps[k - 1]->id;
      c.to = s->id;
      c.from_to = s->previous_from_this;
      snapshot.constraints.push_back(c);
    }
  }
}

MapSnapshot Chained(const Simulated& run, size_t n) {
  MapSnapshot snapshot;
  AddChained(run, n, core::Pose2(), &snapshot);
  return snapshot;
}

// True pose of `to` in the frame of `from`, each submap from its own run.
core::Pose2 TrueRelative(const Simulated& from_run, const core::Submap& from, const Simulated& to_run,
                         const core::Submap& to) {
  return TrueSubmapPose(from_run, from).between(TrueSubmapPose(to_run, to));
}

TEST(LoopClosureFinderTest, FindsPlantedLoopClosureInSimulatedLoop) {
  const Simulated& run = LoopRun();
  ASSERT_GE(run.submaps.size(), 30u);
  LoopClosureFinder finder;
  int closures = 0, checked = 0;
  // Every submap of the second lap whose start region overlaps the first lap's.
  for (size_t n = run.submaps.size() / 2 + 6; n <= run.submaps.size(); ++n) {
    const MapSnapshot snapshot = Chained(run, n);
    const core::SubmapId new_id = run.submaps[n - 1]->id;
    const std::vector<ConstraintProposal> proposals = finder.FindConstraints(new_id, snapshot);
    int previous = 0;
    for (const ConstraintProposal& p : proposals) {
      EXPECT_EQ(p.constraint.to, new_id);
      EXPECT_EQ(p.constraint.type, ConstraintType::kLoopClosure);
      EXPECT_EQ(p.constraint.status, ConstraintStatus::kCandidate);
      EXPECT_TRUE(core::IsSymmetricPositiveDefinite(p.constraint.information));
      EXPECT_GE(p.match_score, finder.options().verification.min_score_previous);
      if (new_id.index - p.constraint.from.index <= finder.options().candidates.always_match_previous) {
        ++previous;
        continue;
      }
      // A loop closure: its relative pose must be the true one.
      const core::Pose2 truth =
          TrueSubmapPose(run, *snapshot.submaps.at(p.constraint.from))
              .between(TrueSubmapPose(run, *snapshot.submaps.at(new_id)));
      const core::Pose2 err = truth.between(p.constraint.from_to);
      ++checked;
      EXPECT_LT(err.translation().norm(), 0.08) << p.constraint.from.ToString() << " -> "
                                                << new_id.ToString();
      EXPECT_LT(std::abs(err.theta()), 1.0 * kDeg);
      ++closures;
    }
    EXPECT_GE(previous, 1) << "the preceding submaps overlap and must match";
  }
  EXPECT_GE(closures, 3);
  EXPECT_GT(finder.stats().candidates, finder.stats().proposals);
  // The drift was real: chaining alone leaves the loop open by decimetres.
  const MapSnapshot all = Chained(run, run.submaps.size());
  const auto& last = run.submaps.back();
  const core::Pose2 chained_err =
      TrueSubmapPose(run, *run.submaps.front()).between(TrueSubmapPose(run, *last))
          .between(all.submap_poses.at(run.submaps.front()->id).between(all.submap_poses.at(last->id)));
  EXPECT_GT(chained_err.translation().norm(), 0.1);
}

TEST(LoopClosureFinderTest, MemoryBoundedCacheGivesTheSameProposals) {
  const Simulated& run = LoopRun();
  ASSERT_GE(run.submaps.size(), 30u);
  LoopClosureOptions tiny;
  tiny.cache.max_mb = 0.001;  // less than one grid: only the last one stays
  LoopClosureFinder bounded(tiny), unbounded;
  const size_t n = run.submaps.size();
  const MapSnapshot snapshot = Chained(run, n);
  const core::SubmapId new_id = run.submaps[n - 1]->id;
  for (int repeat = 0; repeat < 2; ++repeat) {
    const auto a = bounded.FindConstraints(new_id, snapshot);
    const auto b = unbounded.FindConstraints(new_id, snapshot);
    ASSERT_EQ(a.size(), b.size());
    for (size_t i = 0; i < a.size(); ++i) {
      EXPECT_EQ(a[i].constraint.from, b[i].constraint.from);
      EXPECT_EQ(a[i].match_score, b[i].match_score);
    }
  }
  // The bounded cache rebuilt its grids on the second search; the unbounded one did not.
  EXPECT_EQ(unbounded.stats().grids_built * 2, bounded.stats().grids_built);
}

TEST(LoopClosureFinderTest, RejectsAPairingThatDoesNotOverlap) {
  const Simulated& run = LoopRun();
  ASSERT_GE(run.submaps.size(), 10u);
  LoopClosureFinder finder;
  // Submap 0 (bottom-left corridor) against a submap of the opposite corridor, placed as if
  // they coincided: no alignment within the window explains the points.
  const core::Submap& a = *run.submaps[0];
  const core::Submap& b = *run.submaps[run.submaps.size() / 4 + 1];
  ConstraintProposal proposal;
  EXPECT_FALSE(finder.MatchPair(a, b, core::Pose2(), 1.0, 0.2, finder.options().verification.min_score,
                                &proposal));
}

// The second lap's submap whose true pose is nearest to one of the first quarter's, and that
// one.
std::pair<size_t, size_t> Revisit(const Simulated& run) {
  std::pair<size_t, size_t> best{0, 0};
  double best_d = 1e9;
  for (size_t k = run.submaps.size() / 2; k < run.submaps.size(); ++k) {
    for (size_t j = 0; j < run.submaps.size() / 4; ++j) {
      const core::Pose2 rel = TrueRelative(run, *run.submaps[j], run, *run.submaps[k]);
      const double d = rel.translation().norm() + 2.0 * std::abs(rel.theta());
      if (d < best_d) best_d = d, best = {k, j};
    }
  }
  return best;
}

// `s` seen from another frame: the same obstacles, with the copy's frame at `from_to` in `s`'s
// frame (points and scan poses re-expressed; the grid is not used by the descriptor).
core::Submap Reframed(const core::Submap& s, const core::Pose2& from_to) {
  core::Submap out = s;
  const core::Pose2 to_from = from_to.inverse();
  for (core::Point2& p : out.points) p = (to_from * p.cast<double>()).cast<float>();
  for (core::TimedPose2& p : out.scan_poses) p.pose = to_from * p.pose;
  return out;
}

TEST(SubmapDescriptorTest, RecoversTheRotationAndTellsPlacesApart) {
  const Simulated& run = LoopRun();
  ASSERT_GE(run.submaps.size(), 30u);
  const SubmapDescriptorOptions options;
  const double sector = 360.0 / options.num_sectors * kDeg;
  const core::Submap& a = *run.submaps[2];
  const SubmapDescriptor da = SubmapDescriptor::Compute(a, options);
  ASSERT_TRUE(da.valid());
  double same_min = 1;
  for (const double angle : {37.0, 90.0, -151.0, 178.0, -3.0}) {
    const core::Pose2 from_to(4.2, -7.5, angle * kDeg);
    const SubmapDescriptor db = SubmapDescriptor::Compute(Reframed(a, from_to), options);
    ASSERT_TRUE(db.valid());
    EXPECT_LT(RingKeyDistance(da, db), 0.01) << angle;
    const std::vector<DescriptorAlignment> best = AlignDescriptors(da, db, 1, 10);
    ASSERT_EQ(best.size(), 1u);
    const core::Pose2 err = from_to.between(best[0].from_to);
    EXPECT_LT(std::abs(err.theta()), sector) << angle;
    EXPECT_LT((best[0].from_to.translation() - from_to.translation()).norm(), 0.5) << angle;
    EXPECT_GT(best[0].similarity, 0.85) << angle;
    same_min = std::min(same_min, best[0].similarity);
  }
  // A submap of the opposite corridor, in any rotation.
  const SubmapDescriptor other =
      SubmapDescriptor::Compute(*run.submaps[run.submaps.size() / 4 + 1], options);
  ASSERT_TRUE(other.valid());
  const std::vector<DescriptorAlignment> o = AlignDescriptors(da, other, 1, 10);
  ASSERT_EQ(o.size(), 1u);
  EXPECT_LT(o[0].similarity, same_min - 0.25);
  // The second lap's visit of the place (its own scans, noise and odometry drift): the rotation
  // within a sector, the translation within the verification's window, more similar than the
  // other place.
  const auto [k, j] = Revisit(run);
  const SubmapDescriptor first = SubmapDescriptor::Compute(*run.submaps[j], options);
  const SubmapDescriptor second = SubmapDescriptor::Compute(*run.submaps[k], options);
  const std::vector<DescriptorAlignment> r = AlignDescriptors(first, second, 1, 10);
  ASSERT_EQ(r.size(), 1u);
  const core::Pose2 err =
      TrueRelative(run, *run.submaps[j], run, *run.submaps[k]).between(r[0].from_to);
  EXPECT_LT(std::abs(err.theta()), sector);
  EXPECT_LT(err.translation().norm(), 3.0);
  EXPECT_GT(r[0].similarity, o[0].similarity);
}

TEST(LoopClosureFinderTest, GlobalSearchFindsARevisitUnderLargeDrift) {
  const Simulated& run = LoopRun();
  ASSERT_GE(run.submaps.size(), 30u);
  const auto [k, j] = Revisit(run);
  ASSERT_GT(k, j + 10);
  MapSnapshot snapshot = Chained(run, k + 1);
  const core::SubmapId new_id = run.submaps[k]->id;
  // The estimate drifted: from half-way on, every submap is off by the same rigid motion, which
  // puts the revisiting one 12.4 m and 60° away from where it belongs (far outside the local
  // windows) while the chain stays locally consistent.
  const core::Pose2 at_new = snapshot.submap_poses.at(new_id);
  const core::Pose2 drift = at_new * core::Pose2(8.5, -9.0, 60 * kDeg) * at_new.inverse();
  for (size_t m = (j + k) / 2; m <= k; ++m) {
    core::Pose2& pose = snapshot.submap_poses.at(run.submaps[m]->id);
    pose = drift * pose;
  }
  LoopClosureOptions off;
  off.global.every = 0;
  LoopClosureOptions on;
  on.global.every = 1;
  const auto is_closure = [&](const ConstraintProposal& p) {
    return new_id.index - p.constraint.from.index > on.candidates.always_match_previous;
  };
  LoopClosureFinder local_only(off);
  for (const ConstraintProposal& p : local_only.FindConstraints(new_id, snapshot)) {
    EXPECT_FALSE(is_closure(p)) << p.constraint.from.ToString();
  }
  EXPECT_EQ(local_only.stats().global_searches, 0);
  LoopClosureFinder global(on);
  int closures = 0;
  for (const ConstraintProposal& p : global.FindConstraints(new_id, snapshot)) {
    if (!is_closure(p)) continue;
    EXPECT_EQ(p.constraint.type, ConstraintType::kLoopClosure);
    EXPECT_EQ(p.constraint.status, ConstraintStatus::kCandidate);
    EXPECT_TRUE(core::IsSymmetricPositiveDefinite(p.constraint.information));
    EXPECT_GE(p.match_score, on.global.min_score);
    const core::Pose2 err =
        TrueRelative(run, *snapshot.submaps.at(p.constraint.from), run, *run.submaps[k])
            .between(p.constraint.from_to);
    EXPECT_LT(err.translation().norm(), 0.05) << p.constraint.from.ToString();
    EXPECT_LT(std::abs(err.theta()), 1.0 * kDeg) << p.constraint.from.ToString();
    ++closures;
  }
  EXPECT_GE(closures, 1);
  EXPECT_EQ(global.stats().global_searches, 1);
  EXPECT_EQ(global.stats().global_proposals, closures);
  EXPECT_GE(global.stats().global_candidates, global.stats().global_proposals);
  EXPECT_LE(global.stats().global_candidates, on.global.max_candidates);
}

TEST(LoopClosureFinderTest, GlobalSearchProposesInterRobotConstraintsBetweenUnrelatedFrames) {
  const Simulated& run0 = LoopRun();
  // Robot 1: half a lap from the top-right corner, its own sensor noise and odometry.
  static const Simulated run1 = Simulate(1, 2, 2, 21);
  ASSERT_GE(run1.submaps.size(), 6u);
  ASSERT_EQ(run1.submaps.front()->id.robot, 1);
  LoopClosureOptions options;
  options.global.every = 1;
  options.join.min_matches = 1;  // each join match proposed at once (see the next test)
  LoopClosureFinder finder(options);
  int inter_robot = 0;
  for (size_t m = 0; m < run1.submaps.size(); ++m) {
    MapSnapshot snapshot = Chained(run0, run0.submaps.size());
    // Robot 1's frame is unrelated to robot 0's: rotated by 90° and 30 m away.
    AddChained(run1, m + 1, core::Pose2(30.0, 0.0, 90 * kDeg), &snapshot);
    const core::Submap& to = *run1.submaps[m];
    for (const ConstraintProposal& p : finder.FindConstraints(to.id, snapshot)) {
      if (p.constraint.from.robot == to.id.robot) continue;
      EXPECT_EQ(p.constraint.type, ConstraintType::kInterRobot);
      // The new submap, or one of the preceding ones matched where the join's alignment puts
      // them (the join's partner).
      EXPECT_EQ(p.constraint.to.robot, to.id.robot);
      EXPECT_LE(p.constraint.to.index, to.id.index);
      EXPECT_GE(p.constraint.to.index, to.id.index - options.global.support);
      const core::Pose2 err = TrueRelative(run0, *snapshot.submaps.at(p.constraint.from), run1,
                                           *snapshot.submaps.at(p.constraint.to))
                                  .between(p.constraint.from_to);
      EXPECT_LT(err.translation().norm(), 0.05) << p.constraint.from.ToString() << " -> "
                                                << to.id.ToString();
      EXPECT_LT(std::abs(err.theta()), 1.0 * kDeg) << p.constraint.from.ToString() << " -> "
                                                   << to.id.ToString();
      ++inter_robot;
    }
  }
  EXPECT_GE(inter_robot, 2);
  // Every submap but the first global_support (no preceding submaps to confirm a match).
  // (Against robot 0's submaps, in another component: the join search.)
  EXPECT_EQ(finder.stats().join_searches, int64_t(run1.submaps.size()) - options.global.support);
}

// With the default rule a join match is kept pending (issue 28: one neighbourhood agreement
// joined robots in the wrong place) until min_matches pairwise-consistent matches at distinct
// places are found; then the whole group is proposed at once, every match right.
TEST(LoopClosureFinderTest, AJoinWaitsForCorroboratedMatches) {
  const Simulated& run0 = LoopRun();
  static const Simulated run1 = Simulate(1, 2, 4, 21);  // a whole lap from the top-right corner
  LoopClosureOptions options;
  options.global.every = 1;
  ASSERT_GE(options.join.min_matches, 3);
  LoopClosureFinder finder(options);
  int64_t first_batch = -1;
  std::set<core::SubmapId> ends;
  for (size_t m = 0; m < run1.submaps.size(); ++m) {
    MapSnapshot snapshot = Chained(run0, run0.submaps.size());
    AddChained(run1, m + 1, core::Pose2(30.0, 0.0, 90 * kDeg), &snapshot);
    const core::Submap& to = *run1.submaps[m];
    const int64_t pending_before = finder.stats().join_pending;
    int inter_robot = 0;
    for (const ConstraintProposal& p : finder.FindConstraints(to.id, snapshot)) {
      if (p.constraint.from.robot == to.id.robot) continue;
      const core::Pose2 err = TrueRelative(run0, *snapshot.submaps.at(p.constraint.from), run1,
                                           *snapshot.submaps.at(p.constraint.to))
                                  .between(p.constraint.from_to);
      EXPECT_LT(err.translation().norm(), 0.05);
      EXPECT_LT(std::abs(err.theta()), 1.0 * kDeg);
      ends.insert(p.constraint.to);
      ++inter_robot;
    }
    if (inter_robot > 0 && first_batch < 0) {
      first_batch = int64_t(m);
      // Not the first match: it waited for the others, now proposed with it.
      EXPECT_GE(pending_before, options.join.min_matches - 1);
      EXPECT_EQ(finder.stats().join_corroborated, 1);
      EXPECT_GE(int(ends.size()), options.join.min_matches);
      EXPECT_LT(ends.begin()->index, to.id.index - options.global.support);
    }
    if (first_batch < 0) EXPECT_EQ(finder.stats().join_corroborated, 0);
  }
  EXPECT_GE(first_batch, 0) << "pending " << finder.stats().join_pending << ", uncorroborated "
                            << finder.stats().join_uncorroborated;
}

// Bit-exact equality of two calls' proposals, in order.
void ExpectSameProposals(const std::vector<ConstraintProposal>& a,
                         const std::vector<ConstraintProposal>& b, const std::string& where) {
  ASSERT_EQ(a.size(), b.size()) << where;
  for (size_t i = 0; i < a.size(); ++i) {
    const Constraint& x = a[i].constraint;
    const Constraint& y = b[i].constraint;
    EXPECT_EQ(x.from, y.from) << where << " #" << i;
    EXPECT_EQ(x.to, y.to) << where << " #" << i;
    EXPECT_EQ(x.from_to.x(), y.from_to.x()) << where << " #" << i;
    EXPECT_EQ(x.from_to.y(), y.from_to.y()) << where << " #" << i;
    EXPECT_EQ(x.from_to.theta(), y.from_to.theta()) << where << " #" << i;
    EXPECT_TRUE(x.information == y.information) << where << " #" << i;
    EXPECT_EQ(x.type, y.type) << where << " #" << i;
    EXPECT_EQ(x.status, y.status) << where << " #" << i;
    EXPECT_EQ(a[i].match_score, b[i].match_score) << where << " #" << i;
    EXPECT_EQ(a[i].match_log_likelihood, b[i].match_log_likelihood) << where << " #" << i;
  }
}

void ExpectSameCounters(const LoopClosureStats& a, const LoopClosureStats& b) {
  EXPECT_EQ(a.searches, b.searches);
  EXPECT_EQ(a.candidates, b.candidates);
  EXPECT_EQ(a.proposals, b.proposals);
  EXPECT_EQ(a.rejected_overlap, b.rejected_overlap);
  EXPECT_EQ(a.budget_exhausted, b.budget_exhausted);
  EXPECT_EQ(a.grids_built, b.grids_built);
  EXPECT_EQ(a.global_searches, b.global_searches);
  EXPECT_EQ(a.join_searches, b.join_searches);
  EXPECT_EQ(a.global_candidates, b.global_candidates);
  EXPECT_EQ(a.global_proposals, b.global_proposals);
  EXPECT_EQ(a.global_ambiguous, b.global_ambiguous);
  EXPECT_EQ(a.global_unsupported, b.global_unsupported);
  EXPECT_EQ(a.descriptors_built, b.descriptors_built);
}

using Calls = std::vector<std::pair<core::SubmapId, MapSnapshot>>;

// Runs `calls` through a finder with 1 matcher thread and one with 3 (fresh ones), expects
// identical proposals call by call and identical counters; returns the serial one's counters.
LoopClosureStats ExpectThreadCountIrrelevant(const Calls& calls, LoopClosureOptions options) {
  options.matcher_threads = 1;
  LoopClosureFinder serial(options);
  options.matcher_threads = 3;
  LoopClosureFinder parallel(options);
  for (const auto& [new_id, snapshot] : calls) {
    ExpectSameProposals(serial.FindConstraints(new_id, snapshot),
                        parallel.FindConstraints(new_id, snapshot), new_id.ToString());
  }
  ExpectSameCounters(serial.stats(), parallel.stats());
  return serial.stats();
}

TEST(LoopClosureFinderTest, MatcherThreadsGiveIdenticalProposalsAndCounters) {
  const Simulated& run = LoopRun();
  static const Simulated run1 = Simulate(1, 2, 2, 21);
  ASSERT_GE(run.submaps.size(), 30u);
  const auto [k, j] = Revisit(run);
  // Sequences of calls, each for fresh finders:
  // the second lap submap by submap (local searches, a global search on every one, with its
  // verification and support matches), then robot 1 in an unrelated frame (join searches);
  Calls laps;
  for (size_t n = run.submaps.size() / 2; n <= run.submaps.size(); ++n) {
    laps.emplace_back(run.submaps[n - 1]->id, Chained(run, n));
  }
  for (size_t m = 0; m < run1.submaps.size(); ++m) {
    MapSnapshot snapshot = Chained(run, run.submaps.size());
    AddChained(run1, m + 1, core::Pose2(30.0, 0.0, 90 * kDeg), &snapshot);
    laps.emplace_back(run1.submaps[m]->id, std::move(snapshot));
  }
  // the revisit under a drift only the global search reaches (a global proposal);
  MapSnapshot drifted = Chained(run, k + 1);
  const core::SubmapId new_id = run.submaps[k]->id;
  const core::Pose2 at_new = drifted.submap_poses.at(new_id);
  const core::Pose2 drift = at_new * core::Pose2(8.5, -9.0, 60 * kDeg) * at_new.inverse();
  for (size_t m = (j + k) / 2; m <= k; ++m) {
    core::Pose2& pose = drifted.submap_poses.at(run.submaps[m]->id);
    pose = drift * pose;
  }
  // the same with the preceding submap's points turned by 90° (its grid kept): the best
  // alignment fails its first support match, where the serial search stops (the second one,
  // run alongside, must leave no trace, not even the descriptor it computed).
  MapSnapshot unsupported = drifted;
  unsupported.submaps[run.submaps[k - 1]->id] = std::make_shared<const core::Submap>(
      Reframed(*run.submaps[k - 1], core::Pose2(0, 0, 90 * kDeg)));
  Calls drifted_calls, unsupported_calls;
  drifted_calls.emplace_back(new_id, drifted);
  unsupported_calls.emplace_back(new_id, unsupported);
  for (const double cache_max_mb : {512.0, 0.001}) {  // roomy; only the last grid stays
    SCOPED_TRACE(cache_max_mb);
    LoopClosureOptions options;
    options.global.every = 1;
    options.cache.max_mb = cache_max_mb;
    const LoopClosureStats a = ExpectThreadCountIrrelevant(laps, options);
    EXPECT_GT(a.proposals, 0);
    EXPECT_GT(a.rejected_overlap, 0);
    EXPECT_GT(a.global_candidates, 0);
    EXPECT_GT(a.join_searches, 0);
    const LoopClosureStats b = ExpectThreadCountIrrelevant(drifted_calls, options);
    EXPECT_GT(b.global_proposals, 0);
    const LoopClosureStats c = ExpectThreadCountIrrelevant(unsupported_calls, options);
    EXPECT_EQ(c.global_unsupported, 1);
    // The serial search: the same as the supported run up to the first support match, which
    // fails; so one match and one descriptor (the second preceding submap's) fewer.
    EXPECT_EQ(c.candidates, b.candidates - 1);
    EXPECT_EQ(c.descriptors_built, b.descriptors_built - 1);
  }
}

}  // namespace
}  // namespace adit::backend
