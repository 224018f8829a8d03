#include "backend/loop_closure/loop_closure_finder.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <queue>
#include <utility>

#include "core/covariance.h"
#include "core/matching/ceres_scan_matcher.h"
#include "core/matching/correlative_scan_matcher.h"
#include "core/matching/point_cloud_filter.h"
#include "core/matching/probability_grid.h"

namespace adit::backend {

struct LoopClosureFinder::CachedGrid {
  core::ProbabilityGrid grid;
  core::FastCorrelativeScanMatcher matcher;
  std::list<core::SubmapId>::iterator lru_it;
  size_t bytes = 0;
  CachedGrid(core::ProbabilityGrid g, int depth) : grid(std::move(g)), matcher(grid, depth) {
    bytes = grid.cells().capacity() * sizeof(uint16_t) + matcher.memory_bytes();
  }
};

LoopClosureFinder::LoopClosureFinder(const LoopClosureOptions& options) : options_(options) {}
LoopClosureFinder::~LoopClosureFinder() = default;

LoopClosureFinder::CachedGrid* LoopClosureFinder::GridFor(const core::Submap& submap) {
  auto it = cache_.find(submap.id);
  if (it != cache_.end()) {
    lru_.splice(lru_.begin(), lru_, it->second->lru_it);
    return it->second.get();
  }
  const auto t0 = std::chrono::steady_clock::now();
  auto grid = core::ProbabilityGrid::FromBytes(submap.grid_geometry, submap.grid_cells);
  if (!grid.ok() || grid->empty()) return nullptr;
  auto cached = std::make_unique<CachedGrid>(std::move(*grid), options_.branch_and_bound_depth);
  ++stats_.grids_built;
  stats_.seconds_grids +=
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  lru_.push_front(submap.id);
  cached->lru_it = lru_.begin();
  CachedGrid* out = cached.get();
  cache_bytes_ += cached->bytes;
  cache_[submap.id] = std::move(cached);
  const double max_bytes = options_.cache_max_mb * 1024.0 * 1024.0;
  while (cache_.size() > 1 && (int(cache_.size()) > std::max(1, options_.cache_capacity) ||
                               double(cache_bytes_) > max_bytes)) {
    auto victim = cache_.find(lru_.back());
    cache_bytes_ -= victim->second->bytes;
    cache_.erase(victim);
    lru_.pop_back();
  }
  return out;
}

bool LoopClosureFinder::MatchPair(const core::Submap& from, const core::Submap& to,
                                  const core::Pose2& from_to_guess, double linear_window_m,
                                  double angular_window_rad, double min_score,
                                  ConstraintProposal* proposal) {
  if (to.points.empty()) return false;
  CachedGrid* cached = GridFor(from);
  if (cached == nullptr) return false;
  ++stats_.candidates;
  if (points_for_ != to.id) {
    points_for_ = to.id;
    core::AdaptiveVoxelFilter(to.points,
                              core::AdaptiveVoxelFilterOptions{options_.search_points_max_length_m,
                                                               options_.search_points_min_num, 1e9},
                              &search_points_);
    core::VoxelFilter(to.points, options_.refine_points_voxel_m, &refine_points_);
  }
  const core::PointCloud2& search_points = search_points_;
  const core::PointCloud2& refine_points = refine_points_;
  core::CorrelativeSearchWindow window;
  window.linear_window_m = linear_window_m;
  window.angular_window_rad = angular_window_rad;
  window.angular_step_rad = options_.angular_step_rad;
  window.max_evaluated = options_.max_search_evaluated;
  window.translation_penalty_per_m2 =
      options_.guess_penalty / std::max(1e-3, linear_window_m * linear_window_m);
  window.rotation_penalty_per_rad2 =
      options_.guess_penalty / std::max(1e-4, angular_window_rad * angular_window_rad);
  core::CorrelativeMatch coarse;
  const auto ts = std::chrono::steady_clock::now();
  const bool found = cached->matcher.Match(from_to_guess, search_points, window, min_score, &coarse);
  stats_.seconds_search +=
      std::chrono::duration<double>(std::chrono::steady_clock::now() - ts).count();
  if (coarse.budget_exhausted) ++stats_.budget_exhausted;
  if (!found) return false;
  const auto tr = std::chrono::steady_clock::now();
  core::CeresScanMatcherOptions ceres_options;
  ceres_options.translation_weight = options_.ceres_translation_weight;
  ceres_options.rotation_weight = options_.ceres_rotation_weight;
  ceres_options.covariance_inflation = options_.covariance_inflation;
  ceres_options.min_sigma_translation_m = options_.min_sigma_translation_m;
  ceres_options.min_sigma_rotation_rad = options_.min_sigma_rotation_rad;
  const core::CeresScanMatcher refiner(ceres_options);
  core::ScanMatchResult fine;
  if (!refiner.Match(cached->grid, refine_points, coarse.pose, coarse.pose.translation(),
                     coarse.pose.theta(), &fine)) {
    return false;
  }
  stats_.seconds_refine +=
      std::chrono::duration<double>(std::chrono::steady_clock::now() - tr).count();
  // The refined pose must still explain the points (a refinement that ran off is dropped).
  const double fine_score = cached->matcher.ScorePose(fine.pose, search_points);
  if (fine_score < min_score) return false;
  // Verification on the overlap.
  {
    const core::ProbabilityGrid& g = cached->grid;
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
    if (fraction < options_.min_overlap_fraction || mean < options_.min_overlap_mean) {
      ++stats_.rejected_overlap;
      return false;
    }
  }
  if (!core::IsSymmetricPositiveDefinite(fine.covariance)) return false;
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
  return true;
}

std::vector<ConstraintProposal> LoopClosureFinder::FindConstraints(const core::SubmapId& new_id,
                                                                   const MapSnapshot& estimate) {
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
      const double w = c.from_to.translation().norm() + options_.graph_edge_cost_m;
      adjacency[c.from].push_back({c.to, w});
      adjacency[c.to].push_back({c.from, w});
    }
    // The new submap's own sequential constraint may not be in the estimate yet.
    const core::SubmapId prev{new_id.robot, new_id.index - 1};
    if (new_id.index > 0 && estimate.submap_poses.count(prev)) {
      const double w = (estimate.submap_poses.at(prev).translation() - map_from_new.translation())
                           .norm() + options_.graph_edge_cost_m;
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
  for (const auto& [id, submap] : estimate.submaps) {
    if (id == new_id || submap == nullptr) continue;
    const auto p = estimate.submap_poses.find(id);
    if (p == estimate.submap_poses.end()) continue;
    const double distance = (p->second.translation() - map_from_new.translation()).norm();
    if (id.robot == new_id.robot) {
      if (id.index >= new_id.index) continue;
      const auto path_it = path_to_new.find(id.index);
      const double path = path_it == path_to_new.end() ? 1e9 : path_it->second;
      if (new_id.index - id.index <= options_.always_match_previous) {
        previous.push_back({id, distance, path, true});
        continue;
      }
      const double radius = std::min(options_.max_search_radius_m,
                                     options_.search_radius_base_m +
                                         options_.search_radius_per_m * path);
      if (distance <= radius) others.push_back({id, distance, path, false});
    } else if (distance <= options_.inter_robot_search_radius_m) {
      others.push_back({id, distance, 1e9, false});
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
      if (int(kept.size()) >= options_.max_candidates) break;
      const auto g = graph_path.find(c.id);
      const bool is_near = g != graph_path.end() && g->second < options_.near_graph_path_m;
      if (is_near && near >= options_.max_near_candidates) continue;
      near += is_near;
      kept.push_back(c);
    }
    others = std::move(kept);
  }

  auto match = [&](const Candidate& c) {
    const core::Submap& from = *estimate.submaps.at(c.id);
    const core::Pose2 guess = estimate.submap_poses.at(c.id).between(map_from_new);
    double linear, angular, min_score;
    if (c.previous) {
      linear = options_.previous_linear_window_m;
      angular = options_.previous_angular_window_rad;
      min_score = options_.min_score_previous;
    } else {
      const auto g = graph_path.find(c.id);
      const double path = std::min({c.path, g == graph_path.end() ? 1e9 : g->second, 1e4});
      linear = std::min(options_.max_linear_window_m,
                        options_.linear_window_base_m + options_.linear_window_per_m * path);
      angular = std::min(options_.max_angular_window_rad,
                         options_.angular_window_base_rad + options_.angular_window_per_m * path);
      if (c.id.robot != new_id.robot) {
        linear = options_.max_linear_window_m;
        angular = options_.max_angular_window_rad;
      }
      min_score = options_.min_score;
    }
    ConstraintProposal proposal;
    if (MatchPair(from, new_submap, guess, linear, angular, min_score, &proposal)) {
      out.push_back(proposal);
      ++stats_.proposals;
    }
  };
  for (const Candidate& c : previous) match(c);
  for (const Candidate& c : others) match(c);
  stats_.seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return out;
}

}  // namespace adit::backend
