#include "core/log_split.h"

#include <cmath>
#include <fstream>
#include <numbers>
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

std::string Intel1000() { return std::string(ADIT_SOURCE_DIR) + "/data/test/intel_1000.clf.gz"; }

std::string TempPath(const std::string& name) { return testfiles::TempPath("split_" + name); }

std::string WriteTemp(const std::string& name, const std::string& contents) {
  return testfiles::WriteTemp("split_" + name, contents);
}

using testfiles::ReadText;

bool IsGzip(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  char magic[2] = {0, 0};
  in.read(magic, 2);
  return in && (unsigned char)magic[0] == 0x1f && (unsigned char)magic[1] == 0x8b;
}

void ExpectPoseNear(const Pose2& a, const Pose2& b, double tol, const std::string& what) {
  EXPECT_NEAR(a.x(), b.x(), tol) << what;
  EXPECT_NEAR(a.y(), b.y(), tol) << what;
  EXPECT_NEAR(NormalizeAngle(a.theta() - b.theta()), 0.0, tol) << what;
}

CarmenLog ReadIntel() {
  absl::StatusOr<CarmenLog> log = ReadCarmenLog(Intel1000(), {.strict = true});
  EXPECT_TRUE(log.ok()) << log.status();
  return log.ok() ? std::move(*log) : CarmenLog{};
}

TEST(LogSplitTest, PlanCutsNearEqualConsecutiveRangesWithOverlap) {
  absl::StatusOr<std::vector<LogPartRange>> plan = PlanLogSplit(1000, {.parts = 3});
  ASSERT_TRUE(plan.ok()) << plan.status();
  ASSERT_EQ(plan->size(), 3u);
  EXPECT_EQ((*plan)[0].first_scan, 0);
  EXPECT_EQ((*plan)[0].scans, 334);
  EXPECT_EQ((*plan)[1].first_scan, 334);
  EXPECT_EQ((*plan)[1].scans, 333);
  EXPECT_EQ((*plan)[2].first_scan, 667);
  EXPECT_EQ((*plan)[2].scans, 333);
  // K shared scans at each boundary: every part but the last takes the next part's first K.
  plan = PlanLogSplit(1000, {.parts = 3, .overlap_scans = 10});
  ASSERT_TRUE(plan.ok()) << plan.status();
  EXPECT_EQ((*plan)[0].scans, 344);
  EXPECT_EQ((*plan)[1].first_scan, 334);
  EXPECT_EQ((*plan)[1].scans, 343);
  EXPECT_EQ((*plan)[2].first_scan, 667);
  EXPECT_EQ((*plan)[2].scans, 333);
  plan = PlanLogSplit(5, {.parts = 5});
  ASSERT_TRUE(plan.ok());
  for (int p = 0; p < 5; ++p) EXPECT_EQ((*plan)[size_t(p)].scans, 1);
}

