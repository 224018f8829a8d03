// Outlier injection for 2-D pose graphs after Vertigo's generateDataset.py (Sünderhauf & Protzel,
// "Switchable constraints for robust pose graph SLAM", 2012): appends false loop closures to a
// graph so a data-association search or a robust back-end can be measured against known outliers.
// Used by `adit graph corrupt`.
//
// Recipe (the choices, and where they differ from Vertigo's script):
//  * The file's vertices, FIX ids and edges are kept unchanged, edges in order; the N false edges
//    are appended after them (CorruptResult::false_edge_indices says where).
//  * Vertices are the vertex ids of the file and every edge endpoint (as PoseGraphFromFile), in id
//    order. A false edge goes from the smaller id to the larger (Vertigo swaps the same way), the
//    two ids differ by more than 1, and the pair is connected neither by a file edge (either
//    direction) nor by another false edge. Vertigo only avoids i → i+1 (it turns it into i → i+2)
//    and may duplicate existing edges; here invalid pairs are drawn again instead.
//  * Measurement: the pose of `to` in the frame of `from` is Vertigo's: x, y ~ N(0, 0.3 m),
//    θ ~ N(0, 10°), i.e. "these two places are the same place", the way a false place recognition
//    looks (not a uniform offset of metres, which a gate would reject easily).
//  * Information: every false edge gets the information matrix of a typical inlier loop closure
//    (|from − to| ≠ 1): the loop closures' matrix of median determinant (lower median in
//    (determinant, edge index) order), so a matrix of the file and SPD; without loop closures, the
//    sequential edges' one. Where the loop closures share one matrix (Vertigo's datasets) or most
//    do, that is the shared one. Vertigo takes the first loop closure's (or 42·I), which on files
//    with per-edge matrices can be an extreme one: in SE-Sync's manhattan every edge has its own,
//    the loop closures' determinants span 6e5 to 2e13 with median 1.7e8, and the first closure's
//    (4.7e9) has σ = 2 mm along one axis.
//  * kRandom: `from` and `to` uniform over the vertices (Vertigo's default).
//  * kLocal: `from` uniform, `to` = the vertex `d` places after it in id order, d drawn as
//    Vertigo's --local draws it: uniform in [0, local_window] (window 20), 0 drawn again and 1
//    turned into 2, so d ∈ [2, local_window] with d = 2 twice as likely as each other distance.
//  * kGroup: floor(N / group_size) groups of group_size edges (from + k, to + k), k = 0..K−1, plus
//    one shorter group of N mod group_size edges; anchors (from, to) uniform as in kRandom, and all
//    K ids on either side must exist. Vertigo repeats the same measurement along a group, which is
//    consistent with the trajectory only when the two stretches move alike step by step; here the
//    group is consistent by construction: edge 0 gets a random measurement as above, which is one
//    false rigid alignment of the two stretches, and edge k+1's measurement is
//        Z_{k+1} = S(from+k)⁻¹ · Z_k · S(to+k),
//    where S(i) is the step from vertex i to i+1: the measurement of the file's first edge between
//    i and i+1 (inverted when it goes i+1 → i), or else the relative pose of the two file vertices.
//    With the odometry held fixed, the whole group agrees with one wrong alignment of the two
//    stretches: the hard case for robust methods. Anchors without a step on either stretch are
//    drawn again.
//  * kLocalGroup: Vertigo's --local with --groupsize: groups as kGroup (consecutive pairs, one
//    false alignment propagated along the group), anchors drawn as kLocal (the second stretch
//    starts 2 to local_window vertices after the first, so the two stretches overlap when the
//    distance is below the group size). The measurements are Vertigo's small wrong transforms:
//    "to is at from, give or take 0.3 m and 10°", for places a few metres apart.
//  * Random numbers: std::mt19937_64 seeded with `seed` (its output is fixed by the standard); the
//    uniform integers (rejection, unbiased), uniform doubles (53 bits) and normal deviates
//    (Box–Muller, cosine branch) are computed here, not by <random>'s distributions, so one seed
//    gives the same graph with any standard library.
//  * Placement: draws are rejected and redrawn; after many consecutive rejections the valid pairs
//    (or group anchors) left are enumerated and drawn from, so a nearly full graph still gets its
//    N edges when they exist and an InvalidArgument naming how many fit when they do not.
// Errors (InvalidArgument): N < 0, group_size < 1, local_window < 2 in kLocal(Group), a group larger than
// the graph allows, fewer than 4 vertices, no edges (no information matrix to copy), N false
// edges that cannot be placed.
// Thread-safety: pure functions.
#pragma once

#include <cstddef>
#include <cstdint>
#include <numbers>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "absl/status/statusor.h"
#include "core/g2o_io.h"

namespace adit::backend {

enum class OutlierMode { kRandom, kLocal, kGroup, kLocalGroup };

absl::StatusOr<OutlierMode> ParseOutlierMode(const std::string& name);  // random|local|group|local-group
const char* ToString(OutlierMode mode);

struct CorruptOptions {
  int outliers = 100;          // N false edges in all
  OutlierMode mode = OutlierMode::kRandom;
  int group_size = 10;         // edges per group (kGroup, kLocalGroup)
  int local_window = 20;       // kLocal(Group): `to` at most this many vertices after `from` (≥ 2)
  uint64_t seed = 1;
  double sigma_xy_m = 0.3;     // Vertigo's standard deviation of x and y
  double sigma_theta_rad = 10.0 * std::numbers::pi / 180.0;  // and of θ
};

struct FalseEdge {
  int64_t from = 0;  // vertex ids as in the file, from < to
  int64_t to = 0;
  int group = 0;     // kGroup: its group's index (a group's edges are consecutive); else its own
};

struct CorruptResult {
  core::PoseGraphFile graph;               // the input with the false edges appended
  std::vector<FalseEdge> false_edges;      // in the order they were appended
  std::vector<size_t> false_edge_indices;  // index into graph.edges of each false edge
  int vertices = 0;                        // vertex ids (vertex lines ∪ edge endpoints)
  Eigen::Matrix3d information = Eigen::Matrix3d::Identity();  // given to every false edge
};

absl::StatusOr<CorruptResult> CorruptGraph(const core::PoseGraphFile& in,
                                           const CorruptOptions& options);

}  // namespace adit::backend
