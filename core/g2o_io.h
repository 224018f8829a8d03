// Pose-graph text formats, 2-D: read g2o (VERTEX_SE2 / EDGE_SE2 / FIX), TORO and HOG-Man
// (VERTEX2 / EDGE2) and iSAM (ODOMETRY / EDGE2 with square-root information), plain or gzip;
// write g2o with 17 significant digits so a write/read round trip is exact.
//
// Information layouts (they differ between formats):
//   g2o   EDGE_SE2 i j x y th  I11 I12 I13 I22 I23 I33   (upper triangle, row-major)
//   TORO  EDGE2    i j x y th  Ixx Ixy Iyy Itt Ixt Iyt   (hog-man README-fileformat.txt)
//   iSAM  ODOMETRY|EDGE2 i j x y th  Rxx Rxy Rxt Ryy Ryt Rtt  (upper-triangular square root R
//         of the information, Ω = RᵀR; iSAM data/README)
// Format detection (Format::kAuto): g2o tags and TORO/iSAM tags may not be mixed. A file with an
// ODOMETRY line is iSAM; otherwise EDGE2 is TORO, except in a file with neither VERTEX2 nor
// ODOMETRY lines whose EDGE2 information is not SPD in TORO order but is a valid iSAM square
// root (e.g. iSAM's ground-truth files): then iSAM. Pass an explicit format to avoid guessing.
//
// Lines: blank lines and lines starting with '#' are skipped. Every other tag is an error with
// "file:line: reason" (InvalidArgument), including 3-D tags (VERTEX_SE3:QUAT, EDGE_SE3:QUAT, ...):
// silently dropping part of a graph would give a wrong optimum, so nothing is skipped.
// Malformed or non-finite numbers, self-loops, duplicate vertices and information matrices that
// are not symmetric positive definite are InvalidArgument "file:line: reason" too.
// Ranges (core/text_fields.h): vertex and measurement x, y within ±1e6 m (the server's
// max_abs_position_m), θ within ±1e6 rad, each information entry (iSAM: each entry of R and of
// the RᵀR it gives) within ±1e12, so that every square and product of χ² = Σ eᵀΩe stays finite.
// Beyond them: "file:line: EDGE_SE2: field 3 (x) '1e308' is outside [-1000000, 1000000] m".
// Files may have edges only (no vertex lines).
// Thread-safety: pure functions.
#pragma once

#include <cstdint>
#include <map>
#include <set>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "core/pose2.h"

namespace adit::core {

struct PoseGraphFile {
  struct Edge {
    int64_t from = 0;
    int64_t to = 0;
    Pose2 measurement;  // pose of `to` in the frame of `from` (g2o's Z_ij)
    Eigen::Matrix3d information = Eigen::Matrix3d::Identity();  // of (x, y, theta)
  };
  std::map<int64_t, Pose2> vertices;  // initial estimates; may be empty
  std::vector<Edge> edges;            // in file order
  std::set<int64_t> fixed;            // FIX ids (g2o)
};

enum class PoseGraphFormat { kAuto, kG2o, kToro, kIsam };

// Reads `path` (plain or .gz).
absl::StatusOr<PoseGraphFile> ReadPoseGraphFile(const std::string& path,
                                                PoseGraphFormat format = PoseGraphFormat::kAuto);
// The same over the bytes of such a file in memory; `name` stands for the path in messages.
absl::StatusOr<PoseGraphFile> ReadPoseGraphBytes(std::string name, std::string bytes,
                                                 PoseGraphFormat format = PoseGraphFormat::kAuto);

// g2o text of `graph`: VERTEX_SE2 lines (id order), FIX lines, EDGE_SE2 lines (file order),
// numbers with 17 significant digits.
std::string ToG2oString(const PoseGraphFile& graph);

// Writes g2o text atomically; gzip-compressed when `path` ends in ".gz".
absl::Status WriteG2oFile(const std::string& path, const PoseGraphFile& graph);

}  // namespace adit::core
