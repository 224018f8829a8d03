#include "core/odometry_perturb.h"

#include <cmath>
#include <fstream>
#include <numbers>
#include <sstream>
#include <string>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "core/carmen_reader.h"
#include "tests/core/temp_files.h"
#include "testing/source_dir.h"

namespace adit::core {
namespace {

using ::testing::HasSubstr;
constexpr double kDeg = std::numbers::pi / 180.0;

std::string Intel1000() { return std::string(ADIT_SOURCE_DIR) + "/data/test/intel_1000.clf.gz"; }

std::string TempPath(const std::string& name) { return testfiles::TempPath("perturb_" + name); }

std::string WriteTemp(const std::string& name, const std::string& contents) {
  return testfiles::WriteTemp("perturb_" + name, contents);
}

using testfiles::ReadText;

std::vector<std::string> Lines(const std::string& text) {
  std::vector<std::string> lines;
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line)) lines.push_back(line);
  return lines;
}

void ExpectPoseNear(const Pose2& a, const Pose2& b, double tol, const std::string& what) {
  EXPECT_NEAR(a.x(), b.x(), tol) << what;
  EXPECT_NEAR(a.y(), b.y(), tol) << what;
  EXPECT_NEAR(NormalizeAngle(a.theta() - b.theta()), 0.0, tol) << what;
}

PerturbedCarmenLog PerturbIntel(const OdometryPerturbation& p) {
  absl::StatusOr<PerturbedCarmenLog> log = PerturbCarmenLog(Intel1000(), p);
  EXPECT_TRUE(log.ok()) << log.status();
  return log.ok() ? std::move(*log) : PerturbedCarmenLog{};
}

TEST(OdometryPerturbTest, ZeroPerturbationReproducesPosesRangesAndTheFile) {
  const PerturbedCarmenLog log = PerturbIntel({});
  ASSERT_EQ(log.original.scans.size(), 1000u);
  ASSERT_EQ(log.perturbed.scans.size(), 1000u);
  ASSERT_EQ(log.perturbed.odometry.size(), log.original.odometry.size());
  EXPECT_GT(log.distance_m, 10.0);
  for (size_t i = 0; i < log.original.scans.size(); ++i) {
    const LaserScan& a = log.original.scans[i];
    const LaserScan& b = log.perturbed.scans[i];
    ExpectPoseNear(a.odom_pose, b.odom_pose, 1e-6, "odom " + std::to_string(i));
    ExpectPoseNear(a.laser_pose, b.laser_pose, 1e-6, "laser " + std::to_string(i));
    EXPECT_EQ(a.ranges_m, b.ranges_m) << i;
    EXPECT_EQ(a.time_s, b.time_s) << i;
  }
  for (size_t i = 0; i < log.original.odometry.size(); ++i) {
    ExpectPoseNear(log.original.odometry[i].pose, log.perturbed.odometry[i].pose, 1e-6,
                   "ODOM " + std::to_string(i));
  }
  // Written with the logs' 6 decimals, the identity perturbation gives back the file itself.
  const std::string out = TempPath("zero.clf.gz");
  ASSERT_TRUE(WritePerturbedCarmenLog(log, out).ok());
  EXPECT_TRUE(ReadText(out) == ReadText(Intel1000()));
}

TEST(OdometryPerturbTest, RotBiasAddsHeadingPerMetreAndKeepsTranslations) {
  OdometryPerturbation p;
  p.rot_bias_deg_per_m = 2.0;
  const PerturbedCarmenLog log = PerturbIntel(p);
  const auto& a = log.original.scans;
  const auto& b = log.perturbed.scans;
  ASSERT_EQ(a.size(), b.size());
  int moving = 0;
  for (size_t i = 1; i < a.size(); ++i) {
    const Pose2 d = a[i - 1].odom_pose.between(a[i].odom_pose);
    const Pose2 e = b[i - 1].odom_pose.between(b[i].odom_pose);
    const double s = std::hypot(d.x(), d.y());
    moving += s > 0.05;
    EXPECT_NEAR(NormalizeAngle(e.theta() - d.theta()), 2.0 * kDeg * s, 1e-9) << i;
    EXPECT_NEAR(std::hypot(e.x(), e.y()), s, 1e-9) << i;
    EXPECT_NEAR(e.x(), d.x(), 1e-9) << i;
    EXPECT_NEAR(e.y(), d.y(), 1e-9) << i;
  }
  EXPECT_GT(moving, 100);  // the check is not vacuous
  // The heading drifts by 2°/m over the whole path.
  const double drift = b.back().odom_pose.theta() - a.back().odom_pose.theta();
  EXPECT_NEAR(NormalizeAngle(drift - 2.0 * kDeg * log.distance_m), 0.0, 1e-6);
}

