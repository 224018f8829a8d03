// The topological map of one particle (seed 001 §IV, docs/design.md "Exploration"): nodes are
// places the robot visited, edges the trajectory between them. It starts with a node at the
// first pose. A new node is added at the robot's pose x when it is farther than node_spacing_m
// (c = 2.5 m) from every node, or when none of the nodes is visible from x (seed 001 eq. 5);
// the new node gets an edge to the most recently visited node. Otherwise the robot is at the
// nearest visible node within node_spacing_m (when there is one): that node becomes the most
// recently visited one, with an edge from the one before ("edges between consecutive nodes"), so
// a loop the robot has physically closed is closed in the topological map too and no longer
// offers a shortcut. Visibility is the caller's: for the RBPF, a ray cast on that particle's
// map (LineOfSight). Distances in the graph are the sums of the traversed edges' lengths.
// Thread-safety: a value; one writer.
#pragma once

#include <cstdint>
#include <functional>
#include <vector>

#include <Eigen/Core>

namespace adit::core {
class TiledOccupancyGrid;
}  // namespace adit::core

namespace adit::exploration {

struct TopologicalNode {
  Eigen::Vector2d position_m = Eigen::Vector2d::Zero();
  int64_t created_step = 0;
  int64_t last_visit_step = 0;  // the last step the robot was at this node
  std::vector<int> neighbours;
};

class TopologicalMap {
 public:
  // Whether `to` can be seen from `from` (line of sight on the particle's map).
  using Visibility = std::function<bool(const Eigen::Vector2d& from, const Eigen::Vector2d& to)>;

  explicit TopologicalMap(double node_spacing_m = 2.5, double visibility_range_m = 8.0)
      : spacing_m_(node_spacing_m), range_m_(visibility_range_m) {}

  // The robot is at `position_m` at `step`. Returns true when a node was added.
  bool Update(const Eigen::Vector2d& position_m, int64_t step, const Visibility& visible);

  const std::vector<TopologicalNode>& nodes() const { return nodes_; }
  int current() const { return current_; }  // the most recently visited node (-1: empty)
  int64_t edges() const;

  // Graph distance (m) from `from` to every node; +inf where unreachable.
  std::vector<double> Distances(int from) const;
  // The shortest path from `from` to `to` as node indices (both included); empty if none.
  std::vector<int> ShortestPath(int from, int to) const;

 private:
  void Connect(int a, int b);
  std::vector<double> Dijkstra(int from, std::vector<int>* previous) const;

  double spacing_m_, range_m_;
  std::vector<TopologicalNode> nodes_;
  int current_ = -1;
};

// Line of sight from a to b on a particle's map: no cell on the segment (sampled every half
// cell) is occupied (log-odds above occupied_log_odds, p ≈ 0.65); unknown cells do not block.
bool LineOfSight(const core::TiledOccupancyGrid& map, const Eigen::Vector2d& a,
                 const Eigen::Vector2d& b, float occupied_log_odds = 0.62f);

}  // namespace adit::exploration
