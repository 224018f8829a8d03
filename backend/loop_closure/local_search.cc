#include "backend/loop_closure/local_search.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <queue>
#include <set>
#include <tuple>

#include "backend/loop_closure/loop_closure_finder.h"
#include "backend/loop_closure/match_runner.h"

namespace adit::backend::loop_closure {

bool LocalReach::Contains(const core::Pose2& from_to) const {
  const Eigen::Vector2d d = from_to.translation() - guess.translation();
  return std::abs(d.x()) <= linear_window_m && std::abs(d.y()) <= linear_window_m &&
         std::abs(core::NormalizeAngle(from_to.theta() - guess.theta())) <= angular_window_rad;
}

LocalSearch::LocalSearch(const LoopClosureOptions& options, const core::SubmapId& new_id,
                         const core::Submap& new_submap, const core::Pose2& map_from_new,
                         const MapSnapshot& estimate)
    : options_(options), new_id_(new_id), new_submap_(new_submap), map_from_new_(map_from_new),
      estimate_(estimate) {
  MeasureChainPaths();
  MeasureGraphPaths();
}

void LocalSearch::MeasureChainPaths() {
  double path = 0;
  core::Pose2 next = map_from_new_;
  for (int64_t index = new_id_.index - 1; index >= 0; --index) {
    const auto it = estimate_.submap_poses.find(core::SubmapId{new_id_.robot, index});
    if (it == estimate_.submap_poses.end()) break;
    path += (it->second.translation() - next.translation()).norm();
    next = it->second;
    path_to_new_[index] = path;
  }
}

// Uncertain path to every submap: the shortest path over the active constraints (sequential
// and accepted closures alike), each edge weighing its length plus a small per-edge term, so
// drift is measured along the best-connected route (a closed loop is a shortcut).
void LocalSearch::MeasureGraphPaths() {
  std::unordered_map<core::SubmapId, std::vector<std::pair<core::SubmapId, double>>> adjacency;
  for (const Constraint& c : estimate_.constraints) {
    if (c.status != ConstraintStatus::kActive || c.type == ConstraintType::kPrior) continue;
    const double w = c.from_to.translation().norm() + options_.windows.graph_edge_cost_m;
    adjacency[c.from].push_back({c.to, w});
    adjacency[c.to].push_back({c.from, w});
  }
  // The new submap's own sequential constraint may not be in the estimate yet.
  const core::SubmapId prev{new_id_.robot, new_id_.index - 1};
  if (new_id_.index > 0 && estimate_.submap_poses.count(prev)) {
    const double w = (estimate_.submap_poses.at(prev).translation() - map_from_new_.translation())
                         .norm() + options_.windows.graph_edge_cost_m;
    adjacency[new_id_].push_back({prev, w});
    adjacency[prev].push_back({new_id_, w});
  }
  using Item = std::pair<double, core::SubmapId>;
  std::priority_queue<Item, std::vector<Item>, std::greater<Item>> queue;
  graph_path_[new_id_] = 0;
  queue.push({0.0, new_id_});
  while (!queue.empty()) {
    const auto [d, id] = queue.top();
    queue.pop();
    if (d > graph_path_[id]) continue;
    for (const auto& [next, w] : adjacency[id]) {
      const auto it = graph_path_.find(next);
      if (it == graph_path_.end() || d + w < it->second) {
        graph_path_[next] = d + w;
        queue.push({d + w, next});
      }
    }
  }
}

std::vector<LocalSearch::Candidate> LocalSearch::SelectCandidates(bool joined_only) const {
  std::vector<Candidate> previous, others;
  // A re-search after a join skips the pairs that already have a hypothesis.
  std::set<core::SubmapId> known;
  if (joined_only) {
    for (const Constraint& c : estimate_.constraints) {
      if (c.to == new_id_) known.insert(c.from);
      if (c.from == new_id_) known.insert(c.to);
    }
  }
  for (const auto& [id, submap] : estimate_.submaps) {
    if (id == new_id_ || submap == nullptr) continue;
    if (joined_only && (id.robot == new_id_.robot || known.count(id))) continue;
    const auto p = estimate_.submap_poses.find(id);
    if (p == estimate_.submap_poses.end()) continue;
    const double distance = (p->second.translation() - map_from_new_.translation()).norm();
    if (id.robot == new_id_.robot) {
      if (id.index >= new_id_.index) continue;
      const auto path_it = path_to_new_.find(id.index);
      const double path = path_it == path_to_new_.end() ? 1e9 : path_it->second;
      if (new_id_.index - id.index <= options_.candidates.always_match_previous) {
        previous.push_back({id, distance, path, true});
        continue;
      }
      const double radius = std::min(options_.candidates.max_search_radius_m,
                                     options_.candidates.search_radius_base_m +
                                         options_.candidates.search_radius_per_m * path);
      if (distance <= radius) others.push_back({id, distance, path, false});
    } else if (estimate_.SameFrame(id.robot, new_id_.robot)) {
      // Another robot of the same component (one map frame; the others' poses are in unrelated
      // frames, reachable by the global search only): the drift between the two is bounded by
      // the path over the graph (through the joins), as for an older submap of the same robot.
      const auto g = graph_path_.find(id);
      const double path = g == graph_path_.end() ? 1e9 : g->second;
      const double radius = std::min(options_.candidates.inter_robot_search_radius_m,
                                     options_.candidates.search_radius_base_m +
                                         options_.candidates.search_radius_per_m * path);
      if (distance <= radius) others.push_back({id, distance, path, false});
    }
  }
  std::sort(others.begin(), others.end(),
            [](const Candidate& a, const Candidate& b) { return a.distance < b.distance; });
  KeepFewNear(&others);
  previous.insert(previous.end(), others.begin(), others.end());
  return previous;
}

// Few of the candidates that the graph already ties closely to the new submap, then the nearest
// others.
void LocalSearch::KeepFewNear(std::vector<Candidate>* others) const {
  std::vector<Candidate> kept;
  int near = 0;
  for (const Candidate& c : *others) {
    if (int(kept.size()) >= options_.candidates.max_candidates) break;
    const auto g = graph_path_.find(c.id);
    const bool is_near = g != graph_path_.end() && g->second < options_.candidates.near_graph_path_m;
    if (is_near && near >= options_.candidates.max_near_candidates) continue;
    near += is_near;
    kept.push_back(c);
  }
  *others = std::move(kept);
}

std::pair<double, double> LocalSearch::Window(const core::SubmapId& id) const {
  const auto p = id.robot == new_id_.robot ? path_to_new_.find(id.index) : path_to_new_.end();
  const auto g = graph_path_.find(id);
  const double path = std::min(
      {p == path_to_new_.end() ? 1e9 : p->second, g == graph_path_.end() ? 1e9 : g->second, 1e4});
  return std::pair{
      std::min(options_.windows.max_linear_m,
               options_.windows.linear_base_m + options_.windows.linear_per_m * path),
      std::min(options_.windows.max_angular_rad,
               options_.windows.angular_base_rad + options_.windows.angular_per_m * path)};
}

std::vector<ConstraintProposal> LocalSearch::Run(bool joined_only, const MatchPoints& new_points,
                                                 MatchRunner* runner, LoopClosureStats* stats,
                                                 ReachMap* reach) const {
  const std::vector<Candidate> selected = SelectCandidates(joined_only);
  std::vector<MatchTask> tasks(selected.size());
  for (size_t k = 0; k < selected.size(); ++k) {
    const Candidate& c = selected[k];
    MatchTask& t = tasks[k];
    t.from = estimate_.submaps.at(c.id).get();
    t.to = &new_submap_;
    t.points = &new_points;
    t.guess = estimate_.submap_poses.at(c.id).between(map_from_new_);
    if (c.previous) {
      t.linear_window_m = options_.windows.previous_linear_m;
      t.angular_window_rad = options_.windows.previous_angular_rad;
      t.min_score = options_.verification.min_score_previous;
    } else {
      std::tie(t.linear_window_m, t.angular_window_rad) = Window(c.id);
      t.min_score = options_.verification.min_score;
    }
    t.min_overlap_mean = options_.verification.min_overlap_mean;
    t.min_overlap_fraction = options_.verification.min_overlap_fraction;
  }
  runner->RunMatches(&tasks);
  runner->CommitMatches(tasks, tasks.size());
  std::vector<ConstraintProposal> out;
  for (size_t k = 0; k < selected.size(); ++k) {
    const MatchTask& t = tasks[k];
    if (t.matched) {
      out.push_back(t.proposal);
      ++stats->proposals;
    }
    if (!selected[k].previous) {
      (*reach)[selected[k].id] =
          LocalReach{t.guess, t.linear_window_m, t.angular_window_rad, true, t.matched};
    }
  }
  return out;
}

void LocalSearch::AddUnattemptedReach(ReachMap* reach) const {
  for (const auto& [id, pose] : estimate_.submap_poses) {
    if (reach->count(id) || id == new_id_ ||
        (id.robot == new_id_.robot && id.index >= new_id_.index) ||
        !estimate_.SameFrame(id.robot, new_id_.robot)) {
      continue;
    }
    const auto [linear, angular] = Window(id);
    (*reach)[id] = LocalReach{pose.between(map_from_new_), linear, angular, false, false};
  }
}

}  // namespace adit::backend::loop_closure
