#include "backend/loop_closure/loop_closure_finder.h"

#include <chrono>
#include <utility>

#include "backend/loop_closure/global_search.h"
#include "backend/loop_closure/grid_cache.h"
#include "backend/loop_closure/join_search.h"
#include "backend/loop_closure/local_search.h"
#include "backend/loop_closure/match_runner.h"

namespace adit::backend {

struct LoopClosureFinder::Parts {
  Parts(const LoopClosureOptions& options, LoopClosureStats* stats)
      : cache(options, stats),
        runner(options, &cache, stats),
        descriptors(options, stats),
        global(options, &runner, &descriptors, stats),
        join(options, &global, &descriptors, stats) {}
  loop_closure::GridCache cache;
  loop_closure::MatchRunner runner;
  loop_closure::DescriptorCache descriptors;
  loop_closure::GlobalSearch global;
  loop_closure::JoinSearch join;
};

LoopClosureFinder::LoopClosureFinder(const LoopClosureOptions& options)
    : options_(options), parts_(std::make_unique<Parts>(options_, &stats_)) {}
LoopClosureFinder::~LoopClosureFinder() = default;

bool LoopClosureFinder::MatchPair(const core::Submap& from, const core::Submap& to,
                                  const core::Pose2& from_to_guess, double linear_window_m,
                                  double angular_window_rad, double min_score,
                                  ConstraintProposal* proposal) {
  const loop_closure::MatchPoints points = parts_->runner.PointsFor(to);
  std::vector<loop_closure::MatchTask> tasks(1);
  loop_closure::MatchTask& t = tasks[0];
  t.from = &from;
  t.to = &to;
  t.points = &points;
  t.guess = from_to_guess;
  t.linear_window_m = linear_window_m;
  t.angular_window_rad = angular_window_rad;
  t.min_score = min_score;
  t.min_overlap_mean = options_.verification.min_overlap_mean;
  t.min_overlap_fraction = options_.verification.min_overlap_fraction;
  parts_->runner.RunMatches(&tasks);
  parts_->runner.CommitMatches(tasks, 1);
  if (t.matched) *proposal = t.proposal;
  return t.matched;
}

std::vector<ConstraintProposal> LoopClosureFinder::FindConstraints(const core::SubmapId& new_id,
                                                                   const MapSnapshot& estimate) {
  return Find(new_id, estimate, /*joined_only=*/false);
}

std::vector<ConstraintProposal> LoopClosureFinder::FindJoinedConstraints(
    const core::SubmapId& id, const MapSnapshot& estimate) {
  return Find(id, estimate, /*joined_only=*/true);
}

// The local search, then (unless joined_only) the global search within the new submap's
// component and the join search against the others, when due; proposals in that order.
std::vector<ConstraintProposal> LoopClosureFinder::Find(const core::SubmapId& new_id,
                                                        const MapSnapshot& estimate,
                                                        bool joined_only) {
  const auto t0 = std::chrono::steady_clock::now();
  ++stats_.searches;
  const auto submap_it = estimate.submaps.find(new_id);
  const auto pose_it = estimate.submap_poses.find(new_id);
  if (submap_it == estimate.submaps.end() || pose_it == estimate.submap_poses.end() ||
      submap_it->second == nullptr) {
    return {};
  }
  const core::Submap& new_submap = *submap_it->second;
  const core::Pose2& map_from_new = pose_it->second;
  const loop_closure::LocalSearch local(options_, new_id, new_submap, map_from_new, estimate);
  // The new submap's thinned points, for every match of this call that matches it.
  const loop_closure::MatchPoints new_points = parts_->runner.PointsFor(new_submap);
  loop_closure::ReachMap reach;  // for the global search
  std::vector<ConstraintProposal> out =
      local.Run(joined_only, new_points, &parts_->runner, &stats_, &reach);
  if (joined_only) {
    stats_.seconds += loop_closure::SecondsSince(t0);
    return out;
  }
  if (options_.global.every > 0 && new_id.index % options_.global.every == 0 &&
      new_id.index >= options_.global.support) {
    // The reach of the local search for every older submap of the same frame it did not
    // attempt, too.
    local.AddUnattemptedReach(&reach);
    std::vector<ConstraintProposal> global =
        parts_->global.Run(new_submap, new_points, estimate, reach, out);
    out.insert(out.end(), global.begin(), global.end());
  }
  if (parts_->join.Due(new_id, estimate)) {
    std::vector<ConstraintProposal> join = parts_->join.Run(new_submap, new_points, estimate);
    out.insert(out.end(), join.begin(), join.end());
  }
  stats_.seconds += loop_closure::SecondsSince(t0);
  return out;
}

}  // namespace adit::backend