TEST(OdometryPerturbTest, TransScaleScalesIncrementLengthsOnly) {
  OdometryPerturbation p;
  p.trans_scale = 1.1;
  const PerturbedCarmenLog log = PerturbIntel(p);
  const auto& a = log.original.scans;
  const auto& b = log.perturbed.scans;
  for (size_t i = 1; i < a.size(); ++i) {
    const Pose2 d = a[i - 1].odom_pose.between(a[i].odom_pose);
    const Pose2 e = b[i - 1].odom_pose.between(b[i].odom_pose);
    EXPECT_NEAR(std::hypot(e.x(), e.y()), 1.1 * std::hypot(d.x(), d.y()), 1e-9) << i;
    EXPECT_NEAR(NormalizeAngle(e.theta() - d.theta()), 0.0, 1e-9) << i;
  }
  EXPECT_GT((b.back().odom_pose.translation() - a.back().odom_pose.translation()).norm(), 0.1);
}

TEST(OdometryPerturbTest, NoiseIsGaussianPerMetreAndDeterministicPerSeed) {
  OdometryPerturbation p;
  p.rot_noise_deg_per_m = 1.0;
  p.seed = 7;
  const PerturbedCarmenLog one = PerturbIntel(p);
  const PerturbedCarmenLog two = PerturbIntel(p);
  p.seed = 8;
  const PerturbedCarmenLog other = PerturbIntel(p);
  ASSERT_EQ(one.perturbed.scans.size(), other.perturbed.scans.size());
  double max_other = 0;
  for (size_t i = 0; i < one.perturbed.scans.size(); ++i) {
    const Pose2& x = one.perturbed.scans[i].laser_pose;
    const Pose2& y = two.perturbed.scans[i].laser_pose;
    EXPECT_EQ(x.x(), y.x());
    EXPECT_EQ(x.y(), y.y());
    EXPECT_EQ(x.theta(), y.theta());
    max_other = std::max(max_other, std::abs(NormalizeAngle(
                                        x.theta() - other.perturbed.scans[i].laser_pose.theta())));
  }
  EXPECT_GT(max_other, 1e-3);
  for (size_t i = 0; i < one.perturbed.odometry.size(); ++i) {
    EXPECT_EQ(one.perturbed.odometry[i].pose.theta(), two.perturbed.odometry[i].pose.theta());
  }
  // The heading change of each increment, divided by σ · length, is a standard normal sample.
  const auto& a = one.original.scans;
  const auto& b = one.perturbed.scans;
  double sum = 0, sum2 = 0;
  int count = 0;
  for (size_t i = 1; i < a.size(); ++i) {
    const Pose2 d = a[i - 1].odom_pose.between(a[i].odom_pose);
    const Pose2 e = b[i - 1].odom_pose.between(b[i].odom_pose);
    const double s = std::hypot(d.x(), d.y());
    EXPECT_NEAR(std::hypot(e.x(), e.y()), s, 1e-9);
    if (s < 0.02) continue;
    const double z = NormalizeAngle(e.theta() - d.theta()) / (1.0 * kDeg * s);
    sum += z;
    sum2 += z * z;
    ++count;
  }
  ASSERT_GT(count, 200);
  const double mean = sum / count;
  const double stddev = std::sqrt(sum2 / count - mean * mean);
  EXPECT_NEAR(mean, 0.0, 0.2);
  EXPECT_NEAR(stddev, 1.0, 0.15);
}

