#include "core/carmen_reader.h"
#include "testing/source_dir.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>
#include <numbers>
#include <string>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

namespace adit::core {
namespace {

using ::testing::HasSubstr;
constexpr double kDeg = std::numbers::pi / 180.0;

std::string IntelSlice() { return std::string(ADIT_SOURCE_DIR) + "/data/test/intel_head.clf.gz"; }

std::string WriteTemp(const std::string& name, const std::string& contents) {
  const std::string path = ::testing::TempDir() + "/adit_carmen_" + name;
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out << contents;
  return path;
}

std::string Ranges(int n, double value) {
  std::string s;
  const std::string one = std::to_string(value);
  for (int i = 0; i < n; ++i) {
    s.push_back(' ');
    s.append(one);
  }
  return s;
}

TEST(CarmenReaderTest, ReadsRealIntelSliceWithRawOdometryAndInferredMaxRange) {
  absl::StatusOr<CarmenLog> log = ReadCarmenLog(IntelSlice());
  ASSERT_TRUE(log.ok()) << log.status();
  EXPECT_EQ(log->scans.size(), 300u);
  EXPECT_TRUE(log->rear_scans.empty());
  EXPECT_EQ(log->odometry.size(), 586u);
  EXPECT_EQ(log->stats.params, 2);
  EXPECT_EQ(log->stats.skipped, 9);  // the '#' header
  EXPECT_EQ(log->stats.malformed, 0);
  EXPECT_EQ(log->stats.unknown, 0);
  EXPECT_EQ(log->params.at("robot_frontlaser_offset"), "0.0");

  const LaserScan& first = log->scans.front();
  ASSERT_EQ(first.ranges_m.size(), 180u);
  EXPECT_FLOAT_EQ(first.ranges_m[0], 1.07f);
  EXPECT_FLOAT_EQ(first.ranges_m[2], 1.08f);
  EXPECT_FLOAT_EQ(first.ranges_m[179], 1.05f);
  EXPECT_DOUBLE_EQ(first.time_s, 976052857.337530);
  EXPECT_EQ(first.sequence, 0);
  // 180° convention: -90° .. 89° in 1° steps.
  EXPECT_NEAR(first.angle_min_rad, -90 * kDeg, 1e-12);
  EXPECT_NEAR(first.angle_increment_rad, 1 * kDeg, 1e-12);
  EXPECT_NEAR(first.angle(179), 89 * kDeg, 1e-12);

  const LaserScan& last = log->scans.back();
  EXPECT_EQ(last.sequence, 299);
  EXPECT_DOUBLE_EQ(last.time_s, 976052915.764712);
  EXPECT_NEAR(last.laser_pose.x(), 1.71, 1e-12);
  EXPECT_NEAR(last.laser_pose.y(), -0.197, 1e-12);
  EXPECT_NEAR(last.laser_pose.theta(), -0.328171, 1e-12);
  EXPECT_NEAR(last.odom_pose.x(), 1.71, 1e-12);
  EXPECT_NEAR(last.base_from_laser.translation().norm(), 0.0, 1e-12);

  // No-return beams are stored as 81.83 m on intel: max range just below it.
  EXPECT_NEAR(log->inferred_max_range_m, 81.825, 1e-9);
  int no_returns = 0;
  for (const LaserScan& s : log->scans) {
    EXPECT_NEAR(s.max_range_m, 81.825, 1e-9);
    for (float r : s.ranges_m) no_returns += r >= s.max_range_m;
  }
  EXPECT_EQ(no_returns, 3904);

  // Timestamps are kept as logged even where they run backwards (scan 27 precedes scan 26).
  EXPECT_DOUBLE_EQ(log->scans[26].time_s, 976052862.228180);
  EXPECT_DOUBLE_EQ(log->scans[27].time_s, 976052862.222313);
  EXPECT_EQ(log->scans[27].sequence, 27);

  // Each record's line in the file: the order across the streams.
  ASSERT_EQ(log->scan_lines.size(), log->scans.size());
  ASSERT_EQ(log->odometry_lines.size(), log->odometry.size());
  EXPECT_TRUE(log->rear_scan_lines.empty());
  EXPECT_EQ(log->odometry_lines[0], 12);
  EXPECT_EQ(log->scan_lines[0], 13);
  EXPECT_EQ(log->odometry_lines[1], 14);
  EXPECT_TRUE(std::is_sorted(log->scan_lines.begin(), log->scan_lines.end()));
  EXPECT_EQ(log->scan_lines.back(), 897);  // the last line
}

TEST(CarmenReaderTest, StreamingReaderYieldsRecordsInFileOrderWithLineNumbers) {
  auto reader = CarmenReader::Open(IntelSlice(), {.max_range_m = 50.0});
  ASSERT_TRUE(reader.ok()) << reader.status();
  CarmenRecord record;
  std::vector<std::pair<std::string, int64_t>> first;
  int64_t scans = 0;
  while (true) {
    absl::StatusOr<bool> more = (*reader)->Next(&record);
    ASSERT_TRUE(more.ok()) << more.status();
    if (!*more) break;
    if (first.size() < 4) first.emplace_back(record.message, record.line);
    if (record.type == CarmenRecord::Type::kLaser) {
      EXPECT_EQ(record.scan.sequence, scans++);
      EXPECT_DOUBLE_EQ(record.scan.max_range_m, 50.0);  // the given max range
    }
  }
  EXPECT_EQ(scans, 300);
  ASSERT_EQ(first.size(), 4u);
  EXPECT_EQ(first[0], std::make_pair(std::string("PARAM"), int64_t(10)));
  EXPECT_EQ(first[1], std::make_pair(std::string("PARAM"), int64_t(11)));
  EXPECT_EQ(first[2], std::make_pair(std::string("ODOM"), int64_t(12)));
  EXPECT_EQ(first[3], std::make_pair(std::string("FLASER"), int64_t(13)));
  EXPECT_EQ((*reader)->stats().lines, 897);
}

TEST(CarmenReaderTest, RobotLaser1TakesGeometryAndMaxRangeFromMessageAndKeepsBothPoses) {
  // 4 readings, 2 remissions; laser 0.3 m ahead of the robot, robot at (1, 2, 90°).
  const std::string log =
      "# a hand-written ROBOTLASER1 log\n"
      "ROBOTLASER1 0 -1.0 2.0 0.5 8.0 0.01 0 5 1.0 2.0 8.0 3.5 4.25 2 0.5 0.7 "
      "1.0 2.3 1.5707963267948966 1.0 2.0 1.5707963267948966 0.1 0.0 0.5 0.2 0.0 "
      "1234.5 host 0.1\n"
      "ROBOTLASER2 0 -1.0 2.0 0.5 8.0 0.01 0 1 1.0 0 0 0 0 0 0 0 0 0 0 0 0 1235.0 host 0.2\n";
  absl::StatusOr<CarmenLog> result = ReadCarmenLog(WriteTemp("robotlaser.log", log));
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_EQ(result->stats.malformed, 0) << result->stats.warnings.front();
  ASSERT_EQ(result->scans.size(), 1u);
  ASSERT_EQ(result->rear_scans.size(), 1u);
  const LaserScan& s = result->scans[0];
  ASSERT_EQ(s.ranges_m.size(), 5u);
  EXPECT_FLOAT_EQ(s.ranges_m[3], 3.5f);
  EXPECT_DOUBLE_EQ(s.angle_min_rad, -1.0);
  EXPECT_DOUBLE_EQ(s.angle_increment_rad, 0.5);
  EXPECT_DOUBLE_EQ(s.max_range_m, 8.0);
  EXPECT_DOUBLE_EQ(s.time_s, 1234.5);
  EXPECT_NEAR(s.laser_pose.y(), 2.3, 1e-12);
  EXPECT_NEAR(s.odom_pose.y(), 2.0, 1e-12);
  EXPECT_NEAR(s.base_from_laser.x(), 0.3, 1e-12);
  EXPECT_NEAR(s.base_from_laser.y(), 0.0, 1e-12);
  EXPECT_NEAR(s.base_from_laser.theta(), 0.0, 1e-12);
  EXPECT_DOUBLE_EQ(result->rear_scans[0].time_s, 1235.0);
}

TEST(CarmenReaderTest, FlaserAppliesLaserOffsetParamAndParamGeometry) {
  const double theta = std::numbers::pi / 2;
  std::string log =
      "PARAM robot_frontlaser_offset 0.2 nohost 0\n"
      "PARAM laser_front_laser_max_range 30.0 nohost 0\n"
      "PARAM laser_front_laser_fov 100 nohost 0\n";
  // Laser pose logged equal to the odometry pose: the offset is applied.
  log += "FLASER 3" + Ranges(3, 5.0) + " 1.0 2.0 " + std::to_string(theta) + " 1.0 2.0 " +
         std::to_string(theta) + " 10.0 nohost 0.0\n";
  // Laser pose logged apart from odometry: kept as logged.
  log += "FLASER 3" + Ranges(3, 5.0) + " 1.5 0.0 0.0 1.0 0.0 0.0 11.0 nohost 0.0\n";
  absl::StatusOr<CarmenLog> result = ReadCarmenLog(WriteTemp("offset.clf", log));
  ASSERT_TRUE(result.ok()) << result.status();
  ASSERT_EQ(result->scans.size(), 2u);
  const LaserScan& a = result->scans[0];
  EXPECT_NEAR(a.odom_pose.x(), 1.0, 1e-6);
  EXPECT_NEAR(a.laser_pose.x(), 1.0, 1e-6);
  EXPECT_NEAR(a.laser_pose.y(), 2.2, 1e-6);
  EXPECT_NEAR(a.base_from_laser.x(), 0.2, 1e-9);
  EXPECT_NEAR(a.base_from_laser.y(), 0.0, 1e-9);
  EXPECT_DOUBLE_EQ(a.max_range_m, 30.0);
  // fov 100° with 3 (odd) beams: -50°, 0°, +50°.
  EXPECT_NEAR(a.angle_min_rad, -50 * kDeg, 1e-12);
  EXPECT_NEAR(a.angle_increment_rad, 50 * kDeg, 1e-12);
  const LaserScan& b = result->scans[1];
  EXPECT_NEAR(b.laser_pose.x(), 1.5, 1e-12);
  EXPECT_NEAR(b.base_from_laser.x(), 0.5, 1e-12);
}

TEST(CarmenReaderTest, FieldOfViewConventionFor181And360And361Beams) {
  std::string log;
  for (int n : {181, 360, 361}) {
    log += "FLASER " + std::to_string(n) + Ranges(n, 2.0) + " 0 0 0 0 0 0 1.0 nohost 0\n";
  }
  absl::StatusOr<CarmenLog> result = ReadCarmenLog(WriteTemp("fov.clf", log));
  ASSERT_TRUE(result.ok()) << result.status();
  ASSERT_EQ(result->scans.size(), 3u);
  EXPECT_NEAR(result->scans[0].angle_increment_rad, 1.0 * kDeg, 1e-12);
  EXPECT_NEAR(result->scans[0].angle(180), 90 * kDeg, 1e-12);
  EXPECT_NEAR(result->scans[1].angle_increment_rad, 0.5 * kDeg, 1e-12);
  EXPECT_NEAR(result->scans[1].angle(359), 89.5 * kDeg, 1e-12);
  EXPECT_NEAR(result->scans[2].angle_increment_rad, 0.5 * kDeg, 1e-12);
  EXPECT_NEAR(result->scans[2].angle(360), 90 * kDeg, 1e-12);
  for (const LaserScan& s : result->scans) EXPECT_NEAR(s.angle_min_rad, -90 * kDeg, 1e-12);
}

TEST(CarmenReaderTest, MalformedLinesAreReportedWithLineNumberAndSkipped) {
  const std::string good = "FLASER 3" + Ranges(3, 1.0) + " 0 0 0 0 0 0 5.0 nohost 0\n";
  std::string log;
  log += good;                                                              // 1
  log += "FLASER 3 1.0 1.0 0 0 0 0 0 0 5.1 nohost 0\n";                     // 2 wrong count
  log += "FLASER 3 1.0 1.0x 1.0 0 0 0 0 0 0 5.2 nohost 0\n";                 // 3 non-number
  log += "FLASER 3 1.0 nan 1.0 0 0 0 0 0 0 5.3 nohost 0\n";                  // 4 NaN
  log += "ODOM 1.0 2.0 0.5 0 0\n";                                           // 5 truncated
  log += "ODOM 1.0 2.0 abc 0 0 0 6.0 nohost 0\n";                            // 6 non-number
  log += "FLASER -2 0 0 0 0 0 0 5.4 nohost 0\n";                             // 7 bad count
  log += "FLASER 3 1.0 -1.0 1.0 0 0 0 0 0 0 5.5 nohost 0\n";                 // 8 negative range
  log += "ROBOTLASER1 0 -1.0 2.0 0.5 8.0 0.01 0 3 1 1\n";                    // 9 truncated
  log += "ROBOTLASER1 0 -1.0 2.0 0.5 8.0 0.01 0 1 1.0 7 0 0 0 0 0 0 0 0 0 0 0 1 h 0\n";  // 10
  log += "SYNC tag\nTRUEPOS 0 0 0 0 0 0 1 h 0\nNEFF 12.5\nFOO 1 2 3\n\n";  // 11-15 skipped
  log += "ODOM 1.0 2.0 0.5 0.1 0.2 0.3 6.5 nohost 0\n";                      // 16
  log += "FLASER 3 1.0 1.0 1.0 0 0 0 0 0 0 inf nohost 0\n";                  // 17 inf stamp
  log += good.substr(0, good.size() / 2);                                    // 18 truncated, no \n
  const std::string path = WriteTemp("malformed.clf", log);

  absl::StatusOr<CarmenLog> result = ReadCarmenLog(path, {.max_warnings = 100});
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_EQ(result->scans.size(), 1u);
  ASSERT_EQ(result->odometry.size(), 1u);
  EXPECT_DOUBLE_EQ(result->odometry[0].time_s, 6.5);
  EXPECT_DOUBLE_EQ(result->odometry[0].tv_mps, 0.1);
  EXPECT_EQ(result->stats.unknown, 1);
  EXPECT_EQ(result->stats.unknown_types.at("FOO"), 1);
  EXPECT_EQ(result->stats.skipped, 4);  // SYNC, TRUEPOS, NEFF, blank
  const std::vector<int> bad_lines = {2, 3, 4, 5, 6, 7, 8, 9, 10, 17, 18};
  EXPECT_EQ(result->stats.malformed, int64_t(bad_lines.size()));
  ASSERT_EQ(result->stats.warnings.size(), bad_lines.size());
  for (size_t i = 0; i < bad_lines.size(); ++i) {
    EXPECT_THAT(result->stats.warnings[i], HasSubstr(path + ":" + std::to_string(bad_lines[i]) + ": "))
        << result->stats.warnings[i];
  }
  EXPECT_THAT(result->stats.warnings[0], HasSubstr("expected 14 fields"));
  EXPECT_THAT(result->stats.warnings[1], HasSubstr("1.0x"));
  EXPECT_THAT(result->stats.warnings[2], HasSubstr("nan"));
  EXPECT_THAT(result->stats.warnings[6], HasSubstr("negative range"));

  // Only the first N warnings are kept, all are counted.
  absl::StatusOr<CarmenLog> few = ReadCarmenLog(path, {.max_warnings = 2});
  ASSERT_TRUE(few.ok());
  EXPECT_EQ(few->stats.warnings.size(), 2u);
  EXPECT_EQ(few->stats.malformed, int64_t(bad_lines.size()));

  // Strict: the first malformed line is the error.
  absl::StatusOr<CarmenLog> strict = ReadCarmenLog(path, {.strict = true});
  ASSERT_FALSE(strict.ok());
  EXPECT_EQ(strict.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(strict.status().message()), HasSubstr(path + ":2: "));
}

TEST(CarmenReaderTest, RangeBeyondAFloatIsMalformedNotInfinite) {
  // Found by fuzz/fuzz_carmen.cc (corpus seed_edge_numbers.clf): 1e39 is a finite double but an
  // infinite float; five such beams made ReadCarmenLog infer an infinite max range.
  std::string log;
  for (int i = 0; i < 6; ++i) log += "FLASER 3 1e39 1e39 1e39 0 0 0 0 0 0 5.0 h 5\n";
  log += "ROBOTLASER1 0 -1.0 2.0 0.5 8.0 0.01 0 1 4e38 0 0 0 0 0 0 0 0 0 0 0 0 1 h 0\n";
  // 3.4e38 is a float, but no laser's reading (issue 27: readings are within [0, 1e4] m).
  log += "FLASER 3 1.0 3.4e38 2.0 0 0 0 0 0 0 6.0 h 6\n";
  log += "FLASER 3 1.0 1e4 2.0 0 0 0 0 0 0 7.0 h 7\n";
  absl::StatusOr<CarmenLog> result = ReadCarmenLogBytes("huge.clf", log);
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_EQ(result->stats.malformed, 8);
  ASSERT_EQ(result->scans.size(), 1u);  // 1e4 m is a reading
  EXPECT_TRUE(std::isfinite(result->inferred_max_range_m));
  ASSERT_FALSE(result->stats.warnings.empty());
  EXPECT_THAT(result->stats.warnings[0], HasSubstr("huge.clf:1: FLASER: range 1e+39 at beam 0 is beyond a float"));
  // InferMaxRange itself skips readings that are not finite.
  LaserScan scan;
  scan.ranges_m.assign(10, std::numeric_limits<float>::infinity());
  scan.ranges_m.push_back(5.0f);
  EXPECT_EQ(InferMaxRange({scan}), 0.0);
}

TEST(CarmenReaderTest, MissingFileIsNotFoundNamingThePath) {
  const std::string path = ::testing::TempDir() + "/adit_no_such_log.clf";
  absl::StatusOr<CarmenLog> result = ReadCarmenLog(path);
  ASSERT_FALSE(result.ok());
  EXPECT_EQ(result.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(std::string(result.status().message()), HasSubstr(path));
}

TEST(CarmenReaderTest, InferMaxRangeNeedsARepeatedTopValue) {
  LaserScan scan;
  // Spread-out far returns only: no no-return value.
  for (int i = 0; i < 1000; ++i) scan.ranges_m.push_back(1.0f + 0.01f * float(i % 400));
  EXPECT_EQ(InferMaxRange({scan}), 0.0);
  // A value repeated 20 times above all others: the no-return reading.
  for (int i = 0; i < 20; ++i) scan.ranges_m.push_back(50.0f);
  EXPECT_NEAR(InferMaxRange({scan}), 49.995, 1e-5);
  // Repeated, but the next lower value is about as frequent: a real range, not a no-return.
  for (int i = 0; i < 10; ++i) scan.ranges_m.push_back(49.99f);
  EXPECT_EQ(InferMaxRange({scan}), 0.0);
  // Too rare to tell.
  LaserScan rare;
  rare.ranges_m = {1.0f, 2.0f, 50.0f, 50.0f};
  EXPECT_EQ(InferMaxRange({rare}), 0.0);
}

}  // namespace
}  // namespace adit::core
