// Initial guesses for a PoseGraph.
//
// ChordalInitialize: global initialisation by chordal relaxation (Carlone, Tron, Daniilidis,
// Dellaert, "Initialization techniques for 3D SLAM: a survey on rotation estimation and its use
// in pose graph optimization", ICRA 2015, §III; Martinec & Pajdla 2007), in 2-D:
//   1. rotations: each R_i as the 2 unknowns (cos θ_i, sin θ_i); every active constraint gives the
//      linear residual r_j − R(θ_ij)·r_i, weighted by the constraint's marginal rotational
//      information 1/Σ_θθ; sparse linear least squares with the gauge fixed (below);
//   2. projection of each (c, s) to SO(2): θ_i = atan2(s, c);
//   3. translations: with rotations fixed, g2o's χ² is quadratic in the translations (including
//      the Ω_tθ cross term); solved exactly by sparse linear least squares.
// Both solves share one sparsity pattern (2×2 blocks) and one symbolic analysis (Eigen
// SimplicialLDLT, AMD ordering). Unlike odometry composition, the result does not depend on a
// path through the graph, which keeps Gauss-Newton / LM out of the local minima that trap them on
// graphs such as manhattan and city10000.
//
// SpanningTreeInitialize ("odometry"): composes measurements along a breadth-first spanning tree
// from each component's anchor (on a graph of sequential constraints: the odometry chain).
//
// Gauge (both): in each connected component, nodes marked fixed that have a pose keep it; a
// component without one is anchored at its smallest node id, which keeps its pose if it has one
// and is the identity otherwise. Every node has a pose afterwards.
// Errors (both): InvalidArgument naming the first node whose pose is not finite afterwards
// (measurements or information too large for the arithmetic: 1e308 m is finite, its square is
// not); the chordal solve's InternalError when a linear system is singular.
// Thread-safety: pure functions on the caller's graph.
#pragma once

#include "absl/status/status.h"
#include "backend/pose_graph.h"

namespace adit::backend {

absl::Status ChordalInitialize(PoseGraph* graph);
absl::Status SpanningTreeInitialize(PoseGraph* graph);

}  // namespace adit::backend
