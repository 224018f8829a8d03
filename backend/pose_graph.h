// The pose graph as plain data (Groundhog §3's constraint graph; GTSAM-style separation of the
// graph from the optimiser): nodes keyed by SubmapId with their pose estimates (map_from_submap),
// relative-pose constraints with ids, types and status, fixed nodes, connected components, and
// g2o's objective χ² = Σ eᵀΩe with e = t2v(Z_ij⁻¹·(X_i⁻¹·X_j)) over active constraints.
// A g2o/TORO vertex id v maps to SubmapId{0, v}.
// Thread-safety: plain value type.
#pragma once

#include <cstdint>
#include <map>
#include <vector>

#include <Eigen/Core>

#include "absl/status/statusor.h"
#include "backend/types/map_snapshot.h"
#include "core/g2o_io.h"
#include "core/ids.h"
#include "core/pose2.h"

namespace adit::backend {

struct PoseGraphNode {
  core::Pose2 pose;         // current estimate, map_from_submap
  bool has_pose = false;    // false for nodes of an edge-only file before initialisation
  bool fixed = false;       // held constant by the optimiser
};

struct PoseGraph {
  std::map<core::SubmapId, PoseGraphNode> nodes;
  std::vector<Constraint> constraints;

  // Nodes of each connected component over active constraints; components in order of their
  // smallest node, nodes in id order. Isolated nodes are components of their own.
  std::vector<std::vector<core::SubmapId>> ConnectedComponents() const;

  // Current poses of all nodes that have one.
  std::map<core::SubmapId, core::Pose2> Poses() const;

  // Σ eᵀΩe over active constraints at `poses` (every endpoint must be present).
  double Chi2(const std::map<core::SubmapId, core::Pose2>& poses) const;
  double Chi2() const { return Chi2(Poses()); }
};

// g2o's error of a constraint at poses (from, to): t2v(Z⁻¹·(X_from⁻¹·X_to)), angle wrapped.
Eigen::Vector3d ConstraintError(const core::Pose2& map_from_a, const core::Pose2& map_from_b,
                                const core::Pose2& a_from_b_measured);

// Nodes = every vertex and edge endpoint; poses from the file's vertices where present;
// FIX ids become fixed nodes; constraint i gets id i, type sequential when |from - to| = 1 and
// loop closure otherwise, status active. InvalidArgument when a FIX id is not a node.
absl::StatusOr<PoseGraph> PoseGraphFromFile(const core::PoseGraphFile& file);

// Back to file form (robot r's index i becomes vertex id i when there is one robot;
// with several robots, vertex ids are assigned densely in SubmapId order). Only active
// constraints are written unless `include_inactive`.
core::PoseGraphFile PoseGraphToFile(const PoseGraph& graph, bool include_inactive = false);

}  // namespace adit::backend