TEST(LogSplitTest, PartsAreRebasedToTheirFirstOdometryAndKeepRelativePosesAndTimes) {
  const CarmenLog log = ReadIntel();
  ASSERT_EQ(log.scans.size(), 1000u);
  for (int parts : {2, 3}) {
    absl::StatusOr<std::vector<CarmenLog>> split = SplitCarmenLog(log, {.parts = parts});
    ASSERT_TRUE(split.ok()) << split.status();
    ASSERT_EQ(split->size(), size_t(parts));
    size_t scans = 0, odometry = 0;
    for (size_t p = 0; p < split->size(); ++p) {
      const CarmenLog& part = (*split)[p];
      const std::string what = std::to_string(parts) + " parts, part " + std::to_string(p);
      ASSERT_FALSE(part.scans.empty()) << what;
      EXPECT_EQ(part.stats.front_scans, int64_t(part.scans.size())) << what;
      EXPECT_EQ(part.params, log.params);
      ExpectPoseNear(part.scans.front().odom_pose, Pose2(), 1e-6, what + " first odom");
      for (size_t i = 0; i < part.scans.size(); ++i) {
        const LaserScan& s = part.scans[i];
        const LaserScan& o = log.scans[scans + i];
        EXPECT_EQ(s.time_s, o.time_s) << what << " scan " << i;
        EXPECT_EQ(s.sequence, int64_t(i));
        EXPECT_EQ(s.ranges_m, o.ranges_m);
        if (i == 0) continue;
        ExpectPoseNear(part.scans[i - 1].odom_pose.between(s.odom_pose),
                       log.scans[scans + i - 1].odom_pose.between(o.odom_pose), 1e-5,
                       what + " odom step " + std::to_string(i));
        ExpectPoseNear(part.scans[i - 1].laser_pose.between(s.laser_pose),
                       log.scans[scans + i - 1].laser_pose.between(o.laser_pose), 1e-5,
                       what + " laser step " + std::to_string(i));
      }
      // Each ODOM record keeps its pose relative to the part's first scan.
      const Pose2& f0 = log.scans[scans].odom_pose;
      for (size_t i = 0; i < part.odometry.size(); ++i) {
        const OdometryReading& r = part.odometry[i];
        const OdometryReading& o = log.odometry[odometry + i];
        EXPECT_EQ(r.time_s, o.time_s);
        EXPECT_EQ(r.tv_mps, o.tv_mps);
        ExpectPoseNear(r.pose, f0.between(o.pose), 1e-9, what + " ODOM " + std::to_string(i));
      }
      scans += part.scans.size();
      odometry += part.odometry.size();
    }
    EXPECT_EQ(scans, log.scans.size()) << parts;        // no overlap: the counts add up
    EXPECT_EQ(odometry, log.odometry.size()) << parts;  // and every ODOM is in one part
  }
}

TEST(LogSplitTest, OverlapScansAreSharedAtEachBoundaryInBothFrames) {
  const CarmenLog log = ReadIntel();
  absl::StatusOr<std::vector<CarmenLog>> split =
      SplitCarmenLog(log, {.parts = 3, .overlap_scans = 10});
  ASSERT_TRUE(split.ok()) << split.status();
  const std::vector<CarmenLog>& parts = *split;
  ASSERT_EQ(parts[0].scans.size(), 344u);
  ASSERT_EQ(parts[1].scans.size(), 343u);
  ASSERT_EQ(parts[2].scans.size(), 333u);
  for (size_t p = 0; p + 1 < parts.size(); ++p) {
    const CarmenLog& a = parts[p];
    const CarmenLog& b = parts[p + 1];
    // The same 10 scans, each in its part's frame: one fixed transform maps one onto the other.
    const Pose2 a_from_b = a.scans[a.scans.size() - 10].odom_pose;
    for (size_t k = 0; k < 10; ++k) {
      const LaserScan& x = a.scans[a.scans.size() - 10 + k];
      const LaserScan& y = b.scans[k];
      EXPECT_EQ(x.time_s, y.time_s);
      ExpectPoseNear(x.odom_pose, a_from_b * y.odom_pose, 1e-9, "shared " + std::to_string(k));
    }
    // The ODOM records between the shared scans are in both parts.
    EXPECT_GT(a.odometry_lines.back(), b.odometry_lines.front());
  }
}

// ODOM before the first scan, between the scans, an RLASER, a comment and a PARAM between them,
// and an unknown message; the robot turns left by 90° between scans 1 and 2.
constexpr char kSynthetic[] =
    "# header\n"
    "PARAM robot_frontlaser_offset 0.0 nohost 0\n"
    "ODOM 0.500000 0.000000 0.000000 0.3 0 0 0.5 nohost 0\n"
    "FLASER 3 1 2 3 1.000000 0.000000 0.000000 1.000000 0.000000 0.000000 1.0 nohost 1\n"
    "ODOM 1.500000 0.000000 0.000000 0.3 0 0 1.5 nohost 1\n"
    "# a comment\n"
    "FLASER 3 4 5 6 2.000000 0.000000 0.000000 2.000000 0.000000 0.000000 2.0 nohost 2\n"
    "PARAM laser_front_laser_max_range 50.0 nohost 2\n"
    "RLASER 3 1 2 3 2.000000 0.500000 1.570796 2.000000 0.500000 1.570796 2.5 nohost 2\n"
    "UNKNOWNMSG 1 2 3\n"
    "FLASER 3 7 8 9 2.000000 1.000000 1.570796 2.000000 1.000000 1.570796 1.9 nohost 3\n"
    "ODOM 2.000000 2.000000 1.570796 0.3 0 0 3.0 nohost 3\n"
    "FLASER 3 7 8 9 2.000000 2.000000 1.570796 2.000000 2.000000 1.570796 3.0 nohost 4\n";

