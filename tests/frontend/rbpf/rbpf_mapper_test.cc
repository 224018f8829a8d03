// The RBPF mapper's parts (motion model, N_eff, low-variance resampling, cloud volume, options)
// and the filter on a committed slice of the Intel log (data/test/intel_2000.clf.gz).
#include "frontend/rbpf/rbpf_mapper.h"

#include <cmath>
#include <numbers>
#include <random>

#include <gtest/gtest.h>

#include "core/carmen_reader.h"
#include "core/relations.h"
#include "frontend/rbpf/motion_input.h"
#include "frontend/rbpf/motion_model.h"
#include "frontend/rbpf/rbpf_options.h"
#include "frontend/rbpf/rbpf_run.h"
#include "testing/source_dir.h"

namespace adit::frontend {
namespace {

TEST(RbpfMotionModelTest, SamplesHaveTheOdometryMeanAndTheModelsSpread) {
  RbpfOptions options;
  const MotionModel motion(options);
  const core::Pose2 previous(2.0, -1.0, 0.7), u(0.5, 0.02, 0.2);
  const Eigen::Vector3d sigma = motion.Sigma(u);
  EXPECT_NEAR(sigma.x(), 0.1 * 0.5 + 0.2 * 0.2 + 0.03 * 0.02, 1e-12);
  EXPECT_NEAR(sigma.z(), 0.1 * std::hypot(0.5, 0.02) + 0.2 * 0.2, 1e-12);
  std::mt19937_64 rng(7);
  constexpr int kSamples = 20000;
  Eigen::Vector3d sum = Eigen::Vector3d::Zero(), sum_sq = Eigen::Vector3d::Zero();
  for (int i = 0; i < kSamples; ++i) {
    const core::Pose2 d = previous.between(motion.Sample(previous, u, &rng));
    const Eigen::Vector3d e(d.x() - u.x(), d.y() - u.y(), core::NormalizeAngle(d.theta() - u.theta()));
    sum += e;
    sum_sq += e.cwiseProduct(e);
  }
  const Eigen::Vector3d mean = sum / kSamples;
  const Eigen::Vector3d std_dev = (sum_sq / kSamples - mean.cwiseProduct(mean)).cwiseSqrt();
  for (int k = 0; k < 3; ++k) {
    EXPECT_NEAR(mean[k], 0, 4 * sigma[k] / std::sqrt(kSamples)) << k;
    EXPECT_NEAR(std_dev[k] / sigma[k], 1.0, 0.03) << k;
  }
}

TEST(RbpfMotionModelTest, DensityPeaksAtTheOdometryAndIsANormalisedGaussian) {
  RbpfOptions gaussian;
  const MotionModel motion(gaussian);
  const core::Pose2 previous(1.0, 1.0, -0.4), u(0.6, 0.0, -0.1);
  const Eigen::Vector3d sigma = motion.Sigma(u);
  const double peak = motion.LogDensity(previous * u, previous, u);
  EXPECT_NEAR(peak, -std::log(sigma.prod()) - 1.5 * std::log(2 * std::numbers::pi), 1e-9);
  const core::Pose2 off = previous * core::Pose2(u.x() + sigma.x(), u.y(), u.theta());
  EXPECT_NEAR(motion.LogDensity(off, previous, u), peak - 0.5, 1e-9);
  // A still robot still gets the minimum spread (no zero variance).
  EXPECT_GT(motion.Sigma(core::Pose2()).minCoeff(), 0);
  EXPECT_NEAR(motion.Mahalanobis2(off, previous, u), 1.0, 1e-9);
}

TEST(RbpfWeightsTest, EffectiveSampleSizeIsNForUniformAndOneForASingleParticle) {
  EXPECT_DOUBLE_EQ(EffectiveSampleSize(std::vector<double>(30, 1.0 / 30)), 30);
  std::vector<double> one(30, 0.0);
  one[4] = 1;
  EXPECT_DOUBLE_EQ(EffectiveSampleSize(one), 1);
  EXPECT_NEAR(EffectiveSampleSize({0.5, 0.5, 0, 0}), 2, 1e-12);
}

TEST(RbpfWeightsTest, LowVarianceResamplingDrawsEachParticleFloorOrCeilOfNTimesItsWeight) {
  const std::vector<double> w = {0.05, 0.4, 0.0, 0.3, 0.25};
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u0(0, 1);
  for (int trial = 0; trial < 100; ++trial) {
    const std::vector<int> picks = LowVarianceResample(w, u0(rng));
    ASSERT_EQ(picks.size(), w.size());
    std::vector<int> count(w.size(), 0);
    for (int k : picks) ++count[size_t(k)];
    for (size_t i = 0; i < w.size(); ++i) {
      const double expected = double(w.size()) * w[i];
      EXPECT_GE(count[i], int(std::floor(expected - 1e-9))) << i;
      EXPECT_LE(count[i], int(std::ceil(expected + 1e-9))) << i;
    }
    EXPECT_EQ(count[2], 0);  // a zero-weight particle never survives
    EXPECT_TRUE(std::is_sorted(picks.begin(), picks.end()));
  }
}

TEST(RbpfCloudTest, BoxVolumeIsTheProductOfTheOrientedExtents) {
  // The 8 corners of a 2 m × 0.5 m × 0.2 rad box, rotated by 30° in the plane and moved.
  const double c = std::cos(0.52), s = std::sin(0.52);
  std::vector<core::Pose2> poses;
  for (double a : {-1.0, 1.0}) {
    for (double b : {-0.25, 0.25}) {
      for (double t : {-0.1, 0.1}) poses.emplace_back(5 + c * a - s * b, -2 + s * a + c * b, 3.1 + t);
    }
  }
  // θ wraps across ±π (3.0 .. 3.2): the volume must not see a 2π jump.
  EXPECT_NEAR(ParticleCloudBoxVolume(poses), 2.0 * 0.5 * 0.2, 1e-9);
  EXPECT_EQ(ParticleCloudBoxVolume({core::Pose2(1, 2, 3)}), 0);
}

TEST(RbpfOptionsTest, DefaultsValidateAndRoundTripThroughJson) {
  const RbpfOptions defaults;
  ASSERT_TRUE(defaults.Validate().ok());
  auto back = RbpfOptionsFromJson(RbpfOptionsToJson(defaults), "test");
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(RbpfOptionsToJson(*back), RbpfOptionsToJson(defaults));
}

TEST(RbpfOptionsTest, ShippedConfigurationIsTheDefaults) {
  auto shipped = LoadRbpfOptions(std::string(ADIT_SOURCE_DIR) + "/config/rbpf.json");
  ASSERT_TRUE(shipped.ok()) << shipped.status();
  EXPECT_EQ(RbpfOptionsToJson(*shipped), RbpfOptionsToJson(RbpfOptions{}));
}

TEST(RbpfOptionsTest, BadValuesAndUnknownKeysNameTheKey) {
  auto sigma = RbpfOptionsFromJson(R"({"motion_model": {"min_sigma_m": 0}})", "cfg.json");
  ASSERT_FALSE(sigma.ok());
  EXPECT_NE(sigma.status().message().find("min_sigma_m"), std::string::npos);
  auto unknown = RbpfOptionsFromJson(R"({"particle": 30})", "cfg.json");
  ASSERT_FALSE(unknown.ok());
  EXPECT_NE(unknown.status().message().find("cfg.json"), std::string::npos);
  EXPECT_NE(unknown.status().message().find("\"particle\""), std::string::npos);
  auto zero = RbpfOptionsFromJson(R"({"filter": {"particles": 0}})", "cfg.json");
  ASSERT_FALSE(zero.ok());
  EXPECT_NE(zero.status().message().find("particles"), std::string::npos);
  auto threshold = RbpfOptionsFromJson(R"({"filter": {"resample_threshold": 1.5}})", "cfg.json");
  ASSERT_FALSE(threshold.ok());
  EXPECT_NE(threshold.status().message().find("resample_threshold"), std::string::npos);
  auto source = RbpfOptionsFromJson(R"({"motion_input": {"source": "laser"}})", "cfg.json");
  ASSERT_FALSE(source.ok());
  EXPECT_NE(source.status().message().find("motion_input.source"), std::string::npos);
  EXPECT_NE(source.status().message().find("\"laser\""), std::string::npos);
  auto not_string = RbpfOptionsFromJson(R"({"motion_input": {"source": 1}})", "cfg.json");
  ASSERT_FALSE(not_string.ok());
  EXPECT_NE(not_string.status().message().find("must be a string"), std::string::npos);
}

// The committed Intel slice: 2000 scans (~6 min of data) and its relations.
class RbpfLogTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    auto log = core::ReadCarmenLog(std::string(ADIT_SOURCE_DIR) + "/data/test/intel_2000.clf.gz");
    ASSERT_TRUE(log.ok()) << log.status();
    scans_ = new std::vector<core::LaserScan>(log->scans);
    auto relations = core::ReadRelations(std::string(ADIT_SOURCE_DIR) + "/data/test/intel_2000.relations");
    ASSERT_TRUE(relations.ok()) << relations.status();
    relations_ = new std::vector<core::Relation>(*relations);
  }
  static void TearDownTestSuite() {
    delete scans_;
    delete relations_;
  }
  static std::vector<core::LaserScan> Head(size_t n) {
    return std::vector<core::LaserScan>(scans_->begin(), scans_->begin() + std::min(n, scans_->size()));
  }
  static std::vector<core::LaserScan>* scans_;
  static std::vector<core::Relation>* relations_;
};
std::vector<core::LaserScan>* RbpfLogTest::scans_ = nullptr;
std::vector<core::Relation>* RbpfLogTest::relations_ = nullptr;

