// Server-side loop-closure search (DESIGN.md "Constraint graph"; Hess et al. 2016 §V): for a
// newly added submap, candidates are older submaps (of any robot) whose estimated pose is near
// enough given the accumulated uncertainty: always the immediately preceding submaps of the same
// robot (they overlap), otherwise those within a distance bound that grows with the path length
// along the chain since the candidate (a different robot's submaps within a fixed bound).
// Matching a candidate = the new submap's points against the candidate's grid with the
// branch-and-bound correlative search over a window that also grows with the uncertain path
// length: the shortest path to the candidate over the constraints accepted so far (a closed loop
// is a shortcut), then
// Ceres refinement; a match at or above the minimum score becomes a ConstraintProposal
// (kLoopClosure within a robot, kInterRobot across robots; status kCandidate) with
// information = covariance⁻¹ and the score. Accepting or rejecting proposals is the caller's job
// (robust loss in MapBuilder, later the lazy data-association search).
// Candidate grids and their branch-and-bound stacks are cached (LRU).
// Thread-safety: not thread-safe; called from the graph worker thread only.
#pragma once

#include <cstdint>
#include <list>
#include <memory>
#include <unordered_map>
#include <vector>

#include "backend/constraint_finder.h"
#include "core/ids.h"
#include "core/laser_scan.h"

namespace adit::backend {

struct LoopClosureOptions {
  // --- Candidate selection.
  int always_match_previous = 3;           // the n preceding submaps of the same robot
  double search_radius_base_m = 4.0;       // distance bound = base + per_m · path length
  double search_radius_per_m = 0.1;
  double max_search_radius_m = 15.0;
  double inter_robot_search_radius_m = 15.0;
  int max_candidates = 10;                 // besides the previous ones, nearest first
  // --- Matching.
  // The new submap's points: adaptively thinned for the correlative search, voxel-filtered for
  // the refinement.
  double search_points_max_length_m = 0.5;
  int search_points_min_num = 600;
  double refine_points_voxel_m = 0.1;
  double angular_step_rad = 0.004;         // of the correlative search (the refinement is finer)
  // Mild preference for the estimate's guess inside the window (against aliasing along
  // corridors): score penalty = factor · (offset / window)², in probability units.
  double guess_penalty = 0.05;
  int branch_and_bound_depth = 7;
  // Work bound of one match (candidates scored at all levels; ~1 µs each): on sparse or weakly
  // structured submaps the bounds prune little and a wide window would take seconds. A search
  // that reaches it proposes nothing. Intel needs at most 37 000; on aces 10 searches reach it
  // and none of them would have become an accepted closure (same result down to 50 000).
  int64_t max_search_evaluated = 100000;
  double linear_window_base_m = 1.0;       // window = base + per_m · path length, capped
  double linear_window_per_m = 0.03;
  double max_linear_window_m = 8.0;
  double graph_edge_cost_m = 0.5;          // per constraint hop, on top of its length
  double previous_linear_window_m = 0.5;   // for the preceding submaps
  double angular_window_base_rad = 0.1;
  double angular_window_per_m = 0.003;
  double max_angular_window_rad = 0.4;
  double previous_angular_window_rad = 0.1;
  // Scores are mean probabilities over all points, so submaps that only partly overlap score
  // low even when aligned: the search keeps poses above min_score, then a verification on the
  // points that fall on known cells of the candidate (the overlap) requires them to be on
  // obstacles (mean probability) and to be a large enough share of the points.
  double min_score = 0.3;                  // loop closures
  double min_score_previous = 0.3;         // preceding submaps
  double min_overlap_mean = 0.55;          // mean probability of the points on known cells
  double min_overlap_fraction = 0.3;       // share of the points on known cells
  int max_near_candidates = 4;             // candidates already close over the graph
  double near_graph_path_m = 15.0;         // "close": shortest constraint path below this
  // --- Covariance of a match (Σ = inflation · σ² H⁻¹, clamped).
  double covariance_inflation = 50.0;
  double min_sigma_translation_m = 0.01;
  double min_sigma_rotation_rad = 0.002;
  double ceres_translation_weight = 10.0;
  double ceres_rotation_weight = 40.0;
  // --- Cache of candidate grids with their search stacks.
  int cache_capacity = 32;
  // ... and at most this much memory (grids + search stacks; an outdoor submap with 40 m beams
  // takes ~20 MB), so many robots or large submaps cannot exhaust the server.
  double cache_max_mb = 512;
};

struct LoopClosureStats {
  int64_t searches = 0;      // FindConstraints calls
  int64_t candidates = 0;    // matches attempted
  int64_t proposals = 0;     // matches above the score
  int64_t rejected_overlap = 0;  // above the score but failed the overlap verification
  int64_t budget_exhausted = 0;  // searches stopped at max_search_evaluated
  int64_t grids_built = 0;
  double seconds = 0;
  double seconds_grids = 0;   // of which building grids and search stacks
  double seconds_search = 0;  // correlative searches
  double seconds_refine = 0;
};

class LoopClosureFinder : public ConstraintFinder {
 public:
  explicit LoopClosureFinder(const LoopClosureOptions& options = {});
  ~LoopClosureFinder() override;

  std::vector<ConstraintProposal> FindConstraints(const core::SubmapId& new_submap,
                                                  const MapSnapshot& estimate) override;

  // One candidate pair, exposed for tests: matches `to`'s points against `from`'s grid
  // around `from_to_guess` with the given window. Returns false when the score is below
  // `min_score` (or a submap is unusable).
  bool MatchPair(const core::Submap& from, const core::Submap& to, const core::Pose2& from_to_guess,
                 double linear_window_m, double angular_window_rad, double min_score,
                 ConstraintProposal* proposal);

  const LoopClosureStats& stats() const { return stats_; }
  const LoopClosureOptions& options() const { return options_; }

 private:
  struct CachedGrid;
  CachedGrid* GridFor(const core::Submap& submap);

  LoopClosureOptions options_;
  LoopClosureStats stats_;
  std::list<core::SubmapId> lru_;
  std::unordered_map<core::SubmapId, std::unique_ptr<CachedGrid>> cache_;
  size_t cache_bytes_ = 0;
  // Thinned points of the submap being matched (reused across its candidates).
  core::SubmapId points_for_{-1, -1};
  core::PointCloud2 search_points_, refine_points_;
};

}  // namespace adit::backend