TEST(LogSplitTest, RearScansAndOdometryFollowTheFileOrderAndFilesKeepHeaderAndParams) {
  const std::string path = WriteTemp("synthetic.clf", kSynthetic);
  absl::StatusOr<CarmenLog> log = ReadCarmenLog(path, {.strict = true});
  ASSERT_TRUE(log.ok()) << log.status();
  ASSERT_EQ(log->scans.size(), 4u);
  absl::StatusOr<std::vector<CarmenLog>> split = SplitCarmenLog(*log, {.parts = 2});
  ASSERT_TRUE(split.ok()) << split.status();
  const CarmenLog& a = (*split)[0];
  const CarmenLog& b = (*split)[1];
  ASSERT_EQ(a.scans.size(), 2u);
  ASSERT_EQ(b.scans.size(), 2u);
  // Part 0 from the start of the file: both ODOM before and after its first scan.
  ASSERT_EQ(a.odometry.size(), 2u);
  ExpectPoseNear(a.odometry[0].pose, Pose2(-0.5, 0, 0), 1e-12, "ODOM before the first scan");
  ExpectPoseNear(a.odometry[1].pose, Pose2(0.5, 0, 0), 1e-12, "ODOM 1");
  ExpectPoseNear(a.scans[1].odom_pose, Pose2(1, 0, 0), 1e-12, "scan 1");
  // The RLASER after scan 1 goes to part 0, although its timestamp is after part 1's first scan
  // (1.9 s: the timestamps run backwards there).
  ASSERT_EQ(a.rear_scans.size(), 1u);
  EXPECT_TRUE(b.rear_scans.empty());
  ExpectPoseNear(a.rear_scans[0].odom_pose, Pose2(1, 0.5, std::numbers::pi / 2), 1e-6, "RLASER");
  // Part 1 starts at (2, 1, 90°): its second scan is 1 m straight ahead.
  ExpectPoseNear(b.scans[0].odom_pose, Pose2(), 1e-12, "part 1 first");
  ExpectPoseNear(b.scans[1].odom_pose, Pose2(1, 0, 0), 1e-6, "part 1 second");
  ASSERT_EQ(b.odometry.size(), 1u);
  ExpectPoseNear(b.odometry[0].pose, Pose2(1, 0, 0), 1e-6, "part 1 ODOM");
  EXPECT_EQ(b.odometry[0].sequence, 0);
  EXPECT_EQ(b.scans[0].time_s, 1.9);

  const std::string prefix = TempPath("synthetic_part.clf");
  absl::StatusOr<std::vector<SplitLogFile>> files = WriteSplitCarmenLog(path, {.parts = 2}, prefix);
  ASSERT_TRUE(files.ok()) << files.status();
  ASSERT_EQ(files->size(), 2u);
  EXPECT_EQ((*files)[1].path, TempPath("synthetic_part1.clf"));
  EXPECT_EQ(ReadText((*files)[0].path),
            "# header\n"
            "PARAM robot_frontlaser_offset 0.0 nohost 0\n"
            "ODOM -0.500000 0.000000 0.000000 0.3 0 0 0.5 nohost 0\n"
            "FLASER 3 1 2 3 0.000000 0.000000 0.000000 0.000000 0.000000 0.000000 1.0 nohost 1\n"
            "ODOM 0.500000 0.000000 0.000000 0.3 0 0 1.5 nohost 1\n"
            "# a comment\n"
            "FLASER 3 4 5 6 1.000000 0.000000 0.000000 1.000000 0.000000 0.000000 2.0 nohost 2\n"
            "PARAM laser_front_laser_max_range 50.0 nohost 2\n"
            "RLASER 3 1 2 3 1.000000 0.500000 1.570796 1.000000 0.500000 1.570796 2.5 nohost 2\n"
            "UNKNOWNMSG 1 2 3\n");
  // Part 1: the header, the PARAM from part 0's span (its scans parse as in the input), its span.
  EXPECT_EQ(ReadText((*files)[1].path),
            "# header\n"
            "PARAM robot_frontlaser_offset 0.0 nohost 0\n"
            "PARAM laser_front_laser_max_range 50.0 nohost 2\n"
            "FLASER 3 7 8 9 0.000000 0.000000 0.000000 0.000000 0.000000 0.000000 1.9 nohost 3\n"
            "ODOM 1.000000 0.000000 0.000000 0.3 0 0 3.0 nohost 3\n"
            "FLASER 3 7 8 9 1.000000 0.000000 0.000000 1.000000 0.000000 0.000000 3.0 nohost 4\n");
  EXPECT_EQ((*files)[1].range.first_scan, 2);
  EXPECT_EQ((*files)[1].range.scans, 2);
  EXPECT_EQ((*files)[1].odometry, 1);
  EXPECT_EQ((*files)[0].rear_scans, 1);
  EXPECT_EQ((*files)[1].first_time_s, 1.9);
  EXPECT_EQ((*files)[1].last_time_s, 3.0);
  ExpectPoseNear((*files)[1].odom_from_part, Pose2(2, 1, 1.570796), 1e-12, "odom_from_part");
  absl::StatusOr<CarmenLog> back = ReadCarmenLog((*files)[1].path, {.strict = true});
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->scans[0].max_range_m, 50.0);
}