TEST(OdometryPerturbTest, WrittenLogReadsBackWithThePerturbedPoses) {
  OdometryPerturbation p;
  p.rot_bias_deg_per_m = 1.5;
  p.trans_scale = 0.95;
  p.rot_noise_deg_per_m = 0.5;
  p.seed = 42;
  const PerturbedCarmenLog log = PerturbIntel(p);
  for (const char* name : {"out.clf", "out.clf.gz"}) {
    const std::string out = TempPath(name);
    ASSERT_TRUE(WritePerturbedCarmenLog(log, out).ok()) << name;
    absl::StatusOr<CarmenLog> back = ReadCarmenLog(out, {.strict = true});
    ASSERT_TRUE(back.ok()) << back.status();
    ASSERT_EQ(back->scans.size(), log.perturbed.scans.size());
    ASSERT_EQ(back->odometry.size(), log.perturbed.odometry.size());
    EXPECT_EQ(back->params, log.original.params);
    EXPECT_EQ(back->stats.skipped, log.original.stats.skipped);
    for (size_t i = 0; i < back->scans.size(); ++i) {
      const LaserScan& s = back->scans[i];
      const LaserScan& t = log.perturbed.scans[i];
      ExpectPoseNear(s.odom_pose, t.odom_pose, 1e-6, "odom " + std::to_string(i));
      ExpectPoseNear(s.laser_pose, t.laser_pose, 1e-6, "laser " + std::to_string(i));
      EXPECT_EQ(s.ranges_m, t.ranges_m) << i;
      EXPECT_EQ(s.time_s, t.time_s) << i;
    }
    for (size_t i = 0; i < back->odometry.size(); ++i) {
      ExpectPoseNear(back->odometry[i].pose, log.perturbed.odometry[i].pose, 1e-6,
                     "ODOM " + std::to_string(i));
      EXPECT_EQ(back->odometry[i].tv_mps, log.original.odometry[i].tv_mps);
    }
    // Only pose fields changed: every line keeps its message, ranges, timestamps and host.
    const std::vector<std::string> in_lines = Lines(ReadText(Intel1000()));
    const std::vector<std::string> out_lines = Lines(ReadText(out));
    ASSERT_EQ(in_lines.size(), out_lines.size());
    for (size_t i = 0; i < in_lines.size(); ++i) {
      const bool flaser = in_lines[i].rfind("FLASER ", 0) == 0;
      const bool odom = in_lines[i].rfind("ODOM ", 0) == 0;
      if (!flaser && !odom) {
        EXPECT_EQ(in_lines[i], out_lines[i]) << i + 1;
        continue;
      }
      std::istringstream x(in_lines[i]), y(out_lines[i]);
      std::vector<std::string> tx, ty;
      for (std::string t; x >> t;) tx.push_back(t);
      for (std::string t; y >> t;) ty.push_back(t);
      ASSERT_EQ(tx.size(), ty.size()) << i + 1;
      const size_t pose_begin = flaser ? tx.size() - 9 : 1;
      const size_t pose_end = flaser ? tx.size() - 3 : 4;
      for (size_t j = 0; j < tx.size(); ++j) {
        if (j < pose_begin || j >= pose_end) {
          EXPECT_EQ(tx[j], ty[j]) << i + 1 << " field " << j;
        }
      }
    }
  }
}

