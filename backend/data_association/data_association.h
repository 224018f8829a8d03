// Lazy data association over loop-closure hypotheses (Groundhog §4, Hähnel et al. 2003 "Towards
// lazy data association in SLAM"), the server's decision maker for which loop closures are real.
//
// The tree: one level per decision (one hypothesis group: the alignments a, b, ... proposed for one
// pair of submaps, or one edge of a g2o file), children "reject" and "accept alignment k". A leaf's
// score is the map's log-likelihood under its decisions:
//     score = −½ χ²(optimised) + Σ_accepted matching log-likelihood − reject_cost · #rejected
// (matching log-likelihoods are relative to the best alignment of their group, so ≤ 0).
//
// Greedy step (every new level): each child is scored, cheaply when bounds decide it:
//   * an UPPER bound on the accept cost ½Δχ²: the new optimum is at most the current cost plus the
//     hypothesis' whitened residual at the current estimate, eᵀΩe, plus the slack the estimate has
//     accumulated since the last solve (exact, not linearised);
//   * a LOWER bound (linearised): Δχ² ≥ eᵀ(B C Bᵀ + Ω⁻¹)⁻¹e, where C is the covariance of the
//     relative pose composed along the cheapest path of active constraints between the two nodes
//     (a path uses a subset of the graph's information, so C ≥ the true marginal covariance);
//   * otherwise exactly: add the constraint to the persistent problem and re-optimise warm with
//     bounded iterations (one Ceres problem; constraints added and removed, never rebuilt).
// The locally best child is followed.
//
// Backtracking: a hypothesis that passed the lower bound but whose exact accept cost exceeded the
// reject cost is a CONFLICT: it looked consistent but the current decisions contradict it. Its
// SUSPECTS are the accepted hypotheses whose residual rose most when it was tried. Each frontier
// node (the "reject" sibling of an accepted suspect, alone or together with the conflict's other
// suspects) gets an optimistic score: the current leaf's, plus the reject cost saved on every later
// conflict it would resolve, minus its own step-cost gap. Raw partial-path scores (Groundhog's
// frontier as written) are always above a deeper leaf's, since every decision only adds cost; the
// carried score expands only the nodes that could beat the leaf. Frontier nodes whose optimistic
// score beats the leaf are expanded best first: the suspects rejected, the conflicts re-tried,
// re-optimised warm; the new leaf is kept when its exact score is higher, else the problem is put
// back exactly. Work per update is bounded (expansions, solves, seconds) and a cut is reported.
//
// Ownership: this class owns the hypothesis graph, i.e. its nodes and every edge: the fixed
// constraints (sequential ones, priors, an operator's, also those that no longer or never act)
// and the hypotheses with their decisions. A map builder (backend/map_builder.h) owns the
// submaps, the ids and the snapshots: per step it calls in once (AddNode with the submap's
// sequential constraint; Decide with the proposals of its searches; Settle / NoteSolved around
// its solve) and reads the graph back (fixed_constraints(), hypotheses(), stats()) for its
// snapshot. Nothing flows from the map builder's copy back into the search: it has none.
//
// The parts, one concern per file in backend/data_association/:
//   hypothesis_graph.h  nodes, edges (fixed and hypothesis constraints), records and levels;
//   estimate.h          the persistent problem: activation, solves, χ², slack, variance factor;
//   components.h        components of robots with unrelated frames, and the χ²-free join;
//   bounds.h            the lower and upper bounds of an accept cost, and local windows;
//   support.h           the levels waiting for support (a consistent partner or a tighter map);
//   tree_search.h       the greedy step of one level (bounds, local solve, exact evaluation);
//   backtracking.h      conflicts, frontier candidates and their best-first expansion;
//   clusters.h          the group judgement: clusters of accepted hypotheses tested as a whole;
//   joins.h             joins as revisable hypotheses: contradicted joins judged as a whole,
//                       split, and re-joined elsewhere.
//
// Thread-safety: none; one owner thread (the server's graph worker).
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <unordered_map>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "backend/types/map_snapshot.h"
#include "backend/optimizer.h"

namespace adit::core {
template <typename T>
class OptionTable;
}  // namespace adit::core

