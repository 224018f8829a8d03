#include "backend/loop_closure/submap_descriptor.h"

#include "core/options_table.h"

#include <algorithm>
#include <cmath>
#include <numbers>

namespace adit::backend {

SubmapDescriptor SubmapDescriptor::Compute(const core::Submap& submap,
                                           const SubmapDescriptorOptions& options) {
  SubmapDescriptor d;
  d.num_rings_ = std::max(1, options.num_rings);
  d.num_sectors_ = std::max(3, options.num_sectors);
  d.max_radius_m_ = options.max_radius_m;
  const int rings = d.num_rings_, sectors = d.num_sectors_;
  d.bins_.assign(size_t(rings) * size_t(sectors), 0);
  d.ring_key_.assign(size_t(rings), 0.f);
  d.column_norms_.assign(size_t(sectors), 0.f);
  if (submap.points.empty() || !(options.max_radius_m > 0)) return d;

  // The front-end's points are thinned to one per voxel already. (Thinning them again to
  // coarser voxels here would not be rotation-equivariant: a thick wall keeps a share of its
  // points that depends on its angle to the voxel grid.)
  const core::PointCloud2& points = submap.points;
  // Centre: the mean position of the scans (the centroid of the points without them).
  if (!submap.scan_poses.empty()) {
    for (const core::TimedPose2& p : submap.scan_poses) d.center_ += p.pose.translation();
    d.center_ /= double(submap.scan_poses.size());
  } else {
    for (const core::Point2& p : points) d.center_ += p.cast<double>();
    d.center_ /= double(points.size());
  }

  // Polar image with bilinear spreading.
  const double ring_width = options.max_radius_m / rings;
  const double sector_width = 2.0 * std::numbers::pi / sectors;
  const double weight = std::max(options.point_spacing_m, 1e-3);
  std::vector<double> acc(d.bins_.size(), 0.0);
  for (const core::Point2& p : points) {
    const Eigen::Vector2d q = p.cast<double>() - d.center_;
    const double r = q.norm();
    if (r >= options.max_radius_m) continue;
    double phi = std::atan2(q.y(), q.x());
    if (phi < 0) phi += 2.0 * std::numbers::pi;
    const double u = r / ring_width - 0.5;
    const double v = phi / sector_width - 0.5;
    int r0 = int(std::floor(u));
    double fr = u - r0;
    if (r0 < 0) {
      r0 = 0;
      fr = 0;
    } else if (r0 >= rings - 1) {
      r0 = rings - 1;
      fr = 0;
    }
    const int r1 = std::min(r0 + 1, rings - 1);
    const int sf = int(std::floor(v));
    const double fs = v - sf;
    const int s0 = ((sf % sectors) + sectors) % sectors;
    const int s1 = (s0 + 1) % sectors;
    acc[size_t(s0) * rings + r0] += weight * (1 - fr) * (1 - fs);
    acc[size_t(s0) * rings + r1] += weight * fr * (1 - fs);
    acc[size_t(s1) * rings + r0] += weight * (1 - fr) * fs;
    acc[size_t(s1) * rings + r1] += weight * fr * fs;
  }
  for (int ring = 0; ring < rings; ++ring) {
    const double size = std::max(ring_width, (ring + 0.5) * ring_width * sector_width);
    for (int s = 0; s < sectors; ++s) {
      const size_t i = size_t(s) * rings + ring;
      const double value = std::min(1.0, acc[i] / size);
      d.bins_[i] = uint8_t(std::lround(255.0 * value));
    }
  }
  for (int s = 0; s < sectors; ++s) {
    double norm2 = 0;
    for (int ring = 0; ring < rings; ++ring) {
      const double b = d.bins_[size_t(s) * rings + ring];
      norm2 += b * b;
      d.ring_key_[size_t(ring)] += float(b / 255.0 / sectors);
    }
    d.column_norms_[size_t(s)] = float(std::sqrt(norm2));
    if (norm2 > 0) ++d.non_empty_sectors_;
  }
  d.valid_ = d.non_empty_sectors_ >= std::max(1.0, options.min_sector_fraction * sectors);
  return d;
}

double RingKeyDistance(const SubmapDescriptor& a, const SubmapDescriptor& b) {
  if (a.ring_key().size() != b.ring_key().size() || a.ring_key().empty()) return 1.0;
  double sum = 0;
  for (size_t i = 0; i < a.ring_key().size(); ++i) sum += std::abs(a.ring_key()[i] - b.ring_key()[i]);
  return sum / double(a.ring_key().size());
}

std::vector<DescriptorAlignment> AlignDescriptors(const SubmapDescriptor& from,
                                                  const SubmapDescriptor& to, int max_alignments,
                                                  int min_separation) {
  std::vector<DescriptorAlignment> out;
  if (!from.valid() || !to.valid() || from.num_rings() != to.num_rings() ||
      from.num_sectors() != to.num_sectors() || max_alignments < 1) {
    return out;
  }
  const int rings = from.num_rings(), sectors = from.num_sectors();
  // similarity[k]: `to`'s sector s against `from`'s sector s + k (a point of `to` at polar
  // angle φ lies at φ + θ in `from`'s frame, θ = k · sector width).
  std::vector<double> similarity(size_t(sectors), 0.0);
  const double denominator = 0.5 * double(from.non_empty_sectors() + to.non_empty_sectors());
  for (int k = 0; k < sectors; ++k) {
    double sum = 0;
    for (int s = 0; s < sectors; ++s) {
      const float nt = to.column_norm(s);
      if (nt == 0) continue;
      const int sf = (s + k) % sectors;
      const float nf = from.column_norm(sf);
      if (nf == 0) continue;
      int dot = 0;
      for (int ring = 0; ring < rings; ++ring) dot += int(to.bin(ring, s)) * int(from.bin(ring, sf));
      sum += double(dot) / (double(nt) * double(nf));
    }
    similarity[size_t(k)] = sum / denominator;
  }
  // Local maxima, best first, at least min_separation apart.
  std::vector<int> order(static_cast<size_t>(sectors));
  for (int k = 0; k < sectors; ++k) order[size_t(k)] = k;
  std::sort(order.begin(), order.end(), [&](int a, int b) {
    return similarity[size_t(a)] > similarity[size_t(b)] ||
           (similarity[size_t(a)] == similarity[size_t(b)] && a < b);
  });
  std::vector<int> peaks;
  const double sector_width = 2.0 * std::numbers::pi / sectors;
  for (int k : order) {
    if (int(peaks.size()) >= max_alignments) break;
    const double here = similarity[size_t(k)];
    const double prev = similarity[size_t((k + sectors - 1) % sectors)];
    const double next = similarity[size_t((k + 1) % sectors)];
    if (here < prev || here < next) continue;  // not a local maximum
    bool far = true;
    for (int p : peaks) {
      const int d = std::abs(p - k);
      if (std::min(d, sectors - d) < std::max(1, min_separation)) far = false;
    }
    if (!far) continue;
    peaks.push_back(k);
    // Sub-sector rotation: the vertex of the parabola through the peak and its neighbours.
    const double curvature = prev - 2 * here + next;
    const double offset = curvature < 0 ? std::clamp(0.5 * (prev - next) / curvature, -0.5, 0.5) : 0;
    const double theta = (k + offset) * sector_width;
    const core::Pose2 rotation(0, 0, theta);
    const Eigen::Vector2d t = from.center() - rotation.rotation() * to.center();
    out.push_back(DescriptorAlignment{std::min(1.0, here), core::Pose2(t.x(), t.y(), theta)});
  }
  return out;
}

const core::OptionTable<SubmapDescriptorOptions>& SubmapDescriptorOptionsTable() {
  using O = SubmapDescriptorOptions;
  using core::Above, core::AtLeast, core::Closed, core::Number;
  static const core::OptionTable<O> table = {
      Number("num_rings", &O::num_rings, "", Closed(1, 255), "rings of the place descriptor"),
      Number("num_sectors", &O::num_sectors, "", Closed(6, 720), "sectors of the place descriptor"),
      Number("max_radius_m", &O::max_radius_m, "m", Above(0), "radius of the place descriptor"),
      Number("point_spacing_m", &O::point_spacing_m, "m", AtLeast(0),
             "length of wall one point stands for (the front-end's submap points voxel)"),
      Number("min_sector_fraction", &O::min_sector_fraction, "", Closed(0, 1),
             "a descriptor with fewer non-empty sectors than this share is unusable"),
  };
  return table;
}

absl::Status SubmapDescriptorOptions::Validate() const {
  return core::ValidateOptions(*this, SubmapDescriptorOptionsTable());
}

}  // namespace adit::backend