TEST(LogSplitTest, WrittenPartsReadBackAsTheInMemorySplit) {
  const CarmenLog log = ReadIntel();
  const LogSplitOptions options{.parts = 3, .overlap_scans = 5};
  absl::StatusOr<std::vector<CarmenLog>> split = SplitCarmenLog(log, options);
  ASSERT_TRUE(split.ok()) << split.status();
  for (const char* prefix : {"intel_part.clf.gz", "intel_plain.clf"}) {
    absl::StatusOr<std::vector<SplitLogFile>> files =
        WriteSplitCarmenLog(Intel1000(), options, TempPath(prefix));
    ASSERT_TRUE(files.ok()) << files.status();
    ASSERT_EQ(files->size(), 3u);
    for (size_t p = 0; p < files->size(); ++p) {
      const SplitLogFile& f = (*files)[p];
      const CarmenLog& part = (*split)[p];
      const std::string what = std::string(prefix) + " part " + std::to_string(p);
      EXPECT_EQ(IsGzip(f.path), std::string(prefix).ends_with(".gz")) << what;
      EXPECT_EQ(f.range.scans, int64_t(part.scans.size())) << what;
      EXPECT_EQ(f.odometry, int64_t(part.odometry.size())) << what;
      EXPECT_EQ(f.first_time_s, part.scans.front().time_s);
      EXPECT_EQ(f.last_time_s, part.scans.back().time_s);
      ExpectPoseNear(f.odom_from_part, log.scans[size_t(f.range.first_scan)].odom_pose, 0.0, what);
      absl::StatusOr<CarmenLog> back = ReadCarmenLog(f.path, {.strict = true});
      ASSERT_TRUE(back.ok()) << back.status();
      EXPECT_EQ(back->params, log.params);
      EXPECT_EQ(back->stats.skipped, log.stats.skipped) << what;  // the '#' header in every part
      ASSERT_EQ(back->scans.size(), part.scans.size()) << what;
      ASSERT_EQ(back->odometry.size(), part.odometry.size()) << what;
      ASSERT_EQ(back->rear_scans.size(), part.rear_scans.size()) << what;
      for (size_t i = 0; i < part.scans.size(); ++i) {
        const LaserScan& s = back->scans[i];
        const LaserScan& t = part.scans[i];
        // 6 decimals: 0.5 µm / 0.5 µrad per number written.
        ExpectPoseNear(s.odom_pose, t.odom_pose, 1e-6, what + " odom " + std::to_string(i));
        ExpectPoseNear(s.laser_pose, t.laser_pose, 1e-6, what + " laser " + std::to_string(i));
        EXPECT_EQ(s.ranges_m, t.ranges_m);
        EXPECT_EQ(s.time_s, t.time_s);
        EXPECT_EQ(s.sequence, t.sequence);
      }
      for (size_t i = 0; i < part.odometry.size(); ++i) {
        ExpectPoseNear(back->odometry[i].pose, part.odometry[i].pose, 1e-6,
                       what + " ODOM " + std::to_string(i));
        EXPECT_EQ(back->odometry[i].time_s, part.odometry[i].time_s);
      }
    }
  }
}

