// Multi-resolution correlative scan matcher with branch-and-bound (Olson 2009, "Real-time
// correlative scan matching"; Hess et al. 2016, "Real-time loop closure in 2D LIDAR SLAM" §V:
// Cartographer's FastCorrelativeScanMatcher2D). A stack of precomputed grids holds, at level h,
// the maximum probability over the 2^h x 2^h block of cells starting at each cell; a candidate
// at level h covering 2^h x 2^h translations is scored with that grid, which bounds the score of
// every pose below it, so whole blocks of the search window are pruned without changing the
// result: the best pose is the same as a brute-force search over the same discretisation
// (translations on the grid's cells, angles in steps of about one cell at the farthest point).
// The search window (linear and angular) is chosen per call, so one class serves small
// real-time windows (around an odometry prediction) and large loop-closure windows.
// Score = mean probability of the points' cells (in [kMinProbability, kMaxProbability]).
// Thread-safety: the grid stack is immutable between Rebuilds. The const Match/MatchBruteForce
// overloads take the search's working memory (Scratch) from the caller, so any number of threads
// may search one matcher concurrently, each with its own Scratch (the loop-closure search does).
// The non-const overloads use a scratch of the matcher's own: one thread at a time, and never
// concurrently with Rebuild.
#pragma once

#include <cstdint>
#include <vector>

#include "core/laser_scan.h"
#include "core/matching/probability_grid.h"
#include "core/pose2.h"

namespace adit::core {

struct CorrelativeSearchWindow {
  double linear_window_m = 0.3;     // search x, y within ± this of the initial pose
  double angular_window_rad = 0.35;  // and theta within ± this
  // Angular step; 0 = automatic: the angle that moves the farthest point by one cell.
  double angular_step_rad = 0;
  // Preference for poses near the initial one (breaks ties along a corridor toward the
  // prediction): the score is reduced by these times the squared offset (probability units).
  // The bound at a coarse level subtracts the penalty of the block's closest pose, so branch
  // and bound stays exact.
  double translation_penalty_per_m2 = 0;
  double rotation_penalty_per_rad2 = 0;
  // Work bound: at most this many candidates scored (all levels; 0 = no bound). A search that
  // reaches it stops and reports no match (its best pose is not certified), so one call's
  // latency is bounded even on weakly structured grids where the bounds prune little.
  int64_t max_evaluated = 0;
};

struct CorrelativeMatch {
  Pose2 pose;              // grid_from_scan of the best candidate
  double score = 0;        // mean probability of the points at `pose` (without the penalty)
  int64_t evaluated = 0;   // candidates scored (all levels), for profiling
  bool budget_exhausted = false;  // stopped at CorrelativeSearchWindow::max_evaluated
};

class FastCorrelativeScanMatcher {
 private:
  struct Candidate {
    int angle_index = 0;
    int x = 0, y = 0;  // offsets in cells
    double score = 0;  // sum of quantised probabilities minus the penalty
  };

 public:
  // Working memory of one search (discretised points, candidate lists). Reusing one across
  // searches avoids reallocating; one per concurrent search.
  struct Scratch {
    std::vector<Eigen::Array2i> discrete;  // fine cell coordinates of the points per angle
    size_t points_per_angle = 0;
    std::vector<std::vector<Candidate>> candidate_pool;  // per level
    bool budget_exhausted = false;                       // of the current search
  };

  // `branch_and_bound_depth` >= 1 levels (1 = exhaustive search at full resolution).
  explicit FastCorrelativeScanMatcher(int branch_and_bound_depth = 5);
  FastCorrelativeScanMatcher(const ProbabilityGrid& grid, int branch_and_bound_depth);

  // Recomputes the grid stack from `grid` (reusing memory). The matcher keeps no reference.
  void Rebuild(const ProbabilityGrid& grid);
  bool built() const { return !levels_.empty(); }
  int depth() const { return depth_; }
  const GridGeometry& geometry() const { return geometry_; }
  // Bytes held by the grid stack (the precomputed levels).
  size_t memory_bytes() const {
    size_t bytes = 0;
    for (const Level& l : levels_) bytes += l.cells.capacity();
    return bytes;
  }

  // Best pose within `window` around `initial` (grid_from_scan) with score > min_score;
  // false when there is none (or no points).
  bool Match(const Pose2& initial, const PointCloud2& points,
             const CorrelativeSearchWindow& window, double min_score, CorrelativeMatch* result) {
    return Match(initial, points, window, min_score, result, &scratch_);
  }
  bool Match(const Pose2& initial, const PointCloud2& points,
             const CorrelativeSearchWindow& window, double min_score, CorrelativeMatch* result,
             Scratch* scratch) const;
  // Exhaustive search over the same discretisation (tests and profiling).
  bool MatchBruteForce(const Pose2& initial, const PointCloud2& points,
                       const CorrelativeSearchWindow& window, double min_score,
                       CorrelativeMatch* result) {
    return MatchBruteForce(initial, points, window, min_score, result, &scratch_);
  }
  bool MatchBruteForce(const Pose2& initial, const PointCloud2& points,
                       const CorrelativeSearchWindow& window, double min_score,
                       CorrelativeMatch* result, Scratch* scratch) const;

  // Score of one pose at full resolution (mean probability of the points' cells).
  double ScorePose(const Pose2& grid_from_scan, const PointCloud2& points) const;

 private:
  struct Level {
    int offset = 0;  // cells added on the low side (2^h - 1)
    int width = 0, height = 0;
    std::vector<uint8_t> cells;
    uint8_t at(int ix, int iy) const {  // fine-grid cell coordinates
      const int x = ix + offset, y = iy + offset;
      if (x < 0 || y < 0 || x >= width || y >= height) return 0;
      return cells[size_t(y) * size_t(width) + size_t(x)];
    }
  };
  struct SearchParams {
    int num_angles = 0;  // angles = initial + (i - num_angles/2) * step, i in [0, num_angles)
    double angle_step = 0;
    int linear_cells = 0;
    double penalty_t = 0;  // per squared cell, in quantised-sum units
    double penalty_r = 0;  // per squared angle step
    int64_t max_evaluated = 0;  // 0 = no bound
  };

  SearchParams MakeSearchParams(const PointCloud2& points,
                                const CorrelativeSearchWindow& window) const;
  void DiscretiseScans(const Pose2& initial, const PointCloud2& points, const SearchParams& sp,
                       Scratch* scratch) const;
  int64_t ScoreAt(int level, int angle_index, int x, int y, const Scratch& scratch) const;
  double Penalty(int level, const Candidate& c, const SearchParams& sp) const;
  void ScoreCandidates(int level, const SearchParams& sp, const Scratch& scratch,
                       std::vector<Candidate>* candidates) const;
  Candidate BranchAndBound(int level, std::vector<Candidate>* candidates, double min_score,
                           const SearchParams& sp, int64_t* evaluated, Scratch* scratch) const;
  bool Finish(const Pose2& initial, const SearchParams& sp, const Candidate& best,
              double min_score_q, size_t n, const Scratch& scratch,
              CorrelativeMatch* result) const;

  int depth_;
  GridGeometry geometry_;
  std::vector<Level> levels_;
  Scratch scratch_;               // of the non-const Match / MatchBruteForce
  std::vector<uint8_t> row_max_;  // of Rebuild
};

// Quantisation of probabilities used by the grid stack: 0 = kMinProbability, 255 = max.
inline double QuantisedToProbability(double q) {
  return kMinProbability + (kMaxProbability - kMinProbability) * q / 255.0;
}

}  // namespace adit::core
