// Rotation-invariant place descriptor of a submap, for the global loop-closure search (a
// revisit under drift larger than the local search windows, or two robots whose frames are
// unrelated). A 2-D adaptation of Scan Context (G. Kim and A. Kim, "Scan Context: Egocentric
// Spatial Descriptor for Place Recognition within 3D Point Cloud Map", IROS 2018):
//   * Centre: the mean position of the submap's scans, in the submap frame (Scan Context
//     centres on the sensor; a submap's sensor positions span its ~5 m of travel). Measured
//     against the centroid of the points on the intel and fr079 logs (every submap against
//     the older ones, true matches from the final estimate; 20 rings): a true match among the
//     best 3 alignments for 95 / 36 of the 221 / 111 submaps that have one, against 75 / 29 for
//     the centroid, which follows what each visit happened to see (a 180° laser sees ahead).
//   * Polar image: num_rings rings of equal width (max_radius_m / num_rings) × num_sectors
//     sectors around the centre. Each point (the front-end thins them to one per 5 cm voxel:
//     uniform density, so the time spent at a place does not weigh) is spread bilinearly over
//     the 2 × 2 neighbouring bins (circularly in the sector) with the length of wall it stands
//     for (point_spacing_m); a bin's value is that length over the bin's size (max(ring width,
//     arc length at the ring's centre)), clamped to 1: roughly "how much of the bin a wall
//     crosses", comparable across rings (Scan Context stores the maximum height in a bin; a
//     2-D scan has none). One byte per bin.
//   * Ring key: the mean of each ring over the sectors. A rotation about the centre is a
//     circular shift of the sectors, which leaves it unchanged: a cheap pre-selection key
//     (Scan Context §III-C).
//   * Comparison: for every circular shift k of the sectors, the cosine similarity of each pair
//     of sector columns (ring profiles) that are non-empty in both, summed and divided by the
//     mean number of non-empty sectors of the two descriptors (Scan Context divides by the
//     common columns only, which lets a sparse descriptor match anything). The best shifts give
//     the relative rotation (refined between sectors by a parabola through the peak and its
//     neighbours) and the similarity in [0, 1]; the relative translation follows by aligning
//     the two centres after that rotation (two visits' centres differ by up to a few metres
//     along the path: the verification's window covers that).
// Parameters (defaults): 10 rings of 1.2 m up to 12 m (a submap spans ~5 m of travel and the
// indoor logs see 5-20 m around it; measured as above, 10 rings found 107 / 40 true matches,
// 8 rings 106 / 39, 16 rings 96 / 38, 20 rings of 0.6 m 95 / 36: coarse rings tolerate the
// offset of the two visits' centres), 60 sectors of 6° (with 20 rings, 40 sectors gave 97 / 34
// and 90 sectors 93 / 34; 6° is well inside the ±0.35 rad window of the branch-and-bound
// verification). 600 bytes of bins plus the ring key, the column
// norms and the centre (~1 KB in all): cheap enough to keep for every submap.
// Thread-safety: plain value type; functions are reentrant.
#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "absl/status/status.h"
#include "core/pose2.h"
#include "core/submap.h"

namespace adit::core {
template <typename T>
class OptionTable;
}  // namespace adit::core

namespace adit::backend {

struct SubmapDescriptorOptions {
  int num_rings = 10;
  int num_sectors = 60;
  double max_radius_m = 12.0;
  // Length of wall one point stands for: the front-end's submap_points_voxel_m. (Only the
  // saturation of a bin depends on it: the comparison is a cosine.)
  double point_spacing_m = 0.05;
  // A descriptor with fewer non-empty sectors than this share is unusable (a submap that saw
  // almost nothing).
  double min_sector_fraction = 0.15;

  absl::Status Validate() const;
};

// The table of the keys, units, ranges and explanations (core/options_table.h).
const core::OptionTable<SubmapDescriptorOptions>& SubmapDescriptorOptionsTable();

class SubmapDescriptor {
 public:
  SubmapDescriptor() = default;
  static SubmapDescriptor Compute(const core::Submap& submap, const SubmapDescriptorOptions& options);

  bool valid() const { return valid_; }
  int num_rings() const { return num_rings_; }
  int num_sectors() const { return num_sectors_; }
  double max_radius_m() const { return max_radius_m_; }
  // Centre of the polar image, in the submap frame.
  const Eigen::Vector2d& center() const { return center_; }
  // Bin value in [0, 255] (255 = a wall crosses the whole bin).
  uint8_t bin(int ring, int sector) const {
    return bins_[size_t(sector) * size_t(num_rings_) + size_t(ring)];
  }
  const std::vector<float>& ring_key() const { return ring_key_; }
  // Euclidean norm of sector s's column of bins (0 = empty sector).
  float column_norm(int sector) const { return column_norms_[size_t(sector)]; }
  int non_empty_sectors() const { return non_empty_sectors_; }
  size_t memory_bytes() const {
    return sizeof(*this) + bins_.capacity() + ring_key_.capacity() * sizeof(float) +
           column_norms_.capacity() * sizeof(float);
  }

 private:
  bool valid_ = false;
  int num_rings_ = 0, num_sectors_ = 0;
  double max_radius_m_ = 0;
  Eigen::Vector2d center_ = Eigen::Vector2d::Zero();
  std::vector<uint8_t> bins_;       // sector-major: the column of sector s is contiguous
  std::vector<float> ring_key_;     // per ring, mean bin value in [0, 1]
  std::vector<float> column_norms_; // per sector, Euclidean norm of its column (0 = empty)
  int non_empty_sectors_ = 0;
};

// A relative pose suggested by two descriptors.
struct DescriptorAlignment {
  double similarity = 0;  // in [0, 1]
  core::Pose2 from_to;    // `to`'s submap frame in `from`'s: rotation of the best shift,
                          // translation aligning the centres
};

// Distance of the rotation-invariant ring keys: mean absolute difference, in [0, 1].
double RingKeyDistance(const SubmapDescriptor& a, const SubmapDescriptor& b);

// The best circular shifts of `to` against `from` (local maxima of the similarity at least
// `min_separation` sectors apart), best first, at most `max_alignments`. Empty when either is
// invalid or their shapes differ.
std::vector<DescriptorAlignment> AlignDescriptors(const SubmapDescriptor& from,
                                                  const SubmapDescriptor& to, int max_alignments,
                                                  int min_separation);

}  // namespace adit::backend
