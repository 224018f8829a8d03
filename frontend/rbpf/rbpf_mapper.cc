#include "frontend/rbpf/rbpf_mapper.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <random>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>

namespace adit::frontend {

namespace {

core::OccupancyGridOptions GridOptions(const RbpfOptions& o) {
  core::OccupancyGridOptions g;
  g.resolution_m = o.map.resolution_m;
  g.hit_log_odds = std::log(o.map.hit_probability / (1 - o.map.hit_probability));
  g.miss_log_odds = std::log(o.map.miss_probability / (1 - o.map.miss_probability));
  return g;
}

std::mt19937_64 Generator(int64_t seed, int64_t step, int64_t index) {
  std::seed_seq seq{uint32_t(uint64_t(seed)), uint32_t(uint64_t(seed) >> 32), uint32_t(step),
                    uint32_t(uint64_t(step) >> 32), uint32_t(index)};
  return std::mt19937_64(seq);
}

// x relative to `ref` as a vector with the angle unwrapped around ref's.
Eigen::Vector3d Relative(const core::Pose2& x, const core::Pose2& ref) {
  return {x.x() - ref.x(), x.y() - ref.y(), core::NormalizeAngle(x.theta() - ref.theta())};
}

}  // namespace

RbpfScan PrepareScan(const core::LaserScan& scan, const RbpfOptions& options) {
  RbpfScan out;
  out.odom_pose = scan.odom_pose;
  out.base_from_laser = scan.base_from_laser;
  const double max_range = scan.max_range_m > 0 ? scan.max_range_m : std::numeric_limits<double>::infinity();
  int used = 0;
  for (size_t b = 0; b < scan.ranges_m.size(); ++b) {
    const double r = scan.ranges_m[b];
    if (!(r >= options.map.min_range_m) || r >= max_range) continue;
    const double a = scan.angle(b);
    const Eigen::Vector2d dir(std::cos(a), std::sin(a));
    if (r >= options.map.usable_range_m) {
      out.free_rays.push_back((options.map.usable_range_m * dir).cast<float>());
      continue;
    }
    const core::Point2 p = (r * dir).cast<float>();
    out.returns.push_back(p);
    if (used++ % options.likelihood.beam_step == 0) {
      out.match_points.push_back((scan.base_from_laser * p.cast<double>()).cast<float>());
    }
  }
  for (size_t k = 0; k < out.match_points.size(); k += 4) out.coarse_points.push_back(out.match_points[k]);
  return out;
}

TrajectoryNode::~TrajectoryNode() {
  std::shared_ptr<TrajectoryNode> next = std::move(parent);
  while (next != nullptr && next.use_count() == 1) {
    std::shared_ptr<TrajectoryNode> after = std::move(next->parent);
    next = std::move(after);  // frees the node, whose parent is already detached
  }
}

RbpfMapper::RbpfMapper(const RbpfOptions& options)
    : options_(options), motion_(options), likelihood_(options), pool_(options.filter.threads) {
  particles_.resize(size_t(options.filter.particles));
  const core::TiledOccupancyGrid empty(GridOptions(options));
  for (Particle& p : particles_) {
    p.map = empty;
    p.log_weight = -std::log(double(options.filter.particles));
  }
}

void RbpfMapper::CheckOdometry(const Particle& p, const core::Pose2& u, const RbpfScan& scan, core::Pose2* mode,
                               ScanScore* mode_score, char* doubted) const {
  // Translation hypotheses: the odometry's, none (slip), reversed (a lost sign); for each, the
  // rotation that explains the scan best in ±doubt_rotation_window_rad around the odometry's
  // (a rotation under- or over-reported), on a subset of the beams.
  const double window = options_.odometry_check.rotation_window_rad;
  const double step = std::max(options_.odometry_check.rotation_step_rad, 1e-3);
  const int steps = int(std::floor(window / step + 1e-9));
  const double m = options_.odometry_check.override_margin * double(scan.match_points.size());
  const double mc = options_.odometry_check.override_margin * double(scan.coarse_points.size());
  const double mode_coarse = likelihood_.Evaluate(p.map, *mode, scan.coarse_points).log_likelihood;
  const bool failed = mode_score->hit_fraction < options_.matcher.min_match_fraction;
  bool doubt = p.odometry_suspect || failed ||
               motion_.Mahalanobis2(*mode, p.pose, u) > options_.odometry_check.gate_chi2;
  core::Pose2 starts[3];
  double start_ll[3];
  for (int h = 0; h < 3; ++h) {
    const double s = h == 0 ? 1.0 : h == 1 ? 0.0 : -1.0;
    start_ll[h] = -std::numeric_limits<double>::infinity();
    for (int j = -steps; j <= steps; ++j) {
      const core::Pose2 c = p.pose * core::Pose2(s * u.x(), s * u.y(), u.theta() + j * step);
      const double ll = likelihood_.Evaluate(p.map, c, scan.coarse_points).log_likelihood;
      if (ll > start_ll[h]) start_ll[h] = ll, starts[h] = c;
    }
    // An alternative start that already explains the scan better than the climbed mode.
    if (start_ll[h] > mode_coarse + mc) doubt = true;
  }
  if (!doubt) return;
  *doubted = 1;
  // Climb from the alternatives; one replaces the odometry's match only when its likelihood
  // beats it by the margin (as the front-end's check does) and the particle's weight would
  // prefer it: the tempered likelihood of the weights times the motion density (the odometry
  // is not ignored, only outweighed: a match into the mapped area behind a robot entering an
  // unmapped one does not win by a few beams).
  // Without override_needs_weight: the margin alone, any passing alternative when the
  // odometry's match failed, rated by the proposal's likelihood × motion density.
  const bool weight = options_.odometry_check.override_needs_weight;
  const double inv_t = 1.0 / (weight ? options_.likelihood.temperature : options_.likelihood.proposal_temperature);
  const auto rating = [&](const core::Pose2& x, const ScanScore& s) {
    return s.log_likelihood * inv_t + motion_.LogDensity(x, p.pose, u);
  };
  const ScanScore odometry_score = *mode_score;
  double best = weight || !failed ? rating(*mode, *mode_score) : -std::numeric_limits<double>::infinity();
  for (int h = 0; h < 3; ++h) {
    ScanScore other_score;
    const core::Pose2 other = likelihood_.Match(p.map, starts[h], scan.match_points, &other_score);
    if (other_score.hit_fraction < options_.matcher.min_match_fraction) continue;
    if ((weight || !failed) && other_score.log_likelihood <= odometry_score.log_likelihood + m) continue;
    const double r = rating(other, other_score);
    if (r > best) *mode = other, *mode_score = other_score, best = r;
  }
}

void RbpfMapper::UpdateParticle(size_t i, int64_t scan_index, const RbpfScan& scan,
                                const core::Pose2& u, std::vector<char>* matched,
                                std::vector<char>* doubted) {
  Particle& p = particles_[i];
  std::mt19937_64 rng = Generator(options_.filter.seed, steps_, int64_t(i));
  const double inv_t = 1.0 / options_.likelihood.temperature;
  const double inv_tp = 1.0 / options_.likelihood.proposal_temperature;
  bool used_proposal = false;
  if (steps_ == 0) {
    p.pose = scan.odom_pose;
  } else if (options_.filter.improved_proposal) {
    const core::Pose2 predicted = p.pose * u;
    ScanScore mode_score;
    core::Pose2 mode = likelihood_.Match(p.map, predicted, scan.match_points, &mode_score);
    if (options_.matcher.from_previous_pose) {
      // The odometry can be the one that is wrong (fr079 reports forward motion while the robot
      // reverses): also climb from the previous pose and keep the likelier mode.
      ScanScore still_score;
      const core::Pose2 still = likelihood_.Match(p.map, p.pose, scan.match_points, &still_score);
      if (still_score.log_likelihood > mode_score.log_likelihood) mode = still, mode_score = still_score;
    }
    if (options_.odometry_check.enabled) CheckOdometry(p, u, scan, &mode, &mode_score, &(*doubted)[i]);
    // While the last mode overrode the odometry, the alternatives keep competing (as in the
    // front-end): a reversing robot's odometry stays wrong for seconds.
    p.odometry_suspect = mode_score.hit_fraction >= options_.matcher.min_match_fraction &&
                         motion_.Mahalanobis2(mode, p.pose, u) > options_.odometry_check.gate_chi2;
    if (mode_score.hit_fraction >= options_.matcher.min_match_fraction) {
      used_proposal = true;
      const int k = options_.proposal.samples;
      std::uniform_real_distribution<double> ux(-options_.proposal.window_m, options_.proposal.window_m);
      std::uniform_real_distribution<double> ut(-options_.proposal.window_rad, options_.proposal.window_rad);
      std::vector<core::Pose2> samples(static_cast<size_t>(k));
      // τ_j with the proposal's temperature (the Gaussian) and with the weights' (η).
      std::vector<double> log_tau(static_cast<size_t>(k)), log_tau_weight(static_cast<size_t>(k));
      for (int j = 0; j < k; ++j) {
        samples[j] = j == 0 ? mode : core::Pose2(mode.x() + ux(rng), mode.y() + ux(rng), mode.theta() + ut(rng));
        const ScanScore s = j == 0 ? mode_score : likelihood_.Evaluate(p.map, samples[j], scan.match_points);
        const double log_motion = motion_.LogDensity(samples[j], p.pose, u);
        log_tau[j] = s.log_likelihood * inv_tp + log_motion;
        log_tau_weight[j] = s.log_likelihood * inv_t + log_motion;
      }
      const double max_log = *std::max_element(log_tau.begin(), log_tau.end());
      const double max_log_weight = *std::max_element(log_tau_weight.begin(), log_tau_weight.end());
      double eta = 0, eta_weight = 0;
      Eigen::Vector3d mu = Eigen::Vector3d::Zero();
      std::vector<double> tau(static_cast<size_t>(k));
      for (int j = 0; j < k; ++j) {
        tau[j] = std::exp(log_tau[j] - max_log);
        eta += tau[j];
        eta_weight += std::exp(log_tau_weight[j] - max_log_weight);
        mu += tau[j] * Relative(samples[j], mode);
      }
      mu /= eta;
      Eigen::Matrix3d sigma = Eigen::Matrix3d::Zero();
      for (int j = 0; j < k; ++j) {
        const Eigen::Vector3d d = Relative(samples[j], mode) - mu;
        sigma += tau[j] * d * d.transpose();
      }
      sigma /= eta;
      // A floor keeps Σ positive definite when one sample takes all the mass.
      sigma.diagonal() += Eigen::Vector3d(1e-6, 1e-6, 1e-7);
      Eigen::LLT<Eigen::Matrix3d> llt(sigma);
      std::normal_distribution<double> normal;
      const Eigen::Vector3d z(normal(rng), normal(rng), normal(rng));
      const Eigen::Vector3d draw = mu + (llt.info() == Eigen::Success ? Eigen::Matrix3d(llt.matrixL()) * z
                                                                      : Eigen::Vector3d(sigma.diagonal().cwiseSqrt().cwiseProduct(z)));
      p.pose = core::Pose2(mode.x() + draw.x(), mode.y() + draw.y(), mode.theta() + draw.z());
      const double volume = 8 * options_.proposal.window_m * options_.proposal.window_m * options_.proposal.window_rad;
      p.log_weight += max_log_weight + std::log(eta_weight * volume / k);
    }
  }
  if (steps_ > 0 && !used_proposal) {
    p.pose = motion_.Sample(p.pose, u, &rng);
    p.log_weight += likelihood_.Evaluate(p.map, p.pose, scan.match_points).log_likelihood * inv_t;
  }
  (*matched)[i] = used_proposal ? 1 : 0;
  p.map.InsertScan(p.pose * scan.base_from_laser, scan.returns, scan.free_rays);
  auto node = std::make_shared<TrajectoryNode>();
  node->scan_index = scan_index;
  node->pose = p.pose;
  node->parent = std::move(p.trajectory);
  p.trajectory = std::move(node);
}

RbpfStep RbpfMapper::Process(int64_t scan_index, const RbpfScan& scan) {
  RbpfStep step;
  step.scan_index = scan_index;
  const core::Pose2 u = last_odom_.between(scan.odom_pose);
  std::vector<char> matched(particles_.size(), 0), doubted(particles_.size(), 0);
  pool_.ParallelFor(particles_.size(), [&](size_t i) {
    UpdateParticle(i, scan_index, scan, u, &matched, &doubted);
  });
  last_odom_ = scan.odom_pose;
  for (char m : matched) (m ? step.matched : step.fallbacks) += 1;
  for (char d : doubted) step.odometry_doubted += d;
  if (steps_ == 0) step.fallbacks = 0;

  // Normalise (log-sum-exp).
  double max_log = -std::numeric_limits<double>::infinity();
  for (const Particle& p : particles_) max_log = std::max(max_log, p.log_weight);
  double sum = 0;
  for (const Particle& p : particles_) sum += std::exp(p.log_weight - max_log);
  const double log_sum = max_log + std::log(sum);
  std::vector<double> w(particles_.size());
  for (size_t i = 0; i < particles_.size(); ++i) {
    particles_[i].log_weight -= log_sum;
    w[i] = std::exp(particles_[i].log_weight);
  }
  step.neff = EffectiveSampleSize(w);
  std::vector<core::Pose2> poses;
  for (const Particle& p : particles_) poses.push_back(p.pose);
  step.cloud_volume = ParticleCloudBoxVolume(poses);
  const bool resample = options_.filter.adaptive_resampling
                            ? step.neff < options_.filter.resample_threshold * double(particles_.size())
                            : true;
  if (resample && steps_ > 0) {
    step.parents = Resample();
    step.resampled = true;
  }
  ++steps_;
  return step;
}

std::vector<int> RbpfMapper::Resample() {
  std::vector<double> w(particles_.size());
  for (size_t i = 0; i < particles_.size(); ++i) w[i] = std::exp(particles_[i].log_weight);
  std::mt19937_64 rng = Generator(options_.filter.seed, steps_, -1);
  const std::vector<int> picks = LowVarianceResample(w, std::uniform_real_distribution<double>(0, 1)(rng));
  std::vector<Particle> next;
  next.reserve(particles_.size());
  const double uniform = -std::log(double(particles_.size()));
  for (int k : picks) {
    next.push_back(particles_[size_t(k)]);  // shares the map's tiles and the trajectory
    next.back().log_weight = uniform;
  }
  particles_ = std::move(next);
  ++resamplings_;
  return picks;
}

int RbpfMapper::BestParticle() const {
  int best = 0;
  for (size_t i = 1; i < particles_.size(); ++i) {
    if (particles_[i].log_weight > particles_[size_t(best)].log_weight) best = int(i);
  }
  return best;
}

int64_t RbpfMapper::MapBytesHeld() const {
  std::vector<const core::TiledOccupancyGrid*> grids;
  for (const Particle& p : particles_) grids.push_back(&p.map);
  return core::TiledOccupancyGrid::SharedBytes(grids);
}

int64_t RbpfMapper::MapBytesFullCopies() const {
  int64_t bytes = 0;
  for (const Particle& p : particles_) bytes += p.map.FullCopyBytes();
  return bytes;
}

std::vector<std::pair<int64_t, core::Pose2>> RbpfMapper::BestTrajectory() const {
  std::vector<std::pair<int64_t, core::Pose2>> out;
  for (const TrajectoryNode* n = particles_[size_t(BestParticle())].trajectory.get(); n != nullptr;
       n = n->parent.get()) {
    out.emplace_back(n->scan_index, n->pose);
  }
  std::reverse(out.begin(), out.end());
  return out;
}

double EffectiveSampleSize(const std::vector<double>& normalized_weights) {
  double sum_sq = 0;
  for (double w : normalized_weights) sum_sq += w * w;
  return sum_sq > 0 ? 1.0 / sum_sq : 0;
}

std::vector<int> LowVarianceResample(const std::vector<double>& normalized_weights, double u0) {
  const size_t n = normalized_weights.size();
  std::vector<int> picks;
  picks.reserve(n);
  double cumulative = normalized_weights.empty() ? 0 : normalized_weights[0];
  size_t k = 0;
  for (size_t i = 0; i < n; ++i) {
    const double target = (u0 + double(i)) / double(n);
    while (target > cumulative && k + 1 < n) cumulative += normalized_weights[++k];
    picks.push_back(int(k));
  }
  return picks;
}

double ParticleCloudBoxVolume(const std::vector<core::Pose2>& poses) {
  if (poses.size() < 2) return 0;
  std::vector<Eigen::Vector3d> v;
  v.reserve(poses.size());
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const core::Pose2& p : poses) {
    v.push_back(Relative(p, poses.front()));
    mean += v.back();
  }
  mean /= double(v.size());
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (const Eigen::Vector3d& x : v) cov += (x - mean) * (x - mean).transpose();
  cov /= double(v.size());
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov);
  const Eigen::Matrix3d axes = eig.eigenvectors();
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
  Eigen::Vector3d hi = -lo;
  for (const Eigen::Vector3d& x : v) {
    const Eigen::Vector3d q = axes.transpose() * (x - mean);
    lo = lo.cwiseMin(q);
    hi = hi.cwiseMax(q);
  }
  return (hi - lo).prod();
}

}  // namespace adit::frontend