// A hand-made log: ODOM before the first scan, between the scans, at the second scan and after
// it; an RLASER; a front laser mounted 0.2 m ahead of the base.
TEST(OdometryPerturbTest, OtherRecordsFollowTheFrontScanChainInFileOrder) {
  const std::string path = WriteTemp("synthetic.clf",
      "# header\r\n"
      "PARAM robot_rearlaser_offset -0.1 nohost 0\n"
      "ODOM -1.000000 0.000000 0.000000 0.3 0 0 0.5 nohost 0\n"
      "FLASER 3 1 2 3 0.200000 0.000000 0.000000 0.000000 0.000000 0.000000 1.0 nohost 1\n"
      "ODOM 0.500000 0.000000 0.000000 0.3 0 0 1.5 nohost 1\n"
      "RLASER 3 1 2 3 0.700000 0.000000 0.000000 0.700000 0.000000 0.000000 1.6 nohost 1\n"
      "UNKNOWNMSG 1 2 3\n"
      "FLASER 3 4 5 6 1.200000 0.000000 0.000000 1.000000 0.000000 0.000000 2.0 nohost 2\n"
      "ODOM 1.000000 0.000000 0.000000 0.3 0 0 2.0 nohost 2\n"
      "ODOM 2.000000 0.000000 0.000000 0.3 0 0 3.0 nohost 3");
  OdometryPerturbation p;
  p.trans_scale = 2.0;
  p.rot_bias_deg_per_m = 10.0;
  absl::StatusOr<PerturbedCarmenLog> log = PerturbCarmenLog(path, p);
  ASSERT_TRUE(log.ok()) << log.status();
  const CarmenLog& out = log->perturbed;
  ASSERT_EQ(out.scans.size(), 2u);
  ASSERT_EQ(out.rear_scans.size(), 1u);
  ASSERT_EQ(out.odometry.size(), 4u);
  const double b = 10.0 * kDeg;
  // Front chain: 1 m straight ahead becomes 2 m and a 10° turn.
  ExpectPoseNear(out.scans[0].odom_pose, Pose2(0, 0, 0), 1e-12, "scan 0");
  ExpectPoseNear(out.scans[1].odom_pose, Pose2(2, 0, b), 1e-12, "scan 1");
  ExpectPoseNear(out.scans[1].laser_pose, Pose2(2, 0, b) * Pose2(0.2, 0, 0), 1e-12, "laser 1");
  // Before the first scan: integrated backwards (1 m behind -> 2 m behind, heading -10°).
  ExpectPoseNear(out.odometry[0].pose, Pose2(2, 0, b).inverse(), 1e-12, "ODOM 0");
  // Between the scans: anchored to scan 0.
  ExpectPoseNear(out.odometry[1].pose, Pose2(1.0, 0, 0.5 * b), 1e-12, "ODOM 1");
  ExpectPoseNear(out.rear_scans[0].odom_pose, Pose2(1.4, 0, 0.7 * b), 1e-12, "RLASER");
  // The rear laser's pose keeps its logged offset (laser pose == odometry pose + PARAM offset).
  ExpectPoseNear(out.rear_scans[0].laser_pose, Pose2(1.4, 0, 0.7 * b) * Pose2(-0.1, 0, 0), 1e-12,
                 "RLASER laser");
  // At the second scan's pose: the second scan's perturbed pose; after it: anchored to it.
  ExpectPoseNear(out.odometry[2].pose, out.scans[1].odom_pose, 1e-12, "ODOM 2");
  ExpectPoseNear(out.odometry[3].pose, Pose2(2, 0, b) * Pose2(2, 0, b), 1e-12, "ODOM 3");

  const std::string written = TempPath("synthetic_out.clf");
  ASSERT_TRUE(WritePerturbedCarmenLog(*log, written).ok());
  const std::string text = ReadText(written);
  EXPECT_EQ(text.substr(0, 10), "# header\r\n");
  EXPECT_THAT(text, HasSubstr("\nUNKNOWNMSG 1 2 3\n"));
  EXPECT_NE(text.back(), '\n');  // the last line had no newline and still has none
  EXPECT_THAT(text, HasSubstr("FLASER 3 4 5 6 2.196962 0.034730 0.174533 2.000000 0.000000 "
                              "0.174533 2.0 nohost 2\n"));
  EXPECT_THAT(text, HasSubstr("RLASER 3 1 2 3 1.400000 0.000000 0.122173 1.400000 0.000000 "
                              "0.122173 1.6 nohost 1\n"));
  absl::StatusOr<CarmenLog> back = ReadCarmenLog(written, {.strict = true});
  ASSERT_TRUE(back.ok()) << back.status();
  ExpectPoseNear(back->scans[1].laser_pose, out.scans[1].laser_pose, 1e-6, "back laser 1");
  ExpectPoseNear(back->rear_scans[0].laser_pose, out.rear_scans[0].laser_pose, 1e-6, "back rear");
  ExpectPoseNear(back->odometry[3].pose, out.odometry[3].pose, 1e-6, "back ODOM 3");
}

