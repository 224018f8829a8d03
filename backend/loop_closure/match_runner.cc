#include "backend/loop_closure/match_runner.h"

#include <algorithm>
#include <cmath>
#include <unordered_map>
#include <utility>

#include "backend/loop_closure/grid_cache.h"
#include "backend/loop_closure/loop_closure_finder.h"
#include "core/covariance.h"
#include "core/matching/ceres_scan_matcher.h"
#include "core/matching/correlative_scan_matcher.h"
#include "core/matching/point_cloud_filter.h"
#include "core/matching/probability_grid.h"
#include "core/thread_pool.h"

namespace adit::backend::loop_closure {

namespace {

// The points that fall on known cells of `grid` at `pose`: their share and mean probability.
struct Overlap {
  double fraction = 0, mean = 0;
};

Overlap OverlapOf(const core::ProbabilityGrid& g, const core::PointCloud2& refine_points,
                  const core::Pose2& pose) {
  int known = 0;
  double sum = 0;
  for (const core::Point2& p : refine_points) {
    const Eigen::Array2i cell = g.CellOf(pose * p.cast<double>());
    if (!g.IsKnown(cell.x(), cell.y())) continue;
    ++known;
    sum += g.Probability(cell.x(), cell.y());
  }
  Overlap overlap;
  overlap.fraction = refine_points.empty() ? 0 : double(known) / double(refine_points.size());
  overlap.mean = known > 0 ? sum / known : 0;
  return overlap;
}

// The proposal of a verified match of `to` against `from`.
void FillProposal(const core::Submap& from, const core::Submap& to,
                  const core::ScanMatchResult& fine, double fine_score, size_t num_search_points,
                  const Overlap& overlap, ConstraintProposal* proposal) {
  proposal->constraint.from = from.id;
  proposal->constraint.to = to.id;
  proposal->constraint.from_to = fine.pose;
  proposal->constraint.information = core::InverseSpd(fine.covariance);
  proposal->constraint.information =
      0.5 * (proposal->constraint.information + proposal->constraint.information.transpose());
  proposal->constraint.type =
      from.id.robot == to.id.robot ? ConstraintType::kLoopClosure : ConstraintType::kInterRobot;
  proposal->constraint.status = ConstraintStatus::kCandidate;
  proposal->match_score = fine_score;
  // Log-likelihood of the points under the grid, up to a constant: N · log(mean probability).
  proposal->match_log_likelihood = double(num_search_points) * std::log(std::max(fine_score, 1e-6));
  proposal->overlap_fraction = overlap.fraction;
  proposal->overlap_mean = overlap.mean;
}

}  // namespace

double SecondsSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

MatchRunner::MatchRunner(const LoopClosureOptions& options, GridCache* cache,
                         LoopClosureStats* stats)
    : options_(options), cache_(*cache), stats_(*stats),
      pool_(std::make_unique<core::ThreadPool>(options.matcher_threads)) {}
MatchRunner::~MatchRunner() = default;

MatchPoints MatchRunner::PointsFor(const core::Submap& submap) const {
  MatchPoints out;
  if (submap.points.empty()) return out;
  core::AdaptiveVoxelFilter(submap.points,
                            core::AdaptiveVoxelFilterOptions{options_.matching.search_points_max_length_m,
                                                             options_.matching.search_points_min_num, 1e9},
                            &out.search);
  core::VoxelFilter(submap.points, options_.matching.refine_points_voxel_m, &out.refine);
  return out;
}

void MatchRunner::RunMatches(std::vector<MatchTask>* tasks) {
  // Grids: the cached ones as they are (the cache itself is left alone: CommitMatches replays
  // the serial search's accesses); the missing ones, each once, built on the pool.
  std::vector<const core::Submap*> missing;
  std::unordered_map<core::SubmapId, size_t> missing_index;
  for (MatchTask& t : *tasks) {
    if (t.to->points.empty()) continue;  // Match stops before its grid
    if (std::shared_ptr<const CachedGrid> cached = cache_.Peek(t.from->id)) {
      t.grid = std::move(cached);
    } else if (missing_index.emplace(t.from->id, missing.size()).second) {
      missing.push_back(t.from);
    }
  }
  std::vector<std::shared_ptr<const CachedGrid>> built(missing.size());
  std::vector<double> build_seconds(missing.size(), 0.0);
  pool_->ParallelFor(missing.size(), [&](size_t i) {
    const auto t0 = std::chrono::steady_clock::now();
    built[i] = CachedGrid::Build(*missing[i], options_.matching.branch_and_bound_depth);
    if (built[i] != nullptr) build_seconds[i] = SecondsSince(t0);
  });
  for (const double s : build_seconds) stats_.seconds_grids += s;
  for (MatchTask& t : *tasks) {
    if (t.grid == nullptr && !t.to->points.empty()) t.grid = built[missing_index.at(t.from->id)];
  }
  pool_->ParallelFor(tasks->size(), [&](size_t i) { Match(&(*tasks)[i]); });
}

void MatchRunner::CommitMatches(const std::vector<MatchTask>& tasks, size_t n) {
  for (size_t i = 0; i < std::min(n, tasks.size()); ++i) {
    const MatchTask& t = tasks[i];
    if (t.to->points.empty()) continue;
    cache_.Touch(t.from->id, t.grid);
    if (t.grid == nullptr) continue;
    stats_.candidates += t.stats.candidates;
    stats_.rejected_overlap += t.stats.rejected_overlap;
    stats_.budget_exhausted += t.stats.budget_exhausted;
    stats_.seconds_search += t.stats.seconds_search;
    stats_.seconds_refine += t.stats.seconds_refine;
  }
}

void MatchRunner::Match(MatchTask* task) const {
  const core::Submap& from = *task->from;
  const core::Submap& to = *task->to;
  if (to.points.empty() || task->grid == nullptr) return;
  const CachedGrid& cached = *task->grid;
  ++task->stats.candidates;
  const core::PointCloud2& search_points = task->points->search;
  const core::PointCloud2& refine_points = task->points->refine;
  core::CorrelativeMatch coarse;
  if (!Search(task, &coarse)) return;
  core::ScanMatchResult fine;
  if (!Refine(task, coarse, &fine)) return;
  // The refined pose must still explain the points (a refinement that ran off is dropped).
  const double fine_score = cached.matcher.ScorePose(fine.pose, search_points);
  if (fine_score < task->min_score) return;
  // Verification on the overlap.
  const Overlap overlap = OverlapOf(cached.grid, refine_points, fine.pose);
  if (overlap.fraction < task->min_overlap_fraction || overlap.mean < task->min_overlap_mean) {
    ++task->stats.rejected_overlap;
    return;
  }
  if (!core::IsSymmetricPositiveDefinite(fine.covariance)) return;
  FillProposal(from, to, fine, fine_score, search_points.size(), overlap, &task->proposal);
  task->matched = true;
}

bool MatchRunner::Search(MatchTask* task, core::CorrelativeMatch* coarse) const {
  const double linear_window_m = task->linear_window_m;
  const double angular_window_rad = task->angular_window_rad;
  core::CorrelativeSearchWindow window;
  window.linear_window_m = linear_window_m;
  window.angular_window_rad = angular_window_rad;
  window.angular_step_rad = options_.matching.angular_step_rad;
  window.max_evaluated = options_.matching.max_search_evaluated;
  window.translation_penalty_per_m2 =
      options_.matching.guess_penalty / std::max(1e-3, linear_window_m * linear_window_m);
  window.rotation_penalty_per_rad2 =
      options_.matching.guess_penalty / std::max(1e-4, angular_window_rad * angular_window_rad);
  // The search's working memory, per thread (kept between matches: no reallocation).
  thread_local core::FastCorrelativeScanMatcher::Scratch scratch;
  const auto ts = std::chrono::steady_clock::now();
  const bool found = task->grid->matcher.Match(task->guess, task->points->search, window,
                                               task->min_score, coarse, &scratch);
  task->stats.seconds_search += SecondsSince(ts);
  if (coarse->budget_exhausted) ++task->stats.budget_exhausted;
  return found;
}

bool MatchRunner::Refine(MatchTask* task, const core::CorrelativeMatch& coarse,
                         core::ScanMatchResult* fine) const {
  const auto tr = std::chrono::steady_clock::now();
  core::CeresScanMatcherOptions ceres_options;
  ceres_options.translation_weight = options_.matching.ceres_translation_weight;
  ceres_options.rotation_weight = options_.matching.ceres_rotation_weight;
  ceres_options.covariance_inflation = options_.covariance.inflation;
  ceres_options.min_sigma_translation_m = options_.covariance.min_sigma_translation_m;
  ceres_options.min_sigma_rotation_rad = options_.covariance.min_sigma_rotation_rad;
  const core::CeresScanMatcher refiner(ceres_options);
  if (!refiner.Match(task->grid->grid, task->points->refine, coarse.pose, coarse.pose.translation(),
                     coarse.pose.theta(), fine)) {
    return false;
  }
  task->stats.seconds_refine += SecondsSince(tr);
  return true;
}

}  // namespace adit::backend::loop_closure
