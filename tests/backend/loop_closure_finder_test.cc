// LoopClosureFinder on a simulated loop: the front-end's submaps of 1.3 laps around the loop
// world with drifting odometry, chained by their relative poses (so the loop is open by the
// drift); the finder must propose the planted closure between the end and the start with the
// true relative pose, always match the preceding submaps, and reject a wrong pairing.
#include <cmath>
#include <memory>
#include <random>
#include <vector>

#include <gtest/gtest.h>

#include "backend/loop_closure/loop_closure_finder.h"
#include "backend/map_snapshot.h"
#include "core/covariance.h"
#include "frontend/local_slam.h"
#include "sim/laser_model.h"
#include "sim/world.h"

namespace adit::backend {
namespace {

constexpr double kDeg = M_PI / 180.0;

struct Simulated {
  std::vector<std::shared_ptr<const core::Submap>> submaps;
  std::vector<core::Pose2> truth;  // per scan
  std::vector<double> times;
};

const Simulated& LoopRun() {
  static const Simulated run = [] {
    Simulated out;
    const std::vector<Eigen::Vector2d> corners = {{-8.5, -5.5}, {8.5, -5.5}, {8.5, 5.5}, {-8.5, 5.5}};
    std::vector<core::Pose2> path(10, core::Pose2(-8.5, -5.5, 0));
    double heading = 0;
    for (int leg = 0; leg < 6; ++leg) {  // 1.5 laps
      const Eigen::Vector2d a = corners[size_t(leg % 4)], b = corners[size_t((leg + 1) % 4)];
      const double len = (b - a).norm();
      for (double s = 0; s < len; s += 0.1) {
        const Eigen::Vector2d p = a + (b - a) * (s / len);
        path.emplace_back(p.x(), p.y(), heading);
      }
      for (int k = 1; k <= 15; ++k) path.emplace_back(b.x(), b.y(), heading + k * 6 * kDeg);
      heading += M_PI / 2;
    }
    const sim::World world = sim::MakeLoopWorld();
    sim::LaserModelOptions lo;
    lo.max_range_m = 20;
    lo.seed = 11;
    sim::LaserModel laser(lo);
    std::mt19937_64 rng(12);
    std::normal_distribution<double> n01(0, 1);
    core::Pose2 odom = path.front();
    frontend::FrontendOptions fo;
    auto slam = frontend::LocalSlam::Create(fo, 0, [&out](std::shared_ptr<const core::Submap> s) {
      out.submaps.push_back(std::move(s));
    });
    for (size_t i = 0; i < path.size(); ++i) {
      if (i > 0) {
        const core::Pose2 d = path[i - 1].between(path[i]);
        odom = odom * core::Pose2(d.x() * 1.02 + 0.005 * n01(rng), d.y(),
                                  d.theta() * 1.03 + 0.003 * n01(rng) + 0.003);
      }
      const double t = 10.0 + 0.2 * double(i);
      (void)(*slam)->AddScan(laser.Scan(world, path[i], odom, t));
      out.truth.push_back(path[i]);
      out.times.push_back(t);
    }
    (*slam)->Finish();
    return out;
  }();
  return run;
}

// True map_from_submap: the truth of the submap's first scan composed with its in-submap pose.
core::Pose2 TrueSubmapPose(const Simulated& run, const core::Submap& s) {
  const core::TimedPose2& first = s.scan_poses.front();
  size_t i = 0;
  while (run.times[i] != first.time_s) ++i;
  return run.truth[i] * first.pose.inverse();
}

// Submaps 0..n-1 chained by their sequential constraints (the front-end's drifted estimate).
MapSnapshot Chained(const Simulated& run, size_t n) {
  MapSnapshot snapshot;
  core::Pose2 pose;
  for (size_t k = 0; k < n; ++k) {
    const auto& s = run.submaps[k];
    pose = k == 0 ? s->previous_from_this : pose * s->previous_from_this;
    snapshot.submaps[s->id] = s;
    snapshot.submap_poses[s->id] = pose;
    if (k > 0) {
      Constraint c;
      c.id = core::ConstraintId{int64_t(k)};
      c.from = run.submaps[k - 1]->id;
      c.to = s->id;
      c.from_to = s->previous_from_this;
      snapshot.constraints.push_back(c);
    }
  }
  return snapshot;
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
      EXPECT_GE(p.match_score, finder.options().min_score_previous);
      if (new_id.index - p.constraint.from.index <= finder.options().always_match_previous) {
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
  tiny.cache_max_mb = 0.001;  // less than one grid: only the last one stays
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
  EXPECT_FALSE(finder.MatchPair(a, b, core::Pose2(), 1.0, 0.2, finder.options().min_score,
                                &proposal));
}

}  // namespace
}  // namespace adit::backend
