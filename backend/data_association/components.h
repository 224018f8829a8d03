// Components of the hypothesis graph and the joins between them. Robots start with unrelated
// frames; an active edge between two robots' nodes puts them in one component. Components are
// kept at robot granularity (a robot's nodes are always tied by its sequential constraints), and
// the smallest robot id of a component is its root (the optimiser's gauge).
// Thread-safety: none; owned by one DataAssociation.
#pragma once

#include <cstdint>
#include <map>
#include <vector>

#include "absl/status/status.h"
#include "backend/data_association/estimate.h"

namespace adit::backend::association {

struct Components {
  Components(const HypothesisGraph& g, Estimate& e, AssociationStats& s)
      : graph(g), estimate(e), stats(s) {}

  // Robot → the smallest robot id joined to it by active edges (those of `without`, sorted ids,
  // left out).
  std::map<int32_t, int32_t> RobotRoots(const std::vector<core::ConstraintId>* without = nullptr) const;
  static int32_t RootOf(const std::map<int32_t, int32_t>& roots, int32_t robot) {
    const auto it = roots.find(robot);
    return it == roots.end() ? robot : it->second;
  }
  bool SameComponent(int node_a, int node_b) const;

  // Activates an edge that joins two components: the component without the smaller root (its
  // frame is about to give way: the optimiser's gauge is the smallest id) is first moved rigidly
  // so that the edge holds exactly. Within a component every residual is unchanged, so the join
  // costs no χ² and the solve starts at the joined optimum. A component holding a fixed node is
  // not moved. Any other edge is simply activated.
  absl::Status ActivateJoining(int edge);

  const HypothesisGraph& graph;
  Estimate& estimate;
  AssociationStats& stats;
};

}  // namespace adit::backend::association
