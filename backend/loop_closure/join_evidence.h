// The evidence a join of two components needs (internal to backend/loop_closure; issue 28 item
// 1): several inter-robot matches at distinct places that agree with each other through each
// component's own chain, within their covariances, and that together fix both directions of the
// plane. The join search (join_search.h) keeps its verified inter-robot matches pending here and
// proposes them only once they are corroborated.
//
// Pairwise consistency (PCM, Mangelson et al., ICRA 2018): matches i and j between components A
// and B, each z = a_from_b (from a submap a of A to a submap b of B) with covariance Σ_z, and the
// chains c_A = a_i⁻¹·a_j, c_B = b_i⁻¹·b_j of the current estimate, close the cycle
//   e = z_i⁻¹ · c_A · z_j · c_B⁻¹  (identity when both matches and both chains are right).
// Its covariance is J·diag(Σ_zi, Σ_cA, Σ_zj, Σ_cB)·Jᵀ, J the Jacobian of e in the four poses
// (numerical, central differences, perturbations composed on the right); a chain over a path of
// d metres has the covariance of a random walk, diag(t·d, t·d, r·d) + diag(t0, t0, r0). They are
// consistent when the χ² of e (3 dof) is within `consistency_chi2`.
// The join's group is a maximum clique of the consistency graph (exact branch and bound; the
// pending matches of a pair of components are bounded). Its support is the largest subset of the
// clique whose matches are pairwise at distinct places on both sides (≥ distinct_m apart: along
// the trajectory for two submaps of one robot, in the plane for two robots), greedily by score.
// Structure: a match constrains both directions when the translational block of its information
// (Σ_z⁻¹, turned into A's frame) has eigenvalues λ_min / λ_max ≥ min_structure_ratio; a group does when one of
// its matches does, or when the sum of its matches' normalised blocks does (corridors at an angle).
// The join display (issue 28 item 2): SummarizeJoins reads each robot pair's inter-robot
// hypotheses out of a snapshot: their state, count, spread along each trajectory and structure.
// Thread-safety: pure functions.
#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "backend/types/constraint.h"
#include "core/pose2.h"

namespace adit::backend {

struct JoinSearchOptions;
struct MapSnapshot;

// One side's chain between the ends of two matches: the relative pose in the estimate and the
// length of the path it spans (m).
struct JoinChain {
  core::Pose2 from_to;
  double path_m = 0;
};

// One pending inter-robot match, oriented from component A to component B.
struct JoinMatch {
  core::Pose2 a_from_b;
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Identity();
  // The heading in A's frame of the frame Σ is in (z's right perturbation: the B submap's frame,
  // as the optimiser's residual e = t2v(Z⁻¹·X_a⁻¹·X_b)); it turns the structure into A's frame.
  double b_heading_in_a = 0;
};

// The match of constraint `c` (between two robots) oriented from robot `a_robot`'s submap to the
// other's: a_from_b, its covariance carried into the B submap's frame (z⁻¹'s, through the
// adjoint, when `c` runs from B to A), and b_heading_in_a from `map_from_a`, the A submap's pose.
JoinMatch OrientedJoinMatch(const Constraint& c, int32_t a_robot, const core::Pose2& map_from_a);

// The covariance of a chain over `path_m` metres (see the header).
Eigen::Matrix3d JoinChainCovariance(const JoinSearchOptions& o, double path_m);

// χ² (3 dof) of the cycle of matches i and j through the chains (see the header).
double JoinCycleChi2(const JoinSearchOptions& o, const JoinMatch& i, const JoinMatch& j,
                     const JoinChain& chain_a, const JoinChain& chain_b);

// A maximum clique of the undirected graph `adjacent` (symmetric, n × n; the diagonal ignored),
// in increasing vertex order; ties go to the clique found first (lexicographically smallest).
std::vector<int> MaximumClique(const std::vector<std::vector<bool>>& adjacent);

// λ_min / λ_max of the translational information of `matches` (one match, or their normalised
// sum when several), in A's frame; 0 when degenerate.
double JoinStructureRatio(const std::vector<JoinMatch>& matches);

// Whether `group` constrains both directions (see the header).
bool JoinGroupHasStructure(const JoinSearchOptions& o, const std::vector<JoinMatch>& group);

// One robot pair's join as the snapshot shows it, from the inter-robot hypotheses between them
// (and an operator's inter-robot constraints); the decisions are constraint statuses, so a
// restored map shows the same. State: kAccepted while some inter-robot hypothesis between the
// two robots acts (its matches: the active ones); else kPending while some wait as candidates
// (the join rule's partner, data_association.h); else kRevised when the robots are in different
// components and their matches are rejected (the search accepted the join once and revised it:
// a join's matches are never rejected before it is accepted). Pairs joined only through other
// robots, with only rejected matches between them, are not listed.
enum class JoinState { kPending = 1, kAccepted = 2, kRevised = 3 };
const char* ToString(JoinState state);

struct JoinSummary {
  int32_t robot_a = 0, robot_b = 0;  // robot_a < robot_b
  int32_t component_a = 0, component_b = 0;
  JoinState state = JoinState::kPending;
  int matches = 0;          // the hypotheses of the state (one per constraint)
  double spread_a_m = 0;    // the path length along robot_a's trajectory between its outermost matches
  double spread_b_m = 0;
  double structure_ratio = 0;  // JoinStructureRatio of the matches (λ_min / λ_max)
};

// Every robot pair's join, by (robot_a, robot_b).
std::vector<JoinSummary> SummarizeJoins(const MapSnapshot& snapshot);

}  // namespace adit::backend
