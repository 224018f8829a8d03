// The server-side map builder: owns the pose graph of every robot's submaps, adds each new
// submap with its sequential constraint (information = covariance⁻¹), asks the optional
// ConstraintFinder for loop-closure / inter-robot proposals, re-optimises incrementally over one
// persistent CeresOptimizer, and publishes immutable MapSnapshots.
//
// Which proposals become constraints is decided by the lazy data-association search
// (backend/data_association/data_association.h): the proposals of one pair of submaps are one
// level of its tree (reject, alignment a, b, ...); the search may later revise earlier decisions
// (backtracking).
// One owner for the graph: the search owns the nodes and every edge (sequential, operator's and
// hypothesis constraints, with their status), since it must see each of them to decide; the map
// builder owns the submaps, the ids, the finder and the snapshots, keeps no copy of the graph,
// and per step calls the search once (a new submap: AddNode with its sequential constraint,
// then Decide with the finder's proposals; an operator's constraint: AddFixedConstraint or
// KeepConstraint; a removal: RemoveFixedConstraint or Override) and reads it back for the
// snapshot (Fill). So data walks one way: submap → map builder → search → snapshot.
// Incremental policy (bounded work per update): a new node at the end of a chain with only its
// sequential constraint does not move the optimum, so without new loop closures the update is
// O(1) in the optimiser (pose = previous optimised pose ∘ relative pose, no solve). When the
// search changed the active set without re-optimising, or the previous bounded solve did not
// converge, the optimiser runs warm with at most `update_max_iterations` Levenberg-Marquardt steps.
// Optimize() is a full solve. Every mutation goes through one commit path: apply the batch,
// solve (bounded or full), fill and publish one snapshot; when the solve fails the poses are put
// back to those before it, so the published snapshot always shows the problem as it is. Each robot's first submap starts a new connected component whose
// gauge is fixed at that submap, until an inter-robot constraint joins it to another.
// Per-update wall time, optimiser time and iterations are in MapSnapshot::stats.
// Thread-safety: AddSubmap / AddConstraint / RemoveConstraint / Optimize /
// SetConstraintFinder are called only by the server's single graph worker thread; snapshot()
// may be called from any thread at any time.
#pragma once

#include <atomic>
#include <chrono>
#include <vector>
#include <memory>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "backend/constraint_finder.h"
#include "backend/data_association/data_association.h"
#include "backend/types/map_snapshot.h"
#include "backend/optimizer.h"

namespace adit::backend {

inline DataAssociationOptions ServerAssociationDefaults() {
  DataAssociationOptions o;
  o.require_support = false;
  o.estimate_scale = false;
  return o;
}

struct MapBuilderOptions {
  bool optimize = true;            // false: chain submaps by their relative poses only
  bool search_loop_closures = true;
  // LM steps per incremental update (warm start); Optimize() uses full_max_iterations.
  int update_max_iterations = 10;
  int full_max_iterations = 100;
  // The search deciding which proposals are real (accepted ones act with their plain χ²: the
  // search's score is the map's likelihood, so no robust loss blurs it). The server's proposals
  // are already verified by the matcher (score, overlap, ambiguity, support of the global
  // search), so by default the search neither waits for a partner nor rescales χ² by the graph's
  // variance factor: measured on intel, aces and fr079 (bench/slam_bench), support cost fr079
  // 2.4 % (0.0454 → 0.0466 m) and the variance factor cost aces 2× (the scan matcher's
  // covariances are conservative, σ̂² ≈ 0.1, so it makes the test ten times stricter).
  DataAssociationOptions association = ServerAssociationDefaults();
  // After robots join, their older submaps are searched again against the other robots' submaps
  // of the joined component (ConstraintFinder::FindJoinedConstraints: their frames were
  // unrelated when they arrived): this many per AddSubmap; Optimize() does all that remain.
  int rematch_per_update = 2;
  // The graph worker defers the bounded solve (AddSubmap's defer_solve) while submaps of other
  // robots wait in its queue behind the one it adds, for at most this many submaps in a row
  // (0 = never: one solve per submap). It changes nothing while the worker keeps up, nor for a
  // lone robot (whose map then does not depend on the machine's speed).
  int max_deferred_solves = 8;
  // Behind the same backlog (a deferred update) the data association first tries a level's
  // likeliest alternative by a solve over this many nodes nearest its ends, the rest of the graph
  // held (DataAssociation::set_local_solve_nodes; 0 = never): an accept it proves costs a solve
  // of the neighbourhood instead of one or two over the whole graph. A lone robot never uses it.
  int backlog_local_solve_nodes = 200;

