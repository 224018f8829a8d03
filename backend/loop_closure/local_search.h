// The loop-closure search's local search (internal to backend/loop_closure): candidates around
// the new submap's estimated pose, matched in windows that grow with the uncertain path length
// to them (Hess et al. 2016 §V). Candidates are the immediately preceding submaps of the same
// robot (always_match_previous: they overlap), the older ones within a distance bound that grows
// with the path length along the chain since the candidate, and the submaps of other robots of
// the same component within a bound that grows with the path over the graph (through the
// joins); at most max_candidates besides the preceding ones, nearest first, few of them already
// close over the graph. The window for an older submap grows with the shortest path to it over
// the accepted constraints (a closed loop is a shortcut). One LocalSearch serves one call.
// See docs/design.md, section "Loop-closure search".
// Thread-safety: one thread at a time; holds references to its inputs.
#pragma once

#include <cstdint>
#include <unordered_map>
#include <utility>
#include <vector>

#include "backend/loop_closure/loop_closure_finder.h"

namespace adit::backend::loop_closure {

struct MatchPoints;
class MatchRunner;

// The local search's reach for an older submap: the window around the estimate's guess it
// searches (or would search, had it selected the candidate), and what it did.
struct LocalReach {
  core::Pose2 guess;
  double linear_window_m = 0, angular_window_rad = 0;
  bool attempted = false, proposed = false;
  bool Contains(const core::Pose2& from_to) const;
};
using ReachMap = std::unordered_map<core::SubmapId, LocalReach>;

class LocalSearch {
 public:
  // For `new_submap` (`new_id` in `estimate`) at `map_from_new`: measures the uncertain path to
  // every older submap. Everything passed must outlive the search.
  LocalSearch(const LoopClosureOptions& options, const core::SubmapId& new_id,
              const core::Submap& new_submap, const core::Pose2& map_from_new,
              const MapSnapshot& estimate);

  // Matches the candidates (the preceding submaps, then the others) together; proposals in that
  // order. `reach` gets the local search's reach for every candidate but the preceding ones.
  // `joined_only`: only other robots' submaps without a hypothesis with the new submap yet.
  std::vector<ConstraintProposal> Run(bool joined_only, const MatchPoints& new_points,
                                      MatchRunner* runner, LoopClosureStats* stats,
                                      ReachMap* reach) const;
  // Adds the reach for every older submap of the same frame that Run did not attempt.
  void AddUnattemptedReach(ReachMap* reach) const;

 private:
  struct Candidate {
    core::SubmapId id;
    double distance = 0;
    double path = 0;
    bool previous = false;
  };
  void MeasureChainPaths();
  void MeasureGraphPaths();
  // The preceding submaps, then the others (nearest first, bounded).
  std::vector<Candidate> SelectCandidates(bool joined_only) const;
  void KeepFewNear(std::vector<Candidate>* others) const;
  // The search window around the estimate for an older submap (not a preceding one).
  std::pair<double, double> Window(const core::SubmapId& id) const;

  const LoopClosureOptions& options_;
  const core::SubmapId new_id_;
  const core::Submap& new_submap_;
  const core::Pose2& map_from_new_;
  const MapSnapshot& estimate_;
  // Path length along the robot's chain from each older submap (by index) to the new one.
  std::unordered_map<int64_t, double> path_to_new_;
  // Uncertain path to every submap over the active constraints.
  std::unordered_map<core::SubmapId, double> graph_path_;
};

}  // namespace adit::backend::loop_closure
