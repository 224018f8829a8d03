#include "backend/pose_graph.h"

#include <numeric>

#include "absl/strings/str_cat.h"

namespace adit::backend {
namespace {

int Find(std::vector<int>& parent, int i) {
  while (parent[i] != i) {
    parent[i] = parent[parent[i]];
    i = parent[i];
  }
  return i;
}

}  // namespace

Eigen::Vector3d ConstraintError(const core::Pose2& a, const core::Pose2& b, const core::Pose2& z) {
  // e_t = R_zᵀ (R_aᵀ (t_b − t_a) − t_z), e_θ = wrap(θ_b − θ_a − θ_z)
  const double ca = std::cos(a.theta()), sa = std::sin(a.theta());
  const double dx = b.x() - a.x(), dy = b.y() - a.y();
  const double lx = ca * dx + sa * dy - z.x();
  const double ly = -sa * dx + ca * dy - z.y();
  const double cz = std::cos(z.theta()), sz = std::sin(z.theta());
  return {cz * lx + sz * ly, -sz * lx + cz * ly,
          core::NormalizeAngle(b.theta() - a.theta() - z.theta())};
}

std::vector<std::vector<core::SubmapId>> PoseGraph::ConnectedComponents() const {
  std::map<core::SubmapId, int> index;
  std::vector<core::SubmapId> ids;
  ids.reserve(nodes.size());
  for (const auto& [id, node] : nodes) {
    index.emplace(id, static_cast<int>(ids.size()));
    ids.push_back(id);
  }
  std::vector<int> parent(ids.size());
  std::iota(parent.begin(), parent.end(), 0);
  for (const Constraint& c : constraints) {
    if (c.status != ConstraintStatus::kActive) continue;
    const auto a = index.find(c.from), b = index.find(c.to);
    if (a == index.end() || b == index.end()) continue;
    const int ra = Find(parent, a->second), rb = Find(parent, b->second);
    if (ra != rb) parent[std::max(ra, rb)] = std::min(ra, rb);  // root = smallest index
  }
  std::vector<std::vector<core::SubmapId>> components;
  std::vector<int> component_of_root(ids.size(), -1);
  for (size_t i = 0; i < ids.size(); ++i) {
    const int root = Find(parent, static_cast<int>(i));
    if (component_of_root[root] < 0) {
      component_of_root[root] = static_cast<int>(components.size());
      components.emplace_back();
    }
    components[component_of_root[root]].push_back(ids[i]);
  }
  return components;
}

std::map<core::SubmapId, core::Pose2> PoseGraph::Poses() const {
  std::map<core::SubmapId, core::Pose2> poses;
  for (const auto& [id, node] : nodes) {
    if (node.has_pose) poses.emplace_hint(poses.end(), id, node.pose);
  }
  return poses;
}

double PoseGraph::Chi2(const std::map<core::SubmapId, core::Pose2>& poses) const {
  double chi2 = 0;
  for (const Constraint& c : constraints) {
    if (c.status != ConstraintStatus::kActive) continue;
    const auto a = poses.find(c.from), b = poses.find(c.to);
    if (a == poses.end() || b == poses.end()) continue;
    const Eigen::Vector3d e = ConstraintError(a->second, b->second, c.from_to);
    chi2 += e.dot(c.information * e);
  }
  return chi2;
}

absl::StatusOr<PoseGraph> PoseGraphFromFile(const core::PoseGraphFile& file) {
  PoseGraph graph;
  for (const auto& [id, pose] : file.vertices) {
    PoseGraphNode& node = graph.nodes[core::SubmapId{0, id}];
    node.pose = pose;
    node.has_pose = true;
  }
  graph.constraints.reserve(file.edges.size());
  int64_t next_id = 0;
  for (const core::PoseGraphFile::Edge& e : file.edges) {
    graph.nodes.try_emplace(core::SubmapId{0, e.from});
    graph.nodes.try_emplace(core::SubmapId{0, e.to});
    Constraint c;
    c.id = core::ConstraintId{next_id++};
    c.from = core::SubmapId{0, e.from};
    c.to = core::SubmapId{0, e.to};
    c.from_to = e.measurement;
    c.information = e.information;
    c.type = (e.to - e.from == 1 || e.from - e.to == 1) ? ConstraintType::kSequential
                                                        : ConstraintType::kLoopClosure;
    c.status = ConstraintStatus::kActive;
    graph.constraints.push_back(c);
  }
  for (int64_t id : file.fixed) {
    const auto it = graph.nodes.find(core::SubmapId{0, id});
    if (it == graph.nodes.end()) {
      return absl::InvalidArgumentError(absl::StrCat("FIX ", id, ": no such vertex"));
    }
    it->second.fixed = true;
  }
  return graph;
}

core::PoseGraphFile PoseGraphToFile(const PoseGraph& graph, bool include_inactive) {
  core::PoseGraphFile file;
  bool single_robot = true;
  for (const auto& [id, node] : graph.nodes) {
    if (id.robot != graph.nodes.begin()->first.robot) single_robot = false;
  }
  std::map<core::SubmapId, int64_t> vertex_id;
  int64_t next = 0;
  for (const auto& [id, node] : graph.nodes) {
    const int64_t v = single_robot ? id.index : next++;
    vertex_id.emplace(id, v);
    if (node.has_pose) file.vertices.emplace(v, node.pose);
    if (node.fixed) file.fixed.insert(v);
  }
  for (const Constraint& c : graph.constraints) {
    if (!include_inactive && c.status != ConstraintStatus::kActive) continue;
    const auto a = vertex_id.find(c.from), b = vertex_id.find(c.to);
    if (a == vertex_id.end() || b == vertex_id.end()) continue;
    file.edges.push_back({a->second, b->second, c.from_to, c.information});
  }
  return file;
}

}  // namespace adit::backend
