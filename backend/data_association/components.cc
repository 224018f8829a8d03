#include "backend/data_association/components.h"

#include <algorithm>

namespace adit::backend::association {

std::map<int32_t, int32_t> Components::RobotRoots(const std::vector<core::ConstraintId>* without) const {
  std::map<int32_t, int32_t> parent;
  const auto find = [&](int32_t r) {
    auto it = parent.try_emplace(r, r).first;
    while (it->second != r) {
      r = it->second;
      it = parent.try_emplace(r, r).first;
    }
    return r;
  };
  for (int ei : graph.cross_robot_edges) {
    const GraphEdge& e = graph.edges[ei];
    if (!e.active ||
        (without != nullptr && std::binary_search(without->begin(), without->end(), e.constraint.id))) {
      continue;
    }
    const int32_t a = find(graph.node_ids[e.a].robot), b = find(graph.node_ids[e.b].robot);
    if (a != b) parent[std::max(a, b)] = std::min(a, b);
  }
  for (auto& [robot, root] : parent) root = find(robot);
  return parent;
}

bool Components::SameComponent(int node_a, int node_b) const {
  const int32_t ra = graph.node_ids[node_a].robot, rb = graph.node_ids[node_b].robot;
  if (ra == rb) return true;
  const std::map<int32_t, int32_t> roots = RobotRoots();
  return RootOf(roots, ra) == RootOf(roots, rb);
}

absl::Status Components::ActivateJoining(int edge) {
  const GraphEdge& e = graph.edges[edge];
  const std::vector<core::SubmapId>& node_ids = graph.node_ids;
  const int32_t robot_a = node_ids[e.a].robot, robot_b = node_ids[e.b].robot;
  if (!e.active && robot_a != robot_b) {
    const std::map<int32_t, int32_t> roots = RobotRoots();
    const int32_t root_a = RootOf(roots, robot_a), root_b = RootOf(roots, robot_b);
    if (root_a != root_b) {
      const auto holds_fixed = [&](int32_t r) {
        return std::any_of(graph.fixed_nodes.begin(), graph.fixed_nodes.end(),
                           [&](int n) { return RootOf(roots, node_ids[n].robot) == r; });
      };
      const bool fixed_a = holds_fixed(root_a), fixed_b = holds_fixed(root_b);
      const bool move_b = fixed_b ? false : (fixed_a || root_b > root_a);
      if (!(move_b ? fixed_b : fixed_a)) {
        const int32_t moving = move_b ? root_b : root_a;
        const core::Pose2& z = e.constraint.from_to;  // x_b = x_a · z
        const core::Pose2 t =
            move_b ? estimate.Pose(e.a) * z * estimate.Pose(e.b).inverse()
                   : estimate.Pose(e.b) * z.inverse() * estimate.Pose(e.a).inverse();
        for (size_t n = 0; n < node_ids.size(); ++n) {
          if (RootOf(roots, node_ids[n].robot) == moving) {
            estimate.optimizer->SetPose(node_ids[n], t * estimate.Pose(int(n)));
          }
        }
        ++stats.joins;
      }
    }
  }
  return estimate.Activate(edge);
}

}  // namespace adit::backend::association
