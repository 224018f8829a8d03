#include "backend/loop_closure/loop_closure_finder.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <queue>
#include <set>
#include <tuple>
#include <utility>

#include "backend/loop_closure/map_agreement.h"
#include "core/covariance.h"
#include "core/matching/ceres_scan_matcher.h"
#include "core/matching/correlative_scan_matcher.h"
#include "core/matching/point_cloud_filter.h"
#include "core/matching/probability_grid.h"
#include "core/thread_pool.h"

namespace adit::backend {

namespace {

double SecondsSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

}  // namespace

struct LoopClosureFinder::CachedGrid {
  core::ProbabilityGrid grid;
  core::FastCorrelativeScanMatcher matcher;  // searched with the const Match (own scratch)
  size_t bytes = 0;
  CachedGrid(core::ProbabilityGrid g, int depth) : grid(std::move(g)), matcher(grid, depth) {
    bytes = grid.cells().capacity() * sizeof(uint16_t) + matcher.memory_bytes();
  }
};

struct LoopClosureFinder::CacheEntry {
  std::shared_ptr<const CachedGrid> grid;
  std::list<core::SubmapId>::iterator lru_it;
};

struct LoopClosureFinder::MatchPoints {
  core::PointCloud2 search;  // adaptively thinned, for the correlative search
  core::PointCloud2 refine;  // voxel-filtered, for the refinement and the overlap
};

struct LoopClosureFinder::MatchTask {
  // `to`'s points against `from`'s grid around `guess` (from_to), in the window.
  const core::Submap* from = nullptr;
  const core::Submap* to = nullptr;
  const MatchPoints* points = nullptr;  // of `to`
  core::Pose2 guess;
  double linear_window_m = 0, angular_window_rad = 0;
  double min_score = 0, min_overlap_mean = 0, min_overlap_fraction = 0;
  // Set by RunMatches.
  std::shared_ptr<const CachedGrid> grid;  // held while the task lives; null: unusable submap
  bool matched = false;
  ConstraintProposal proposal;  // when matched
  // Counters and times of this match, merged into LoopClosureStats by CommitMatches.
  struct Stats {
    int64_t candidates = 0, rejected_overlap = 0, budget_exhausted = 0;
    double seconds_search = 0, seconds_refine = 0;
  } stats;
};

bool JoinAlignmentPasses(const LoopClosureOptions& o, double score, const MapAgreement& a) {
  if (score < o.join.min_score) return false;
  const bool clean = a.known_fraction() >= o.join.min_known_fraction &&
                     a.contradicted_fraction() <= o.join.max_contradicted;
  const bool sharp = a.known_fraction() >= o.join.sharp_min_known_fraction &&
                     a.contradicted_fraction() <= o.join.sharp_max_contradicted &&
                     a.mean() >= o.join.sharp_min_mean;
  return clean || sharp;
}

LoopClosureFinder::LoopClosureFinder(const LoopClosureOptions& options)
    : options_(options), pool_(std::make_unique<core::ThreadPool>(options.matcher_threads)) {
  descriptor_options_ = options_.descriptor;
}
LoopClosureFinder::~LoopClosureFinder() = default;

LoopClosureFinder::MatchPoints LoopClosureFinder::PointsFor(const core::Submap& submap) const {
  MatchPoints out;
  if (submap.points.empty()) return out;
  core::AdaptiveVoxelFilter(submap.points,
                            core::AdaptiveVoxelFilterOptions{options_.matching.search_points_max_length_m,
                                                             options_.matching.search_points_min_num, 1e9},
                            &out.search);
  core::VoxelFilter(submap.points, options_.matching.refine_points_voxel_m, &out.refine);
  return out;
}

void LoopClosureFinder::TouchCache(const core::SubmapId& id,
                                   const std::shared_ptr<const CachedGrid>& grid) {
  const auto it = cache_.find(id);
  if (it != cache_.end()) {
    lru_.splice(lru_.begin(), lru_, it->second.lru_it);
    return;
  }
  if (grid == nullptr) return;
  ++stats_.grids_built;
  lru_.push_front(id);
  cache_bytes_ += grid->bytes;
  cache_[id] = CacheEntry{grid, lru_.begin()};
  const double max_bytes = options_.cache.max_mb * 1024.0 * 1024.0;
  while (cache_.size() > 1 && (int(cache_.size()) > std::max(1, options_.cache.capacity) ||
                               double(cache_bytes_) > max_bytes)) {
    auto victim = cache_.find(lru_.back());
    cache_bytes_ -= victim->second.grid->bytes;
    cache_.erase(victim);
    lru_.pop_back();
  }
}

void LoopClosureFinder::RunMatches(std::vector<MatchTask>* tasks) {
  // Grids: the cached ones as they are (the cache itself is left alone: CommitMatches replays
  // the serial search's accesses); the missing ones, each once, built on the pool.
  std::vector<const core::Submap*> missing;
  std::unordered_map<core::SubmapId, size_t> missing_index;
  for (MatchTask& t : *tasks) {
    if (t.to->points.empty()) continue;  // Match stops before its grid
    const auto it = cache_.find(t.from->id);
    if (it != cache_.end()) {
      t.grid = it->second.grid;
    } else if (missing_index.emplace(t.from->id, missing.size()).second) {
      missing.push_back(t.from);
    }
  }
  std::vector<std::shared_ptr<const CachedGrid>> built(missing.size());
  std::vector<double> build_seconds(missing.size(), 0.0);
  pool_->ParallelFor(missing.size(), [&](size_t i) {
    const auto t0 = std::chrono::steady_clock::now();
    auto grid = core::ProbabilityGrid::FromBytes(missing[i]->grid_geometry,
                                                 missing[i]->grid_cells.Decode());
    if (!grid.ok() || grid->empty()) return;
    built[i] = std::make_shared<const CachedGrid>(std::move(*grid), options_.matching.branch_and_bound_depth);
    build_seconds[i] = SecondsSince(t0);
  });
  for (const double s : build_seconds) stats_.seconds_grids += s;
  for (MatchTask& t : *tasks) {
    if (t.grid == nullptr && !t.to->points.empty()) t.grid = built[missing_index.at(t.from->id)];
  }
  pool_->ParallelFor(tasks->size(), [&](size_t i) { Match(&(*tasks)[i]); });
}

void LoopClosureFinder::CommitMatches(const std::vector<MatchTask>& tasks, size_t n) {
  for (size_t i = 0; i < std::min(n, tasks.size()); ++i) {
    const MatchTask& t = tasks[i];
    if (t.to->points.empty()) continue;
    TouchCache(t.from->id, t.grid);
    if (t.grid == nullptr) continue;
    stats_.candidates += t.stats.candidates;
    stats_.rejected_overlap += t.stats.rejected_overlap;
    stats_.budget_exhausted += t.stats.budget_exhausted;
    stats_.seconds_search += t.stats.seconds_search;
    stats_.seconds_refine += t.stats.seconds_refine;
  }
}

const SubmapDescriptor& LoopClosureFinder::DescriptorFor(const core::Submap& submap) {
  auto it = descriptors_.find(submap.id);
  if (it == descriptors_.end()) {
    it = descriptors_.emplace(submap.id, SubmapDescriptor::Compute(submap, descriptor_options_)).first;
    ++stats_.descriptors_built;
  }
  return it->second;
}

bool LoopClosureFinder::MatchPair(const core::Submap& from, const core::Submap& to,
                                  const core::Pose2& from_to_guess, double linear_window_m,
                                  double angular_window_rad, double min_score,
                                  ConstraintProposal* proposal) {
  const MatchPoints points = PointsFor(to);
  std::vector<MatchTask> tasks(1);
  MatchTask& t = tasks[0];
  t.from = &from;
  t.to = &to;
  t.points = &points;
  t.guess = from_to_guess;
  t.linear_window_m = linear_window_m;
  t.angular_window_rad = angular_window_rad;
  t.min_score = min_score;
  t.min_overlap_mean = options_.verification.min_overlap_mean;
  t.min_overlap_fraction = options_.verification.min_overlap_fraction;
  RunMatches(&tasks);
  CommitMatches(tasks, 1);
  if (t.matched) *proposal = t.proposal;
  return t.matched;
}

void LoopClosureFinder::Match(MatchTask* task) const {
  const core::Submap& from = *task->from;
  const core::Submap& to = *task->to;
  if (to.points.empty() || task->grid == nullptr) return;
  const CachedGrid& cached = *task->grid;
  MatchTask::Stats& stats = task->stats;
  ++stats.candidates;
  const core::PointCloud2& search_points = task->points->search;
  const core::PointCloud2& refine_points = task->points->refine;
  const double linear_window_m = task->linear_window_m;
  const double angular_window_rad = task->angular_window_rad;
  const double min_score = task->min_score;
  core::CorrelativeSearchWindow window;
  window.linear_window_m = linear_window_m;
  window.angular_window_rad = angular_window_rad;
  window.angular_step_rad = options_.matching.angular_step_rad;
  window.max_evaluated = options_.matching.max_search_evaluated;
  window.translation_penalty_per_m2 =
      options_.matching.guess_penalty / std::max(1e-3, linear_window_m * linear_window_m);
  window.rotation_penalty_per_rad2 =
      options_.matching.guess_penalty / std::max(1e-4, angular_window_rad * angular_window_rad);
  core::CorrelativeMatch coarse;
  // The search's working memory, per thread (kept between matches: no reallocation).
  thread_local core::FastCorrelativeScanMatcher::Scratch scratch;
  const auto ts = std::chrono::steady_clock::now();
  const bool found =
      cached.matcher.Match(task->guess, search_points, window, min_score, &coarse, &scratch);
  stats.seconds_search += SecondsSince(ts);
  if (coarse.budget_exhausted) ++stats.budget_exhausted;
  if (!found) return;
  const auto tr = std::chrono::steady_clock::now();
  core::CeresScanMatcherOptions ceres_options;
  ceres_options.translation_weight = options_.matching.ceres_translation_weight;
  ceres_options.rotation_weight = options_.matching.ceres_rotation_weight;
  ceres_options.covariance_inflation = options_.covariance.inflation;
  ceres_options.min_sigma_translation_m = options_.covariance.min_sigma_translation_m;
  ceres_options.min_sigma_rotation_rad = options_.covariance.min_sigma_rotation_rad;
  const core::CeresScanMatcher refiner(ceres_options);
  core::ScanMatchResult fine;
  if (!refiner.Match(cached.grid, refine_points, coarse.pose, coarse.pose.translation(),
                     coarse.pose.theta(), &fine)) {
    return;
  }
  stats.seconds_refine += SecondsSince(tr);
  // The refined pose must still explain the points (a refinement that ran off is dropped).
  const double fine_score = cached.matcher.ScorePose(fine.pose, search_points);
  if (fine_score < min_score) return;
  // Verification on the overlap.
  double overlap_mean = 0, overlap_fraction = 0;
  {
    const core::ProbabilityGrid& g = cached.grid;
    int known = 0;
    double sum = 0;
    for (const core::Point2& p : refine_points) {
      const Eigen::Array2i cell = g.CellOf(fine.pose * p.cast<double>());
      if (!g.IsKnown(cell.x(), cell.y())) continue;
      ++known;
      sum += g.Probability(cell.x(), cell.y());
    }
    const double fraction = refine_points.empty() ? 0 : double(known) / double(refine_points.size());
    const double mean = known > 0 ? sum / known : 0;
    if (fraction < task->min_overlap_fraction || mean < task->min_overlap_mean) {
      ++stats.rejected_overlap;
      return;
    }
    overlap_mean = mean;
    overlap_fraction = fraction;
  }
  if (!core::IsSymmetricPositiveDefinite(fine.covariance)) return;
  ConstraintProposal* proposal = &task->proposal;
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
  proposal->match_log_likelihood = double(search_points.size()) * std::log(std::max(fine_score, 1e-6));
  proposal->overlap_fraction = overlap_fraction;
  proposal->overlap_mean = overlap_mean;
  task->matched = true;
}

std::vector<ConstraintProposal> LoopClosureFinder::FindConstraints(const core::SubmapId& new_id,
                                                                   const MapSnapshot& estimate) {
  return Find(new_id, estimate, /*joined_only=*/false);
}

std::vector<ConstraintProposal> LoopClosureFinder::FindJoinedConstraints(
    const core::SubmapId& id, const MapSnapshot& estimate) {
  return Find(id, estimate, /*joined_only=*/true);
}

std::vector<ConstraintProposal> LoopClosureFinder::Find(const core::SubmapId& new_id,
                                                        const MapSnapshot& estimate,
                                                        bool joined_only) {
  const auto t0 = std::chrono::steady_clock::now();
  ++stats_.searches;
  std::vector<ConstraintProposal> out;
  const auto submap_it = estimate.submaps.find(new_id);
  const auto pose_it = estimate.submap_poses.find(new_id);
  if (submap_it == estimate.submaps.end() || pose_it == estimate.submap_poses.end() ||
      submap_it->second == nullptr) {
    return out;
  }
  const core::Submap& new_submap = *submap_it->second;
  const core::Pose2& map_from_new = pose_it->second;

  // Path length along the robot's chain from each older submap to the new one.
  std::unordered_map<int64_t, double> path_to_new;
  {
    double path = 0;
    core::Pose2 next = map_from_new;
    for (int64_t index = new_id.index - 1; index >= 0; --index) {
      const auto it = estimate.submap_poses.find(core::SubmapId{new_id.robot, index});
      if (it == estimate.submap_poses.end()) break;
      path += (it->second.translation() - next.translation()).norm();
      next = it->second;
      path_to_new[index] = path;
    }
  }

  // Uncertain path to every submap: the shortest path over the active constraints (sequential
  // and accepted closures alike), each edge weighing its length plus a small per-edge term, so
  // drift is measured along the best-connected route (a closed loop is a shortcut).
  std::unordered_map<core::SubmapId, double> graph_path;
  {
    std::unordered_map<core::SubmapId, std::vector<std::pair<core::SubmapId, double>>> adjacency;
    for (const Constraint& c : estimate.constraints) {
      if (c.status != ConstraintStatus::kActive || c.type == ConstraintType::kPrior) continue;
      const double w = c.from_to.translation().norm() + options_.windows.graph_edge_cost_m;
      adjacency[c.from].push_back({c.to, w});
      adjacency[c.to].push_back({c.from, w});
    }
    // The new submap's own sequential constraint may not be in the estimate yet.
    const core::SubmapId prev{new_id.robot, new_id.index - 1};
    if (new_id.index > 0 && estimate.submap_poses.count(prev)) {
      const double w = (estimate.submap_poses.at(prev).translation() - map_from_new.translation())
                           .norm() + options_.windows.graph_edge_cost_m;
      adjacency[new_id].push_back({prev, w});
      adjacency[prev].push_back({new_id, w});
    }
    using Item = std::pair<double, core::SubmapId>;
    std::priority_queue<Item, std::vector<Item>, std::greater<Item>> queue;
    graph_path[new_id] = 0;
    queue.push({0.0, new_id});
    while (!queue.empty()) {
      const auto [d, id] = queue.top();
      queue.pop();
      if (d > graph_path[id]) continue;
      for (const auto& [next, w] : adjacency[id]) {
        const auto it = graph_path.find(next);
        if (it == graph_path.end() || d + w < it->second) {
          graph_path[next] = d + w;
          queue.push({d + w, next});
        }
      }
    }
  }

  struct Candidate {
    core::SubmapId id;
    double distance = 0;
    double path = 0;
    bool previous = false;
  };
  std::vector<Candidate> previous, others;
  // A re-search after a join skips the pairs that already have a hypothesis.
  std::set<core::SubmapId> known;
  if (joined_only) {
    for (const Constraint& c : estimate.constraints) {
      if (c.to == new_id) known.insert(c.from);
      if (c.from == new_id) known.insert(c.to);
    }
  }
  for (const auto& [id, submap] : estimate.submaps) {
    if (id == new_id || submap == nullptr) continue;
    if (joined_only && (id.robot == new_id.robot || known.count(id))) continue;
    const auto p = estimate.submap_poses.find(id);
    if (p == estimate.submap_poses.end()) continue;
    const double distance = (p->second.translation() - map_from_new.translation()).norm();
    if (id.robot == new_id.robot) {
      if (id.index >= new_id.index) continue;
      const auto path_it = path_to_new.find(id.index);
      const double path = path_it == path_to_new.end() ? 1e9 : path_it->second;
      if (new_id.index - id.index <= options_.candidates.always_match_previous) {
        previous.push_back({id, distance, path, true});
        continue;
      }
      const double radius = std::min(options_.candidates.max_search_radius_m,
                                     options_.candidates.search_radius_base_m +
                                         options_.candidates.search_radius_per_m * path);
      if (distance <= radius) others.push_back({id, distance, path, false});
    } else if (estimate.SameFrame(id.robot, new_id.robot)) {
      // Another robot of the same component (one map frame; the others' poses are in unrelated
      // frames, reachable by the global search only): the drift between the two is bounded by
      // the path over the graph (through the joins), as for an older submap of the same robot.
      const auto g = graph_path.find(id);
      const double path = g == graph_path.end() ? 1e9 : g->second;
      const double radius = std::min(options_.candidates.inter_robot_search_radius_m,
                                     options_.candidates.search_radius_base_m +
                                         options_.candidates.search_radius_per_m * path);
      if (distance <= radius) others.push_back({id, distance, path, false});
    }
  }
  std::sort(others.begin(), others.end(),
            [](const Candidate& a, const Candidate& b) { return a.distance < b.distance; });
  {
    // Few of the candidates that the graph already ties closely to the new submap, then the
    // nearest others.
    std::vector<Candidate> kept;
    int near = 0;
    for (const Candidate& c : others) {
      if (int(kept.size()) >= options_.candidates.max_candidates) break;
      const auto g = graph_path.find(c.id);
      const bool is_near = g != graph_path.end() && g->second < options_.candidates.near_graph_path_m;
      if (is_near && near >= options_.candidates.max_near_candidates) continue;
      near += is_near;
      kept.push_back(c);
    }
    others = std::move(kept);
  }

  // The search window around the estimate for an older submap (not a preceding one).
  const auto local_window = [&](const core::SubmapId& id) {
    const auto p = id.robot == new_id.robot ? path_to_new.find(id.index) : path_to_new.end();
    const auto g = graph_path.find(id);
    const double path = std::min(
        {p == path_to_new.end() ? 1e9 : p->second, g == graph_path.end() ? 1e9 : g->second, 1e4});
    return std::pair{
        std::min(options_.windows.max_linear_m,
                 options_.windows.linear_base_m + options_.windows.linear_per_m * path),
        std::min(options_.windows.max_angular_rad,
                 options_.windows.angular_base_rad + options_.windows.angular_per_m * path)};
  };
  // The new submap's thinned points, for every match of this call that matches it.
  const MatchPoints new_points = PointsFor(new_submap);
  // The local search: the preceding submaps, then the others, matched together; proposals in
  // that order.
  std::vector<const Candidate*> selected;
  for (const Candidate& c : previous) selected.push_back(&c);
  for (const Candidate& c : others) selected.push_back(&c);
  std::vector<MatchTask> tasks(selected.size());
  for (size_t k = 0; k < selected.size(); ++k) {
    const Candidate& c = *selected[k];
    MatchTask& t = tasks[k];
    t.from = estimate.submaps.at(c.id).get();
    t.to = &new_submap;
    t.points = &new_points;
    t.guess = estimate.submap_poses.at(c.id).between(map_from_new);
    if (c.previous) {
      t.linear_window_m = options_.windows.previous_linear_m;
      t.angular_window_rad = options_.windows.previous_angular_rad;
      t.min_score = options_.verification.min_score_previous;
    } else {
      std::tie(t.linear_window_m, t.angular_window_rad) = local_window(c.id);
      t.min_score = options_.verification.min_score;
    }
    t.min_overlap_mean = options_.verification.min_overlap_mean;
    t.min_overlap_fraction = options_.verification.min_overlap_fraction;
  }
  RunMatches(&tasks);
  CommitMatches(tasks, tasks.size());
  std::unordered_map<core::SubmapId, LocalReach> reach;  // for the global search
  for (size_t k = 0; k < selected.size(); ++k) {
    const MatchTask& t = tasks[k];
    if (t.matched) {
      out.push_back(t.proposal);
      ++stats_.proposals;
    }
    if (!selected[k]->previous) {
      reach[selected[k]->id] =
          LocalReach{t.guess, t.linear_window_m, t.angular_window_rad, true, t.matched};
    }
  }
  if (joined_only) {
    stats_.seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return out;
  }
  if (options_.global.every > 0 && new_id.index % options_.global.every == 0 &&
      new_id.index >= options_.global.support) {
    // The reach of the local search for every older submap of the same frame it did not
    // attempt, too.
    for (const auto& [id, pose] : estimate.submap_poses) {
      if (reach.count(id) || id == new_id || (id.robot == new_id.robot && id.index >= new_id.index) ||
          !estimate.SameFrame(id.robot, new_id.robot)) {
        continue;
      }
      const auto [linear, angular] = local_window(id);
      reach[id] = LocalReach{pose.between(map_from_new), linear, angular, false, false};
    }
    std::vector<ConstraintProposal> global =
        GlobalSearch(new_submap, new_points, estimate, reach, out, /*other_frames=*/false);
    out.insert(out.end(), global.begin(), global.end());
  }
  // Robots of other components (unrelated frames, unknown relative start): only the global
  // search can place the new submap among their submaps; it runs more often, since joining
  // needs a consistent pair of matches (backend/data_association.h, joins).
  bool others_apart = false;
  for (auto it = estimate.submaps.begin(); it != estimate.submaps.end() && !others_apart;
       it = estimate.submaps.lower_bound(core::SubmapId{it->first.robot + 1, 0})) {
    others_apart = !estimate.SameFrame(it->first.robot, new_id.robot);
  }
  if (others_apart && options_.join.every > 0 &&
      new_id.index % options_.join.every == 0 && new_id.index >= options_.global.support) {
    std::vector<ConstraintProposal> join =
        GlobalSearch(new_submap, new_points, estimate, {}, {}, /*other_frames=*/true);
    out.insert(out.end(), join.begin(), join.end());
  }
  stats_.seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return out;
}

bool LoopClosureFinder::Supported(const core::Submap& new_submap, const MapSnapshot& estimate,
                                  const ConstraintProposal& hypothesis,
                                  std::vector<ConstraintProposal>* matched) {
  const core::SubmapId& new_id = new_submap.id;
  const core::SubmapId& from_id = hypothesis.constraint.from;
  const auto new_pose = estimate.submap_poses.find(new_id);
  const auto from_pose = estimate.submap_poses.find(from_id);
  if (new_pose == estimate.submap_poses.end() || from_pose == estimate.submap_poses.end()) {
    return false;
  }
  // One step per preceding submap: choose the old submap and the guess, then match. The serial
  // search takes the steps in order and stops at the first that fails; here every step is
  // prepared, all matches run together, and then only the steps up to the first failure are
  // accounted: their descriptors (computed aside until then), cache accesses and counters.
  const int num_steps = std::max(0, options_.global.support);
  std::unordered_map<core::SubmapId, SubmapDescriptor> aside;  // descriptors not yet kept
  std::vector<std::vector<core::SubmapId>> step_descriptors;   // computed aside by each step
  std::vector<MatchPoints> points;
  points.reserve(size_t(num_steps));  // the tasks point into it
  std::vector<MatchTask> tasks;       // one per step that got as far as its match
  for (int back = 1; back <= num_steps; ++back) {
    std::vector<core::SubmapId>& computed = step_descriptors.emplace_back();
    const auto descriptor = [&](const core::Submap& s) -> const SubmapDescriptor& {
      const auto kept = descriptors_.find(s.id);
      if (kept != descriptors_.end()) return kept->second;
      auto [it, inserted] = aside.try_emplace(s.id);
      if (inserted) {
        it->second = SubmapDescriptor::Compute(s, descriptor_options_);
        computed.push_back(s.id);
      }
      return it->second;
    };
    // The preceding submap, placed in `from`'s frame by the hypothesis and the chain (accurate
    // over a few submaps, however drifted the estimate is as a whole).
    const core::SubmapId prev_id{new_id.robot, new_id.index - back};
    const auto prev_it = estimate.submaps.find(prev_id);
    const auto prev_pose = estimate.submap_poses.find(prev_id);
    if (prev_it == estimate.submaps.end() || prev_it->second == nullptr ||
        prev_pose == estimate.submap_poses.end()) {
      break;
    }
    const core::Submap& prev = *prev_it->second;
    const core::Pose2 from_prev =
        hypothesis.constraint.from_to * new_pose->second.between(prev_pose->second);
    const Eigen::Vector2d prev_center = from_prev * descriptor(prev).center();
    // Against the old submap near `from` (its own chain) nearest to where it falls.
    const core::Submap* best = nullptr;
    core::Pose2 best_guess;
    double best_distance = 1e18;
    for (int64_t index = from_id.index - 2; index <= from_id.index + 2; ++index) {
      const core::SubmapId id{from_id.robot, index};
      if (id.robot == prev_id.robot && prev_id.index - id.index <= options_.candidates.always_match_previous) {
        continue;  // not an old submap for `prev`
      }
      const auto it = estimate.submaps.find(id);
      const auto pose = estimate.submap_poses.find(id);
      if (it == estimate.submaps.end() || it->second == nullptr || pose == estimate.submap_poses.end()) {
        continue;
      }
      const core::Pose2 from_old = from_pose->second.between(pose->second);
      const double distance = (from_old * descriptor(*it->second).center() - prev_center).norm();
      if (distance < best_distance) {
        best_distance = distance;
        best = it->second.get();
        best_guess = from_old.between(from_prev);
      }
    }
    if (best == nullptr) break;
    MatchTask& t = tasks.emplace_back();
    t.from = best;
    t.to = &prev;
    t.points = &points.emplace_back(PointsFor(prev));
    t.guess = best_guess;
    t.linear_window_m = options_.windows.previous_linear_m;
    t.angular_window_rad = options_.windows.previous_angular_rad;
    t.min_score = options_.verification.min_score;
    // A join's (its neighbourhood already checked, map_agreement.h): the overlap mean of blurred
    // maps is low for true pairs (aces); the fraction still applies.
    t.min_overlap_mean = matched != nullptr ? 0.0 : options_.verification.min_overlap_mean;
    t.min_overlap_fraction = options_.verification.min_overlap_fraction;
  }
  RunMatches(&tasks);
  bool supported = true;
  size_t accounted = 0;  // matches the serial search would have run
  for (size_t step = 0; step < step_descriptors.size(); ++step) {
    for (const core::SubmapId& id : step_descriptors[step]) {
      descriptors_.emplace(id, std::move(aside.at(id)));
      ++stats_.descriptors_built;
    }
    if (step >= tasks.size() || !tasks[step].matched) {
      accounted = std::min(tasks.size(), step + 1);
      supported = false;
      if (matched == nullptr) break;  // else every step runs: all matches are wanted
      continue;
    }
    accounted = step + 1;
    if (matched != nullptr) matched->push_back(tasks[step].proposal);
  }
  if (matched != nullptr) accounted = tasks.size();
  CommitMatches(tasks, accounted);
  return supported;
}

std::vector<PlacedPoints> LoopClosureFinder::NewNeighbourhood(const core::Submap& new_submap,
                                                               const MatchPoints& new_points,
                                                               const MapSnapshot& estimate,
                                                               std::vector<core::PointCloud2>* clouds) const {
  const core::SubmapId& new_id = new_submap.id;
  const auto new_pose = estimate.submap_poses.find(new_id);
  if (new_pose == estimate.submap_poses.end()) return {};
  clouds->clear();
  clouds->reserve(size_t(std::max(0, options_.join.neighbourhood_preceding)));  // `news` points into it
  std::vector<PlacedPoints> news{{core::Pose2(), &new_points.refine}};
  for (int back = 1; back <= options_.join.neighbourhood_preceding; ++back) {
    const core::SubmapId id{new_id.robot, new_id.index - back};
    const auto it = estimate.submaps.find(id);
    const auto pose = estimate.submap_poses.find(id);
    if (it == estimate.submaps.end() || it->second == nullptr || pose == estimate.submap_poses.end()) break;
    core::VoxelFilter(it->second->points, options_.matching.refine_points_voxel_m, &clouds->emplace_back());
    news.push_back({new_pose->second.between(pose->second), &clouds->back()});
  }
  return news;
}

MapAgreement LoopClosureFinder::NeighbourhoodAgreement(const core::Submap& new_submap,
                                                       const std::vector<PlacedPoints>& news,
                                                       const MapSnapshot& estimate,
                                                       const ConstraintProposal& alignment) {
  const core::SubmapId& from_id = alignment.constraint.from;
  const auto from_pose = estimate.submap_poses.find(from_id);
  if (news.empty() || from_pose == estimate.submap_poses.end()) return {};
  // The old side: the other component's submaps nearest to where the alignment puts the new
  // submap's centre (by their descriptors' centres, all computed by the ranking of this search).
  const core::Pose2 old_from_new = from_pose->second * alignment.constraint.from_to;
  const Eigen::Vector2d centre = old_from_new * DescriptorFor(new_submap).center();
  const int component = estimate.ComponentOf(from_id.robot);
  std::vector<std::pair<double, const std::shared_ptr<const core::Submap>*>> near;
  for (const auto& [id, submap] : estimate.submaps) {
    if (submap == nullptr || estimate.ComponentOf(id.robot) != component) continue;
    const auto d = descriptors_.find(id);
    const auto pose = estimate.submap_poses.find(id);
    if (d == descriptors_.end() || !d->second.valid() || pose == estimate.submap_poses.end()) continue;
    const double distance = (pose->second * d->second.center() - centre).norm();
    if (distance <= options_.join.neighbourhood_radius_m) near.push_back({distance, &submap});
  }
  std::sort(near.begin(), near.end(), [](const auto& a, const auto& b) {
    return a.first < b.first || (a.first == b.first && (*a.second)->id < (*b.second)->id);
  });
  if (int(near.size()) > options_.join.neighbourhood_max_submaps) {
    near.resize(size_t(std::max(0, options_.join.neighbourhood_max_submaps)));
  }
  std::vector<std::shared_ptr<const std::vector<uint8_t>>> held;  // the cells, while in use
  std::vector<PlacedCells> olds;
  for (const auto& [distance, submap] : near) {
    auto cells = JoinCellsFor(*submap);
    if (cells == nullptr || cells->size() != size_t((*submap)->grid_geometry.width) *
                                                  size_t((*submap)->grid_geometry.height)) {
      continue;
    }
    olds.push_back({estimate.submap_poses.at((*submap)->id), &(*submap)->grid_geometry, cells->data()});
    held.push_back(std::move(cells));
  }
  return EvaluateMapAgreement(old_from_new, news, olds, options_.join.free_probability);
}

std::shared_ptr<const std::vector<uint8_t>> LoopClosureFinder::JoinCellsFor(
    const std::shared_ptr<const core::Submap>& submap) {
  const auto it = join_cells_.find(submap->id);
  if (it != join_cells_.end() && it->second.source.lock() == submap) {
    it->second.last_use = ++join_cells_tick_;
    return it->second.cells;
  }
  if (it != join_cells_.end()) {
    join_cells_bytes_ -= it->second.cells->size();
    join_cells_.erase(it);
  }
  auto cells = std::make_shared<const std::vector<uint8_t>>(submap->grid_cells.Decode());
  const size_t max_bytes = size_t(std::max(0.0, options_.join.cells_cache_mb) * 1024.0 * 1024.0);
  while (!join_cells_.empty() && join_cells_bytes_ + cells->size() > max_bytes) {
    auto victim = join_cells_.begin();
    for (auto e = join_cells_.begin(); e != join_cells_.end(); ++e) {
      if (e->second.last_use < victim->second.last_use) victim = e;
    }
    join_cells_bytes_ -= victim->second.cells->size();
    join_cells_.erase(victim);
  }
  if (cells->size() <= max_bytes) {
    join_cells_bytes_ += cells->size();
    join_cells_[submap->id] = JoinCells{submap, cells, ++join_cells_tick_};
  }
  return cells;
}

bool LoopClosureFinder::LocalReach::Contains(const core::Pose2& from_to) const {
  const Eigen::Vector2d d = from_to.translation() - guess.translation();
  return std::abs(d.x()) <= linear_window_m && std::abs(d.y()) <= linear_window_m &&
         std::abs(core::NormalizeAngle(from_to.theta() - guess.theta())) <= angular_window_rad;
}

std::vector<ConstraintProposal> LoopClosureFinder::GlobalSearch(
    const core::Submap& new_submap, const MatchPoints& new_points, const MapSnapshot& estimate,
    const std::unordered_map<core::SubmapId, LocalReach>& reach,
    const std::vector<ConstraintProposal>& local, bool other_frames) {
  const auto t0 = std::chrono::steady_clock::now();
  ++(other_frames ? stats_.join_searches : stats_.global_searches);
  std::vector<ConstraintProposal> out;
  const core::SubmapId& new_id = new_submap.id;
  const SubmapDescriptor& query = DescriptorFor(new_submap);
  if (!query.valid()) {
    stats_.seconds_global +=
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return out;
  }
  // Pre-selection by the ring key (rotation-invariant), then the full comparison.
  std::vector<std::pair<double, const core::Submap*>> ranked;
  for (const auto& [id, submap] : estimate.submaps) {
    if (submap == nullptr || id == new_id || !estimate.submap_poses.count(id)) continue;
    if (id.robot == new_id.robot &&
        (id.index >= new_id.index || new_id.index - id.index <= options_.candidates.always_match_previous)) {
      continue;
    }
    if (estimate.SameFrame(id.robot, new_id.robot) == other_frames) continue;
    const SubmapDescriptor& d = DescriptorFor(*submap);
    if (!d.valid()) continue;
    ranked.push_back({RingKeyDistance(d, query), submap.get()});
  }
  const size_t keep = std::min(ranked.size(), size_t(std::max(0, options_.global.preselect)));
  std::partial_sort(ranked.begin(), ranked.begin() + keep, ranked.end(),
                    [](const auto& a, const auto& b) {
                      return a.first < b.first || (a.first == b.first && a.second->id < b.second->id);
                    });
  ranked.resize(keep);
  struct Hypothesis {
    const core::Submap* from;
    DescriptorAlignment alignment;
  };
  std::vector<Hypothesis> hypotheses;
  const int separation = std::max(1, options_.descriptor.num_sectors / 6);  // 60°
  for (const auto& [distance, submap] : ranked) {
    for (const DescriptorAlignment& a :
         AlignDescriptors(DescriptorFor(*submap), query,
                          std::max(1, options_.global.alignments_per_candidate), separation)) {
      if (a.similarity >= options_.global.min_similarity) hypotheses.push_back({submap, a});
    }
  }
  std::sort(hypotheses.begin(), hypotheses.end(), [](const Hypothesis& a, const Hypothesis& b) {
    if (a.alignment.similarity != b.alignment.similarity) {
      return a.alignment.similarity > b.alignment.similarity;
    }
    if (a.from->id != b.from->id) return a.from->id < b.from->id;
    return a.alignment.from_to.theta() < b.alignment.from_to.theta();
  });
  if (int(hypotheses.size()) > options_.global.max_candidates) {
    hypotheses.resize(size_t(std::max(0, options_.global.max_candidates)));
  }

  // Where a proposal puts the new submap in the map frame.
  const auto implied = [&](const ConstraintProposal& p) {
    return estimate.submap_poses.at(p.constraint.from) * p.constraint.from_to;
  };
  // Implied poses of different components are in unrelated frames: never consistent.
  const auto consistent_in = [&](const core::Pose2& a, const core::Pose2& b) {
    const core::Pose2 d = a.between(b);
    return d.translation().norm() <= options_.global.consistency_m &&
           std::abs(d.theta()) <= options_.global.consistency_rad;
  };
  const auto frame_of = [&](const ConstraintProposal& p) {
    return estimate.ComponentOf(p.constraint.from.robot);
  };
  // Loop closures of the local search (not the preceding submaps, which only restate the
  // chain), and below the verified alignments within the local search's reach.
  std::vector<core::Pose2> anchors;
  for (const ConstraintProposal& p : local) {
    const core::SubmapId& f = p.constraint.from;
    if (f.robot == new_id.robot && new_id.index - f.index <= options_.candidates.always_match_previous) continue;
    anchors.push_back(implied(p));
  }

  // Verification: every alignment with the ordinary overlap threshold and a score that could
  // matter (a rival counts within the margin of a best one that passes global.min_score), so
  // that the alternatives to the best one are known; the best one must then pass the strict
  // thresholds. (The search is exact: a lower bound would find the same poses above it, only
  // slower.)
  const double verify_min_score = std::max(
      options_.verification.min_score, options_.global.min_score - options_.global.ambiguity_margin);
  struct Verified {
    ConstraintProposal proposal;
    core::Pose2 pose;  // implied map_from_new
  };
  std::vector<Verified> verified;
  const auto consistent = [&](const Verified& a, const Verified& b) {
    return frame_of(a.proposal) == frame_of(b.proposal) && consistent_in(a.pose, b.pose);
  };
  // The alignments to verify, matched together, then taken in rank order.
  std::vector<MatchTask> tasks;
  std::vector<const LocalReach*> task_reach;  // the local search's reach for each (or null)
  for (const Hypothesis& h : hypotheses) {
    const auto r = reach.find(h.from->id);
    // The local search found this pair, or searched the window this guess falls in.
    if (r != reach.end() && (r->second.proposed ||
                             (r->second.attempted && r->second.Contains(h.alignment.from_to)))) {
      continue;
    }
    ++stats_.global_candidates;
    MatchTask& t = tasks.emplace_back();
    t.from = h.from;
    t.to = &new_submap;
    t.points = &new_points;
    t.guess = h.alignment.from_to;
    t.linear_window_m = options_.global.linear_window_m;
    t.angular_window_rad = options_.global.angular_window_rad;
    if (other_frames) {  // decided on the neighbourhood (JoinDecision), not the pair
      t.min_score = options_.verification.min_score;
      t.min_overlap_mean = 0;
      t.min_overlap_fraction = 0;
    } else {
      t.min_score = verify_min_score;
      t.min_overlap_mean = options_.verification.min_overlap_mean;
      t.min_overlap_fraction = options_.verification.min_overlap_fraction;
    }
    task_reach.push_back(r != reach.end() ? &r->second : nullptr);
  }
  RunMatches(&tasks);
  CommitMatches(tasks, tasks.size());
  for (size_t k = 0; k < tasks.size(); ++k) {
    if (!tasks[k].matched) continue;
    Verified v;
    v.proposal = tasks[k].proposal;
    v.pose = implied(v.proposal);
    const LocalReach* r = task_reach[k];
    if (r != nullptr && r->Contains(v.proposal.constraint.from_to)) {
      // Within the local search's reach around the estimate: its business (its candidate
      // selection passed this one over); not a global proposal, but it tells where the new
      // submap is.
      anchors.push_back(v.pose);
      continue;
    }
    verified.push_back(std::move(v));
  }
  verified.erase(std::remove_if(verified.begin(), verified.end(),
                                [&](const Verified& v) {
                                  return std::any_of(anchors.begin(), anchors.end(),
                                                     [&](const core::Pose2& a) {
                                                       return !consistent_in(a, v.pose);
                                                     });
                                }),
                 verified.end());
  std::stable_sort(verified.begin(), verified.end(), [](const Verified& a, const Verified& b) {
    return a.proposal.match_score > b.proposal.match_score;
  });
  std::vector<core::SubmapId> proposed;  // one proposal per pair (the new submap and `from`)
  const auto propose = [&](const ConstraintProposal& p) {
    if (std::find(proposed.begin(), proposed.end(), p.constraint.from) != proposed.end()) return;
    proposed.push_back(p.constraint.from);
    out.push_back(p);
    ++stats_.proposals;
    ++stats_.global_proposals;
  };
  if (other_frames) {
    // A join: the alignments whose neighbourhood lies on the other map (see the header).
    std::vector<Verified> passing;
    std::vector<core::PointCloud2> clouds;  // the new side, placed once for every alignment
    std::vector<PlacedPoints> news;
    for (Verified& v : verified) {
      if (v.proposal.match_score < options_.join.min_score) continue;
      if (news.empty()) news = NewNeighbourhood(new_submap, new_points, estimate, &clouds);
      const MapAgreement a = NeighbourhoodAgreement(new_submap, news, estimate, v.proposal);
      if (JoinAlignmentPasses(options_, v.proposal.match_score, a)) {
        passing.push_back(std::move(v));
      } else {
        ++stats_.join_disagreed;
      }
    }
    if (!passing.empty()) {
      const Verified& best = passing.front();  // by score (verified is sorted)
      const bool ambiguous = std::any_of(passing.begin(), passing.end(),
                                         [&](const Verified& v) { return !consistent(best, v); });
      if (ambiguous) {
        ++stats_.global_ambiguous;
      } else {
        for (const Verified& v : passing) propose(v.proposal);
        // The preceding submaps matched against the other map where the best alignment and the
        // chain put them (small windows): independent scans of the same stretch, so the join's
        // partner (data_association.h) when they match. Proposed as well.
        std::vector<ConstraintProposal> support;
        Supported(new_submap, estimate, best.proposal, &support);
        for (ConstraintProposal& p : support) {
          out.push_back(std::move(p));
          ++stats_.proposals;
          ++stats_.global_proposals;
        }
      }
    }
    stats_.seconds_global +=
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return out;
  }
  const auto strict = [&](const Verified& v) {
    return v.proposal.match_score >= options_.global.min_score &&
           v.proposal.overlap_mean >= options_.global.min_overlap_mean;
  };
  if (!verified.empty() && strict(verified.front())) {
    const Verified& best = verified.front();
    const bool ambiguous = std::any_of(verified.begin(), verified.end(), [&](const Verified& v) {
      return !consistent(best, v) &&
             v.proposal.match_score >= best.proposal.match_score - options_.global.ambiguity_margin;
    });
    if (ambiguous) {
      ++stats_.global_ambiguous;
    } else if (!Supported(new_submap, estimate, best.proposal)) {
      ++stats_.global_unsupported;
    } else {
      for (const Verified& v : verified) {
        if (strict(v) && consistent(best, v)) propose(v.proposal);
      }
    }
  }
  stats_.seconds_global +=
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return out;
}

}  // namespace adit::backend