TEST_F(RbpfLogTest, ImprovedProposalBeatsThePlainOdometryProposal) {
  RbpfOptions improved;
  improved.filter.particles = 8;
  RbpfOptions plain = improved;
  plain.filter.improved_proposal = false;
  plain.filter.adaptive_resampling = false;
  auto a = RunRbpf(*scans_, improved);
  auto b = RunRbpf(*scans_, plain);
  ASSERT_TRUE(a.ok() && b.ok());
  ASSERT_EQ(a->trajectory.size(), scans_->size());
  const core::RelationsResult ea = core::EvaluateRelations(a->trajectory, *relations_);
  const core::RelationsResult eb = core::EvaluateRelations(b->trajectory, *relations_);
  ASSERT_GT(ea.pairs, 100);
  EXPECT_EQ(ea.missing, 0);
  EXPECT_LT(ea.trans_mean_m, 0.08);
  // Measured (8 particles, seed 1): 0.033 m against 0.056 m.
  EXPECT_LT(ea.trans_mean_m * 1.3, eb.trans_mean_m) << ea.trans_mean_m << " vs " << eb.trans_mean_m;
  EXPECT_GT(a->matched, 10 * a->fallbacks);
  EXPECT_EQ(b->matched, 0);
}

TEST_F(RbpfLogTest, PlainProposalSpreadsTheCloudMoreThanTheImprovedOne) {
  RbpfOptions improved;
  improved.filter.particles = 6;
  improved.filter.resample_threshold = 0;  // no resampling: the clouds' spread is the proposals'
  RbpfOptions plain = improved;
  plain.filter.improved_proposal = false;
  const std::vector<core::LaserScan> head = Head(300);
  auto a = RunRbpf(head, improved);
  auto b = RunRbpf(head, plain);
  ASSERT_TRUE(a.ok() && b.ok());
  ASSERT_EQ(a->steps.size(), b->steps.size());
  EXPECT_LT(a->steps.back().cloud_volume * 10, b->steps.back().cloud_volume)
      << a->steps.back().cloud_volume << " vs " << b->steps.back().cloud_volume;
}

