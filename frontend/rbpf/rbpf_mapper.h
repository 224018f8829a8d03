// The Rao-Blackwellized particle-filter mapper of seed 000 (Grisetti, Stachniss, Burgard 2007;
// GMapping's algorithm), docs/design.md "RBPF mapping". Each particle carries a pose, a log weight, a
// copy-on-write occupancy grid (core::TiledOccupancyGrid: resampled copies share every tile
// until one writes it) and its trajectory as a node of a tree shared by all particles (a copy
// shares its ancestors' nodes). Per processed scan, for every particle:
//   improved proposal (§4, eq. 7-8): x' = x_{t-1} · u; hill-climb the scan likelihood from x' to
//     its mode x̂ (ScanLikelihood::Match); K samples x_j uniform in x̂ ± window (x̂ itself
//     first); τ_j = p(z | m, x_j) · p(x_j | x_{t-1}, u) (the odometry term multiplied in, as
//     later GMapping does); μ = Σ τ_j x_j / η, Σ = Σ τ_j (x_j − μ)(x_j − μ)ᵀ / η with
//     η = Σ τ_j; x_t ~ N(μ, Σ); weight (eq. 9) w_t = w_{t-1} · η · V / K (V the window's
//     volume: the Monte-Carlo estimate of ∫ p(z | m, x) p(x | x_{t-1}, u) dx, so weights stay
//     comparable with the fallback's). When matching fails (fewer than min_match_fraction of
//     the beams explained at the mode) the particle falls back to the plain proposal:
//   plain odometry proposal: x_t ~ p(x | x_{t-1}, u), w_t = w_{t-1} · p(z | m, x_t).
//   Then the scan is inserted into the particle's map at x_t.
// p(z | m, x) is tempered: by likelihood_temperature in the weights, by proposal_temperature in
// the Gaussian of the proposal (RbpfOptions). Then the weights are
// normalised, N_eff = 1 / Σ w̃² (§4 eq. 10), and the particles are resampled (low variance)
// when N_eff < resample_threshold · N (or every step without adaptive resampling).
// Determinism: particle i at step t draws from its own generator seeded with (seed, t, i), the
// resampling from (seed, t); the per-particle work runs on a core::ThreadPool and writes only
// to its own particle, so results do not depend on the thread count.
// Thread-safety: none; one caller. Options must be valid (RbpfOptions::Validate).
#pragma once

#include <cstdint>
#include <memory>
#include <vector>

#include "core/laser_scan.h"
#include "core/pose2.h"
#include "core/thread_pool.h"
#include "core/tiled_occupancy_grid.h"
#include "frontend/rbpf/motion_model.h"
#include "frontend/rbpf/rbpf_options.h"
#include "frontend/rbpf/scan_likelihood.h"

namespace adit::frontend {

// One scan as the filter uses it.
struct RbpfScan {
  core::Pose2 odom_pose;          // robot base in the odometry frame
  core::Pose2 base_from_laser;    // laser mount
  core::PointCloud2 returns;      // laser frame, returns closer than usable_range_m (hits)
  core::PointCloud2 free_rays;    // laser frame, longer returns cut at usable_range_m (free only)
  core::PointCloud2 match_points; // robot frame, every beam_step-th of `returns`
  core::PointCloud2 coarse_points; // every 4th of match_points (the odometry check's rotation sweep)
};
// Splits a scan's beams: no-return (>= the scan's max range) and too-short beams are dropped.
RbpfScan PrepareScan(const core::LaserScan& scan, const RbpfOptions& options);

// A node of the particles' trajectory tree: the pose of one processed scan and the node before.
struct TrajectoryNode {
  int64_t scan_index = 0;
  core::Pose2 pose;
  std::shared_ptr<TrajectoryNode> parent;
  ~TrajectoryNode();  // releases a long chain iteratively (no deep recursion)
};

struct Particle {
  core::Pose2 pose;       // robot base in the map frame (= odometry frame at the first scan)
  double log_weight = 0;  // log of the normalised weight
  core::TiledOccupancyGrid map;
  std::shared_ptr<TrajectoryNode> trajectory;
  bool odometry_suspect = false;  // the last mode overrode the odometry (RbpfOptions::doubt_odometry)
};

struct RbpfStep {
  int64_t scan_index = 0;
  double neff = 0;             // before resampling
  bool resampled = false;
  std::vector<int> parents;    // when resampled: particle i is a copy of the old parents[i]
  double cloud_volume = 0;     // ParticleCloudBoxVolume of the updated particles (m² rad)
  int matched = 0;             // particles that used the improved proposal
  int fallbacks = 0;           // particles that fell back to the motion model
  int odometry_doubted = 0;    // particles whose match failed the odometry check (rematched)
};

class RbpfMapper {
 public:
  explicit RbpfMapper(const RbpfOptions& options);

  // Processes one scan (the first one initialises every particle at its odometry pose).
  RbpfStep Process(int64_t scan_index, const RbpfScan& scan);

  const std::vector<Particle>& particles() const { return particles_; }
  int BestParticle() const;  // largest weight (lowest index on ties)
  int64_t resamplings() const { return resamplings_; }
  // Map memory: bytes the particles hold (shared tiles once) and N independent copies would.
  int64_t MapBytesHeld() const;
  int64_t MapBytesFullCopies() const;
  // The best particle's poses of the processed scans, oldest first.
  std::vector<std::pair<int64_t, core::Pose2>> BestTrajectory() const;

 private:
  void UpdateParticle(size_t i, int64_t scan_index, const RbpfScan& scan, const core::Pose2& u,
                      std::vector<char>* matched, std::vector<char>* doubted);
  // The odometry check (RbpfOptions::doubt_odometry): may replace *mode by a match from an
  // alternative to the odometry; sets *doubted when it looked at the alternatives.
  void CheckOdometry(const Particle& p, const core::Pose2& u, const RbpfScan& scan, core::Pose2* mode,
                     ScanScore* mode_score, char* doubted) const;
  std::vector<int> Resample();  // the picks

  RbpfOptions options_;
  MotionModel motion_;
  ScanLikelihood likelihood_;
  core::ThreadPool pool_;
  std::vector<Particle> particles_;
  core::Pose2 last_odom_;
  int64_t steps_ = 0;
  int64_t resamplings_ = 0;
};

// N_eff = 1 / Σ w² of normalised weights.
double EffectiveSampleSize(const std::vector<double>& normalized_weights);
// Low-variance (systematic) resampling: N indices, the i-th pointer at (u0 + i) / N with u0 in
// [0, 1); a particle of weight w is drawn floor(N w) or ceil(N w) times.
std::vector<int> LowVarianceResample(const std::vector<double>& normalized_weights, double u0);
// Volume of the PCA-oriented bounding box of the poses (x, y, θ; angles about the first pose's):
// the extents along the eigenvectors of the cloud's covariance, multiplied (seed 001 §IV's H(t)).
double ParticleCloudBoxVolume(const std::vector<core::Pose2>& poses);

}  // namespace adit::frontend