  // InvalidArgument naming the first bad field, nested ones by path ("association.reject_cost").
  absl::Status Validate() const;
};

// The table of the keys, units, ranges and explanations (core/options_table.h).
const core::OptionTable<MapBuilderOptions>& MapBuilderOptionsTable();

class MapBuilder {
 public:
  explicit MapBuilder(const MapBuilderOptions& options = {});
  ~MapBuilder();
  MapBuilder(const MapBuilder&) = delete;
  MapBuilder& operator=(const MapBuilder&) = delete;

  // Loop-closure search called after each added submap (when options.search_loop_closures).
  void SetConstraintFinder(std::unique_ptr<ConstraintFinder> finder);

  // Adds submap (robot, index). Index 0 of a robot starts that robot's trajectory; index k>0
  // needs k-1 to be present (FailedPrecondition otherwise). Adding a submap that is already
  // present is AlreadyExists (the server deduplicates before calling). InvalidArgument for a
  // non-finite relative pose or a covariance that is not SPD.
  // defer_solve: search and decide as usual but publish without the bounded re-optimisation;
  // the next update that does not defer (or Optimize) settles what this one changed. For a
  // caller with more submaps waiting (the graph worker behind several robots): the solve over
  // the whole graph is paid once per batch instead of once per submap, and the searches of the
  // batch see the chained predictions (what the local search's windows are made for).
  absl::Status AddSubmap(std::shared_ptr<const core::Submap> submap, bool defer_solve = false);

  // Adds a constraint between present submaps (e.g. restored from storage or given by an
  // operator) with `loss`; a negative id gets a fresh one. Status other than kActive is kept in
  // the snapshot without acting. Re-optimises (bounded) and publishes. Returns the id.
  absl::StatusOr<core::ConstraintId> AddConstraint(Constraint constraint, const RobustLoss& loss = {});

  // Marks a constraint kRejected (it stops acting), re-optimises (bounded) and publishes.
  // NotFound for unknown ids.
  absl::Status RemoveConstraint(const core::ConstraintId& id);

  // Full re-optimisation from the current estimate (on demand), after every pending re-search
  // of joined robots' submaps.
  absl::Status Optimize();

  // Submaps of joined robots still to be searched again (see rematch_per_update).
  size_t pending_rematches() const;

  // Restores a stored map in one batch without searching: `submaps` in arrival order (each
  // robot's indices dense from 0), `constraints` as stored (sequential ones keep their ids;
  // hypotheses keep their ids, decisions and scores; a missing sequential constraint is rebuilt
  // from its submap). One full solve at the end. Only on an empty builder (FailedPrecondition
  // otherwise); InvalidArgument naming the submap or constraint that does not fit.
  absl::Status Restore(std::vector<std::shared_ptr<const core::Submap>> submaps,
                       std::vector<Constraint> constraints);

  std::shared_ptr<const MapSnapshot> snapshot() const { return snapshot_.load(); }

 private:
  void Publish(std::shared_ptr<MapSnapshot> next);
  // Up to `max_submaps` of the re-search queue into `next`'s search.
  absl::Status Rematch(MapSnapshot* next, size_t max_submaps);
  // The one commit path: solve (when `solve`, with at most `max_iterations`; the poses are put
  // back when it fails), fill `next` from the problem and publish it.
  absl::Status Commit(std::shared_ptr<MapSnapshot> next, bool solve, int max_iterations,
                      std::chrono::steady_clock::time_point start);

  MapBuilderOptions options_;
  std::atomic<std::shared_ptr<const MapSnapshot>> snapshot_;  // readers take it without a lock
  struct State;
  std::unique_ptr<State> state_;
};

}  // namespace adit::backend