TEST_F(RbpfLogTest, MatchingAlsoFromThePreviousPoseStillMapsTheSlice) {
  RbpfOptions options;
  options.filter.particles = 4;
  options.matcher.from_previous_pose = true;
  auto run = RunRbpf(*scans_, options);
  ASSERT_TRUE(run.ok());
  EXPECT_LT(core::EvaluateRelations(run->trajectory, *relations_).trans_mean_m, 0.08);
}

TEST_F(RbpfLogTest, ResamplesOnlyBelowTheThresholdOrEveryStepWhenAsked) {
  RbpfOptions options;
  options.filter.particles = 6;
  const std::vector<core::LaserScan> head = Head(500);
  auto adaptive = RunRbpf(head, options);
  ASSERT_TRUE(adaptive.ok());
  int64_t below = 0;
  for (size_t k = 1; k < adaptive->steps.size(); ++k) {
    const RbpfStep& s = adaptive->steps[k];
    EXPECT_EQ(s.resampled, s.neff < 0.5 * options.filter.particles) << k;
    below += s.resampled;
  }
  EXPECT_EQ(adaptive->resamplings, below);
  options.filter.resample_threshold = 0;
  auto never = RunRbpf(head, options);
  ASSERT_TRUE(never.ok());
  EXPECT_EQ(never->resamplings, 0);
  options.filter.adaptive_resampling = false;
  auto always = RunRbpf(head, options);
  ASSERT_TRUE(always.ok());
  EXPECT_EQ(always->resamplings, int64_t(always->steps.size()) - 1);  // all but the first scan
  EXPECT_LT(adaptive->resamplings, always->resamplings);
}