namespace adit::backend {

struct DataAssociationOptions {
  // −log prior of rejecting a hypothesis, in log-likelihood units: a hypothesis is accepted when
  // ½Δχ²/σ̂² − matching log-likelihood is below it (σ̂²: the graph's variance factor, below).
  // 25 = ½·50: measured on manhattan, the first closure of a loop costs up to ≈ 20 in these units
  // (its covariances are optimistic), while a 3-dof residual of χ² 50 has probability ~1e-10
  // under the hypothesis' own covariance; 20 rejected true closures on manhattan, 30 let false
  // ones through on intel (bench/data_association_bench).
  double reject_cost = 25.0;
  // Reject without a solve when the linearised lower bound of ½Δχ² exceeds reject_cost by this
  // factor (the bound is linearised at an estimate that may not be the optimum: keep a margin).
  double prune_factor = 2.0;
  // Iterations of each warm, bounded re-optimisation inside the search.
  int solve_max_iterations = 10;
  double solve_function_tolerance = 1e-6;
  // Per update (one Decide call): frontier expansions, re-optimisations and wall time. The greedy
  // decisions themselves are always made; the bounds cut only backtracking.
  int max_expansions_per_update = 8;
  int max_solves_per_update = 60;
  double max_seconds_per_update = 2.0;
  bool backtracking = true;
  // Suspects kept per conflict (accepted hypotheses whose whitened χ² rose most when it was tried)
  // and the least rise, in χ² units, that makes one a suspect.
  int suspects_per_conflict = 4;
  double suspect_min_rise = 4.0;
  // Support before commitment. A hypothesis is checked by the map when the map predicts its
  // relative pose well: the χ² gate's volume under the map's uncertainty plus the hypothesis'
  // own is at most `verified_inflation` times the volume under its own covariance alone. A
  // hypothesis the map cannot check (the first closure of a long loop, where a false "same
  // place" fits as well as a true one) waits as a candidate until a consistent partner arrives:
  // another hypothesis between the same two stretches of trajectory (both ends within
  // `partner_window` nodes) whose cycle with it closes (χ² below `partner_chi2`, 3 dof).
  bool require_support = true;
  double verified_inflation = 10.0;
  int partner_window = 20;
  double partner_chi2 = 16.27;
  // Costs in the graph's own noise scale: χ² divided by the variance factor estimated from the
  // accepted graph, with a prior of `scale_prior_dof` degrees of freedom at scale 1.
  bool estimate_scale = true;
  double scale_prior_dof = 30.0;
  // Group judgement at the end of a batch (DecideWaiting; clusters.h): clusters of accepted
  // hypotheses between the same stretches (both ends within `partner_window` nodes) whose joint
  // leave-out χ² exceeds the gate reject_cost + ½χ²_{3(n−1)}(cluster_p) are rejected as a whole.
  // Tested when their own residual reaches cluster_screen × 3n, within cluster_max_tests solves.
  // Off by default (and so in the server); bench/data_association_bench turns it on.
  bool judge_clusters = false;
  double cluster_p = 0.999;
  double cluster_screen = 1.0;
  int cluster_max_tests = 200;
  // Joins stay revisable (joins.h): after a solve, a join (the accepted inter-robot hypotheses
  // between two robots) with at least `join_min_violations` members whose whitened χ² passes
  // `join_gate_chi2` (χ²₃(0.999)) is judged as a whole against cluster_p's group gate; a revised
  // join's members are rejected (the components split), and the other rejected inter-robot
  // hypotheses between the two components re-join them elsewhere when at least
  // `rejoin_min_matches` of them fit together.
  bool revise_joins = true;
  double join_gate_chi2 = 16.27;
  int join_min_violations = 2;
  int rejoin_min_matches = 3;
  // The path search for the lower bound gives up (no pruning) after settling this many nodes.
  int path_search_max_nodes = 50000;
  SolveOptions::SparseLibrary sparse_library = SolveOptions::SparseLibrary::kEigen;