TEST(OdometryPerturbTest, RobotLaserPosesAreRewrittenAndRemissionsKept) {
  // Laser 0.1 m ahead of the robot; 3 readings, 2 remissions.
  const std::string path = WriteTemp("robotlaser.clf",
      "ROBOTLASER1 0 -1.5708 3.14159 0.0174533 81.9 0.01 0 3 1.0 2.0 3.0 2 0.5 0.6 "
      "0.100000 0.000000 0.000000 0.000000 0.000000 0.000000 0.3 0.0 0.5 0.2 0.1 1.0 host 1.0\n"
      "ROBOTLASER1 0 -1.5708 3.14159 0.0174533 81.9 0.01 0 3 4.0 5.0 6.0 2 0.7 0.8 "
      "1.100000 0.000000 0.000000 1.000000 0.000000 0.000000 0.3 0.0 0.5 0.2 0.1 2.0 host 2.0\n");
  OdometryPerturbation p;
  p.trans_scale = 2.0;
  absl::StatusOr<PerturbedCarmenLog> log = PerturbCarmenLog(path, p);
  ASSERT_TRUE(log.ok()) << log.status();
  ASSERT_EQ(log->perturbed.scans.size(), 2u);
  ExpectPoseNear(log->perturbed.scans[1].odom_pose, Pose2(2, 0, 0), 1e-12, "robot 1");
  ExpectPoseNear(log->perturbed.scans[1].laser_pose, Pose2(2.1, 0, 0), 1e-12, "laser 1");
  const std::string written = TempPath("robotlaser_out.clf");
  ASSERT_TRUE(WritePerturbedCarmenLog(*log, written).ok());
  EXPECT_THAT(ReadText(written),
              HasSubstr("81.9 0.01 0 3 4.0 5.0 6.0 2 0.7 0.8 2.100000 0.000000 0.000000 2.000000 "
                        "0.000000 0.000000 0.3 0.0 0.5 0.2 0.1 2.0 host 2.0\n"));
  absl::StatusOr<CarmenLog> back = ReadCarmenLog(written, {.strict = true});
  ASSERT_TRUE(back.ok()) << back.status();
  ExpectPoseNear(back->scans[1].laser_pose, Pose2(2.1, 0, 0), 1e-9, "back laser 1");
  EXPECT_EQ(back->scans[1].ranges_m, log->original.scans[1].ranges_m);
}

TEST(OdometryPerturbTest, MalformedLineIsAnErrorNamingFileAndLine) {
  const std::string path = WriteTemp("malformed.clf",
      "# header\n"
      "FLASER 3 1 2 3 0 0 0 0 0 0 1.0 nohost 1\n"
      "FLASER 3 1 2 0 0 0 0 0 0 2.0 nohost 2\n");
  absl::StatusOr<PerturbedCarmenLog> log = PerturbCarmenLog(path, {});
  ASSERT_FALSE(log.ok());
  EXPECT_EQ(log.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(log.status().message(), HasSubstr(path + ":3:"));
  EXPECT_THAT(log.status().message(), HasSubstr("FLASER"));
}

TEST(OdometryPerturbTest, RefusesBadParametersAndLogsWithoutScans) {
  OdometryPerturbation p;
  p.trans_scale = 0;
  EXPECT_EQ(p.Validate().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_FALSE(PerturbCarmenLog(Intel1000(), p).ok());
  p = {};
  p.rot_noise_deg_per_m = -1;
  EXPECT_THAT(p.Validate().message(), HasSubstr("rot_noise"));
  p = {};
  p.rot_bias_deg_per_m = std::nan("");
  EXPECT_FALSE(p.Validate().ok());
  const std::string path = WriteTemp("odom_only.clf", "ODOM 0 0 0 0 0 0 1.0 nohost 1\n");
  absl::StatusOr<PerturbedCarmenLog> log = PerturbCarmenLog(path, {});
  ASSERT_FALSE(log.ok());
  EXPECT_THAT(log.status().message(), HasSubstr("no front-laser scans"));
  EXPECT_EQ(PerturbCarmenLog("/nonexistent/log.clf", {}).status().code(),
            absl::StatusCode::kNotFound);
}

}  // namespace
}  // namespace adit::core
