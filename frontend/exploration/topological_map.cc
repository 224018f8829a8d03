#include "frontend/exploration/topological_map.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <queue>
#include <utility>

#include "core/tiled_occupancy_grid.h"

namespace adit::exploration {

bool TopologicalMap::Update(const Eigen::Vector2d& position_m, int64_t step,
                            const Visibility& visible) {
  // Seed 001 eq. 5: add when every node is farther than c, or none is visible. Nodes beyond the
  // visibility range count as not visible; the nearest near node is checked first.
  int nearest_visible_near = -1;
  bool any_near = false, any_visible = false;
  std::vector<std::pair<double, int>> by_distance;
  for (size_t i = 0; i < nodes_.size(); ++i) {
    const double d = (nodes_[i].position_m - position_m).norm();
    any_near |= d <= spacing_m_;
    if (d <= range_m_) by_distance.emplace_back(d, int(i));
  }
  std::sort(by_distance.begin(), by_distance.end());
  for (const auto& [d, i] : by_distance) {
    if (!visible(position_m, nodes_[size_t(i)].position_m)) continue;
    any_visible = true;
    if (d <= spacing_m_) nearest_visible_near = i;
    break;  // the nearest visible node decides both
  }
  if (!nodes_.empty() && any_near && any_visible) {
    if (nearest_visible_near >= 0) {
      if (current_ >= 0 && current_ != nearest_visible_near) Connect(current_, nearest_visible_near);
      current_ = nearest_visible_near;
      nodes_[size_t(current_)].last_visit_step = step;
    }
    return false;
  }
  nodes_.push_back({position_m, step, step, {}});
  const int added = int(nodes_.size()) - 1;
  if (current_ >= 0) Connect(current_, added);
  current_ = added;
  return true;
}

void TopologicalMap::Connect(int a, int b) {
  std::vector<int>& na = nodes_[size_t(a)].neighbours;
  if (std::find(na.begin(), na.end(), b) != na.end()) return;
  na.push_back(b);
  nodes_[size_t(b)].neighbours.push_back(a);
}

int64_t TopologicalMap::edges() const {
  int64_t degree = 0;
  for (const TopologicalNode& n : nodes_) degree += int64_t(n.neighbours.size());
  return degree / 2;
}

std::vector<double> TopologicalMap::Dijkstra(int from, std::vector<int>* previous) const {
  std::vector<double> dist(nodes_.size(), std::numeric_limits<double>::infinity());
  previous->assign(nodes_.size(), -1);
  if (from < 0 || size_t(from) >= nodes_.size()) return dist;
  using Entry = std::pair<double, int>;
  std::priority_queue<Entry, std::vector<Entry>, std::greater<>> queue;
  dist[size_t(from)] = 0;
  queue.emplace(0.0, from);
  while (!queue.empty()) {
    const auto [d, i] = queue.top();
    queue.pop();
    if (d > dist[size_t(i)]) continue;
    for (int j : nodes_[size_t(i)].neighbours) {
      const double next = d + (nodes_[size_t(i)].position_m - nodes_[size_t(j)].position_m).norm();
      if (next < dist[size_t(j)]) {
        dist[size_t(j)] = next;
        (*previous)[size_t(j)] = i;
        queue.emplace(next, j);
      }
    }
  }
  return dist;
}

std::vector<double> TopologicalMap::Distances(int from) const {
  std::vector<int> previous;
  return Dijkstra(from, &previous);
}

std::vector<int> TopologicalMap::ShortestPath(int from, int to) const {
  std::vector<int> previous;
  const std::vector<double> dist = Dijkstra(from, &previous);
  if (to < 0 || size_t(to) >= nodes_.size() || !std::isfinite(dist[size_t(to)])) return {};
  std::vector<int> path;
  for (int i = to; i >= 0; i = previous[size_t(i)]) path.push_back(i);
  std::reverse(path.begin(), path.end());
  return path;
}

bool LineOfSight(const core::TiledOccupancyGrid& map, const Eigen::Vector2d& a,
                 const Eigen::Vector2d& b, float occupied_log_odds) {
  const double length = (b - a).norm();
  const double step = 0.5 * map.resolution_m();
  const int n = std::max(1, int(std::ceil(length / step)));
  for (int k = 0; k <= n; ++k) {
    const Eigen::Array2i c = map.CellOf(a + (b - a) * (double(k) / n));
    if (map.LogOdds(c.x(), c.y()) > occupied_log_odds) return false;
  }
  return true;
}

}  // namespace adit::exploration