TEST_F(RbpfLogTest, ResultIsDeterministicAndIndependentOfTheThreadCount) {
  RbpfOptions options;
  options.filter.particles = 5;
  options.filter.threads = 1;
  const std::vector<core::LaserScan> head = Head(400);
  auto one = RunRbpf(head, options);
  options.filter.threads = 2;
  auto two = RunRbpf(head, options);
  options.filter.seed = 2;
  auto other_seed = RunRbpf(head, options);
  ASSERT_TRUE(one.ok() && two.ok() && other_seed.ok());
  ASSERT_EQ(one->trajectory.size(), two->trajectory.size());
  bool differs = false;
  for (size_t i = 0; i < one->trajectory.size(); ++i) {
    ASSERT_EQ(one->trajectory[i].pose.vector(), two->trajectory[i].pose.vector()) << i;
    differs |= one->trajectory[i].pose.vector() != other_seed->trajectory[i].pose.vector();
  }
  EXPECT_TRUE(differs);
}

TEST_F(RbpfLogTest, EveryScanGetsAPoseAndOnlyMovingScansAreProcessed) {
  RbpfOptions options;
  options.filter.particles = 3;
  options.filter.adaptive_resampling = false;  // resampled copies share their maps' tiles
  options.processing.interpolate_between_processed = false;
  const std::vector<core::LaserScan> head = Head(300);
  auto run = RunRbpf(head, options);
  ASSERT_TRUE(run.ok());
  ASSERT_EQ(run->trajectory.size(), head.size());
  ASSERT_GT(run->steps.size(), 5u);
  EXPECT_LT(run->steps.size(), head.size() / 3);
  EXPECT_EQ(run->steps.front().scan_index, 0);
  for (size_t k = 1; k < run->steps.size(); ++k) {
    const core::Pose2 moved = head[size_t(run->steps[k - 1].scan_index)].odom_pose.between(
        head[size_t(run->steps[k].scan_index)].odom_pose);
    EXPECT_TRUE(moved.translation().norm() >= options.processing.linear_update_m ||
                std::abs(moved.theta()) >= options.processing.angular_update_rad) << k;
  }
  // An unprocessed scan's pose is its processed predecessor's plus the path between them (the
  // front-end's local trajectory, interpolate_with_front_end).
  auto motion = ComputeMotionInput(head, options, FrontendOptions{});
  ASSERT_TRUE(motion.ok());
  const std::vector<core::Pose2>& path = motion->front_end_poses;
  ASSERT_EQ(path.size(), head.size());
  const int64_t p = run->steps[3].scan_index;
  const auto& t = run->trajectory;
  const core::Pose2 expected = t[size_t(p)].pose * path[size_t(p)].between(path[size_t(p) + 1]);
  if (run->steps[4].scan_index != p + 1) {
    EXPECT_NEAR((t[size_t(p) + 1].pose.translation() - expected.translation()).norm(), 0, 1e-9);
  }
  for (size_t i = 0; i < head.size(); ++i) EXPECT_EQ(t[i].time_s, head[i].time_s);
  EXPECT_LT(run->map_bytes_held, run->map_bytes_full_copies);
  EXPECT_EQ(run->steps.front().cloud_volume, 0);  // every particle starts at the same pose
  for (size_t k = 1; k < run->steps.size(); ++k) {
    EXPECT_TRUE(std::isfinite(run->steps[k].cloud_volume));
    EXPECT_GE(run->steps[k].neff, 1 - 1e-9);
    EXPECT_LE(run->steps[k].neff, options.filter.particles + 1e-9);
  }
  EXPECT_GT(run->map.width(), 100);
}

