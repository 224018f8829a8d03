// The hypothesis graph of the data association (data_association.h): its nodes, its edges (the
// fixed constraints and the hypotheses, each with the covariance the path search composes), and
// the hypotheses' records grouped into the levels of the search tree. Plain bookkeeping: nothing
// here touches the optimiser (estimate.h does).
// Thread-safety: none; owned by one DataAssociation.
#pragma once

#include <cstdint>
#include <map>
#include <unordered_map>
#include <unordered_set>
#include <vector>

#include <Eigen/Core>

#include "absl/status/statusor.h"
#include "backend/data_association/data_association.h"

namespace adit::backend::association {

// One edge of the graph as the path search sees it.
struct GraphEdge {
  int a = 0, b = 0;
  Constraint constraint;
  Eigen::Matrix3d vector_covariance;  // covariance of the measurement as an (x, y, θ) vector
  double weight = 0;                  // its trace: the path search's length
  bool active = false;
};

// Nodes (dense indices in the order they were added) and edges.
struct HypothesisGraph {
  // Registers a node; false when it is already present.
  bool AddNode(const core::SubmapId& id);
  // Appends an inactive edge for `c` (a fixed constraint or a hypothesis); its index. NotFound
  // for an unknown node, InvalidArgument for a self-loop, an information that is not SPD or a
  // measurement that is not finite, AlreadyExists for a known id.
  absl::StatusOr<int> AddEdge(const Constraint& c);
  // Forgets the edges `added` (a failed insertion): they stay in `edges`, inactive, unnamed.
  void Forget(const std::vector<int>& added);

  const GraphEdge& edge(const core::ConstraintId& id) const { return edges[edge_of.at(id)]; }

  std::unordered_map<core::SubmapId, int> node_index;
  std::vector<core::SubmapId> node_ids;
  std::vector<std::vector<int>> adjacency;  // edge indices per node
  std::unordered_set<int> fixed_nodes;      // held by the optimiser: never moved by a local step
  std::vector<GraphEdge> edges;
  std::unordered_map<core::ConstraintId, int> edge_of;  // hypotheses and fixed constraints
  std::vector<int> cross_robot_edges;                   // edges between two robots' nodes (joins)
  int64_t active_edges = 0;
  // The fixed constraints as the owner sees them, by id: those acting (status kActive), those
  // removed (kRejected) and those kept without ever acting (DataAssociation::KeepConstraint).
  std::map<core::ConstraintId, Constraint> fixed;
};

// The hypotheses and the levels of the search tree (one per group of alternatives).
struct Hypotheses {
  // Opens a new level, rejected until one of its hypotheses is accepted.
  void AddLevel(AssociationStats* stats);
  // Records a hypothesis of level `r.level` (which must exist) as rejected.
  void Add(HypothesisRecord r, AssociationStats* stats);
  // Status bookkeeping of a hypothesis (its edge must already be (de)activated).
  void SetActive(HypothesisRecord& r, bool active, AssociationStats* stats);

  std::map<core::ConstraintId, HypothesisRecord> records;
  std::vector<int> level_active;  // active hypotheses per level
  int64_t rejected_levels = 0;
  double ll_sum = 0;  // Σ log-likelihood of active hypotheses
  std::map<int64_t, std::vector<core::ConstraintId>> level_members;
  std::unordered_map<core::SubmapId, std::vector<core::ConstraintId>> by_to;  // hypotheses by `to`
};

// The rotation of a pose as a block acting on (x, y, θ) vectors.
Eigen::Matrix3d RotationBlock(double theta);
// The whitened squared error eᵀΩe of constraint `c` between poses `a` and `b`.
double Residual(const core::Pose2& a, const core::Pose2& b, const Constraint& c);
// The Jacobian of the inverse z⁻¹ with respect to z (as (x, y, θ) vectors).
Eigen::Matrix3d InverseJacobian(const core::Pose2& z);

}  // namespace adit::backend::association