TEST(LogSplitTest, PartPathsPutTheIndexBeforeTheExtension) {
  EXPECT_EQ(SplitLogPartPath("out/robot.clf.gz", 0), "out/robot0.clf.gz");
  EXPECT_EQ(SplitLogPartPath("out/robot.log", 2), "out/robot2.log");
  EXPECT_EQ(SplitLogPartPath("out/robot.gz", 1), "out/robot1.gz");
  EXPECT_EQ(SplitLogPartPath("out/robot_", 3), "out/robot_3.clf.gz");
}

TEST(LogSplitTest, BadOptionsAreInvalidArgumentNamingTheOption) {
  const CarmenLog log = ReadIntel();
  struct Case {
    LogSplitOptions options;
    const char* names;
  };
  for (const Case& c : {Case{{.parts = 0}, "parts must be >= 1"},
                        Case{{.parts = 1001}, "parts (1001) must not exceed"},
                        Case{{.parts = 2, .overlap_scans = -1}, "overlap_scans must be >= 0"},
                        Case{{.parts = 4, .overlap_scans = 250}, "overlap_scans (250)"}}) {
    absl::StatusOr<std::vector<CarmenLog>> split = SplitCarmenLog(log, c.options);
    ASSERT_FALSE(split.ok()) << c.names;
    EXPECT_EQ(split.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(split.status().message(), HasSubstr(c.names));
    absl::StatusOr<std::vector<SplitLogFile>> files =
        WriteSplitCarmenLog(Intel1000(), c.options, TempPath("bad_"));
    ASSERT_FALSE(files.ok()) << c.names;
    EXPECT_THAT(files.status().message(), HasSubstr(c.names));
  }
  EXPECT_TRUE(SplitCarmenLog(log, {.parts = 4, .overlap_scans = 249}).ok());
  EXPECT_FALSE(std::ifstream(TempPath("bad_0.clf.gz")).good());  // nothing written

  // Rear scans or ODOM without their file order cannot be assigned to parts.
  CarmenLog unordered = log;
  unordered.odometry_lines.clear();
  absl::StatusOr<std::vector<CarmenLog>> split = SplitCarmenLog(unordered, {.parts = 2});
  ASSERT_FALSE(split.ok());
  EXPECT_THAT(split.status().message(), HasSubstr("odometry_lines"));
  unordered.odometry.clear();
  EXPECT_TRUE(SplitCarmenLog(unordered, {.parts = 2}).ok());
}

TEST(LogSplitTest, MalformedMissingOrOverwrittenInputIsRefused) {
  const std::string path = WriteTemp("malformed.clf",
                                     "# header\n"
                                     "FLASER 3 1 2 3 0 0 0 0 0 0 1.0 nohost 1\n"
                                     "FLASER 3 1 2 0 0 0 0 0 0 2.0 nohost 2\n");
  absl::StatusOr<std::vector<SplitLogFile>> files =
      WriteSplitCarmenLog(path, {.parts = 1}, TempPath("malformed_out"));
  ASSERT_FALSE(files.ok());
  EXPECT_EQ(files.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(files.status().message(), HasSubstr(path + ":3:"));
  EXPECT_THAT(files.status().message(), HasSubstr("FLASER"));
  EXPECT_EQ(WriteSplitCarmenLog("/nonexistent/log.clf", {.parts = 1}, TempPath("x")).status().code(),
            absl::StatusCode::kNotFound);

  const std::string input = WriteTemp("self0.clf", kSynthetic);
  files = WriteSplitCarmenLog(input, {.parts = 2}, TempPath("self.clf"));
  ASSERT_FALSE(files.ok());
  EXPECT_EQ(files.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(files.status().message(), HasSubstr("overwrite the input"));
  EXPECT_EQ(ReadText(input), kSynthetic);
}

}  // namespace
}  // namespace adit::core