TEST_F(RbpfLogTest, UnprocessedScansBlendTheMotionFromBothProcessedNeighbours) {
  RbpfOptions options;
  options.filter.particles = 3;
  const std::vector<core::LaserScan> head = Head(300);
  auto blended = RunRbpf(head, options);
  options.processing.interpolate_between_processed = false;
  auto forward = RunRbpf(head, options);
  ASSERT_TRUE(blended.ok() && forward.ok());
  const auto& b = blended->trajectory;
  const auto& f = forward->trajectory;
  // The path between the scans: the front-end's local trajectory (interpolate_with_front_end).
  auto motion = ComputeMotionInput(head, options, FrontendOptions{});
  ASSERT_TRUE(motion.ok());
  ASSERT_EQ(motion->front_end_poses.size(), head.size());
  const std::vector<core::Pose2>& odom = motion->front_end_poses;
  // The processed scans' poses are the filter's, the same either way.
  for (const RbpfStep& s : blended->steps) {
    EXPECT_EQ(b[size_t(s.scan_index)].pose.vector(), f[size_t(s.scan_index)].pose.vector()) << s.scan_index;
  }
  // A scan between processed a and c: forward from a, back from c, weighted by the path.
  int checked = 0;
  for (size_t k = 0; k + 1 < blended->steps.size() && checked < 20; ++k) {
    const size_t a = size_t(blended->steps[k].scan_index), c = size_t(blended->steps[k + 1].scan_index);
    if (c < a + 2) continue;
    const size_t i = (a + c) / 2;
    const core::Pose2 from_a = b[a].pose * odom[a].between(odom[i]);
    const core::Pose2 from_c = b[c].pose * odom[c].between(odom[i]);
    EXPECT_NEAR((f[i].pose.translation() - from_a.translation()).norm(), 0, 1e-9);
    // On the segment between the two (at a's end while the odometry has not moved since a).
    const Eigen::Vector2d d = from_c.translation() - from_a.translation();
    const Eigen::Vector2d e = b[i].pose.translation() - from_a.translation();
    if (d.norm() < 1e-6) continue;
    const double t = e.dot(d) / d.squaredNorm();
    EXPECT_GE(t, -1e-9) << i;
    EXPECT_LT(t, 1.0) << i;
    EXPECT_NEAR((e - t * d).norm(), 0, 1e-9) << i;
    checked += t > 0.05;
  }
  EXPECT_GT(checked, 5);
  // After the last processed scan, forward only.
  EXPECT_EQ(b.back().pose.vector(), f.back().pose.vector());
}

TEST_F(RbpfLogTest, InvalidOptionsAndEmptyInputAreErrors) {
  RbpfOptions bad;
  bad.filter.particles = 0;
  EXPECT_FALSE(RunRbpf(Head(10), bad).ok());
  EXPECT_FALSE(RunRbpf({}, RbpfOptions{}).ok());
}

}  // namespace
}  // namespace adit::frontend