  // InvalidArgument naming the first bad field (data_association_options.cc).
  absl::Status Validate() const;
};

// The table of the keys, units, ranges and explanations (core/options_table.h).
const core::OptionTable<DataAssociationOptions>& DataAssociationOptionsTable();

// A proposed alignment. The constraint's id must be fresh; its status is ignored.
struct Hypothesis {
  Constraint constraint;
  double log_likelihood = 0;  // matching log-likelihood relative to the group's best (≤ 0)
};

// What the search knows about one hypothesis.
struct HypothesisRecord {
  Constraint constraint;    // status: kActive (accepted), kRejected, kCandidate (undecided)
  int64_t level = -1;       // its decision's level in the tree (groups share one)
  double log_likelihood = 0;
  double accept_cost = 0;   // ½Δχ² − log-likelihood at its last evaluation (bound or exact)
  bool cost_exact = false;  // accept_cost came from a re-optimisation, not a bound
  bool conflict = false;    // passed the lower bound but was rejected by the exact evaluation
  bool verified = false;    // the map could check it, or it had a consistent partner
};

struct DecideReport {
  int levels = 0;
  int accepted = 0;
  int rejected = 0;
  int solves = 0;
  int expansions = 0;
  int switches = 0;
  bool bound_cut = false;
  bool changed_active_set = false;  // some constraint was added to or removed from the problem
  double seconds = 0;
};

class DataAssociation {
 public:
  // `optimizer` holds the map's problem; the search adds and removes hypotheses in it. Nodes and
  // always-active constraints (sequential, priors) go through AddNode / AddFixedConstraint so the
  // search knows the graph.
  DataAssociation(Optimizer* optimizer, const DataAssociationOptions& options = {});
  ~DataAssociation();
  DataAssociation(const DataAssociation&) = delete;
  DataAssociation& operator=(const DataAssociation&) = delete;

  void AddNode(const core::SubmapId& id, const core::Pose2& map_from_node);
  // A node with its sequential constraint (the link to its predecessor): AddNode, then
  // AddFixedConstraint(sequential), with its errors.
  absl::Status AddNode(const core::SubmapId& id, const core::Pose2& map_from_node,
                       const Constraint& sequential);
  // Holds a node fixed in the optimiser; the search's local steps never move it either.
  absl::Status SetFixed(const core::SubmapId& id, bool fixed);
  // Always active (never a hypothesis). Errors of Optimizer::AddConstraint. One between two
  // components joins them (the one without the smaller root moved rigidly onto it).
  absl::Status AddFixedConstraint(const Constraint& constraint);
  // Records a constraint that never acts (an operator's stored with another status than
  // kActive) so that fixed_constraints() lists it; nothing when its id is already recorded.
  void KeepConstraint(const Constraint& constraint);
  // Stops a fixed constraint acting (an operator's removal); it stays in fixed_constraints() as
  // kRejected. NotFound for unknown ids.
  absl::Status RemoveFixedConstraint(const core::ConstraintId& id);

  // New levels, one per group (a group's hypotheses are alternative alignments of one pair),
  // decided greedily in order, then backtracking within the work bounds.
  absl::StatusOr<DecideReport> Decide(std::vector<std::vector<Hypothesis>> groups);

  // Decides every hypothesis still waiting for support as if it had it (the end of a batch, or an
  // operator's full optimisation: the map is as tight as it will get, so its χ² test is the
  // strongest available), then backtracks.
  absl::StatusOr<DecideReport> DecideWaiting();

  // Restores a decided hypothesis (from storage) without searching: active ones join the problem.
  absl::Status Restore(const HypothesisRecord& record);

  // Re-optimises when the estimate is not at the optimum of the active set (after decisions taken
  // by bounds, or restores); `max_iterations` bounds it.
  absl::Status Settle(int max_iterations);
  bool settled() const;
  // Behind a backlog of submaps (the graph worker's): before exact evaluations, a level's
  // likeliest alternative is tried by a solve over the `nodes` nearest its ends (the rest held),
  // which accepts it when its bound proves the accept (and otherwise changes nothing), so a
  // revisit costs a solve of its neighbourhood instead of one or two of the whole graph. 0
  // (the default) turns it off.
  void set_local_solve_nodes(int nodes);
  // The owner solved the problem itself (the map builder's bounded solve of the same active
  // set), ending at `final_chi2`: the estimate is that solve's, settled when it converged.
  void NoteSolved(double final_chi2, bool converged);

  const std::map<core::ConstraintId, HypothesisRecord>& hypotheses() const;
  // Every fixed constraint added or kept, by id, with its status (kActive while it acts).
  const std::map<core::ConstraintId, Constraint>& fixed_constraints() const;
  const AssociationStats& stats() const;
  // An operator's (or a restore's) decision over the search: the hypothesis becomes active or
  // rejected as asked. NotFound for unknown ids.
  absl::Status Override(const core::ConstraintId& id, bool active);
  // −½χ² + Σ ll − reject_cost · #rejected at the current estimate.
  double LeafScore() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace adit::backend
