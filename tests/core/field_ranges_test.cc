// Numbers at the edge of `double` in files (issue 27, item 10): every reader refuses a number
// outside its field's physical range (core/text_fields.h) with the file, the line and the field
// named, and still takes the same number at the edge of the range. The bad files are written
// into the test's temporary directory.
#include <cmath>
#include <string>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "core/carmen_line.h"
#include "core/carmen_reader.h"
#include "core/g2o_io.h"
#include "core/map_io.h"
#include "core/relations.h"
#include "core/text_fields.h"
#include "core/trajectory_io.h"
#include "tests/core/temp_files.h"
#include "testing/source_dir.h"

namespace adit::core {
namespace {

using ::testing::HasSubstr;
using testfiles::WriteTemp;

// A FLASER line of 3 readings with the given fields (strings, as written in the file).
std::string Flaser(const std::string& ranges, const std::string& laser, const std::string& odom,
                   const std::string& ipc = "5.0", const std::string& logger = "5.0") {
  return "FLASER 3 " + ranges + " " + laser + " " + odom + " " + ipc + " h " + logger + "\n";
}
const std::string kGoodFlaser = Flaser("1 1 1", "0 0 0", "0 0 0");

std::string StrictError(const std::string& name, const std::string& log) {
  const std::string path = WriteTemp(name, log);
  absl::StatusOr<CarmenLog> read = ReadCarmenLog(path, {.strict = true});
  if (read.ok()) return "accepted";
  EXPECT_EQ(read.status().code(), absl::StatusCode::kInvalidArgument) << read.status();
  return std::string(read.status().message());
}

TEST(FieldRangesTest, SharedCheckNamesTheFieldTheValueAndTheRange) {
  double v = 0;
  EXPECT_TRUE(ParseFieldInRange("1e6", "x", kPositionRange, &v).ok());
  EXPECT_EQ(v, 1e6);
  const absl::Status far = ParseFieldInRange("-1e308", "odom_x", kPositionRange, &v);
  EXPECT_EQ(far.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(far.message(), "odom_x '-1e308' is outside [-1000000, 1000000] m");
  EXPECT_EQ(ParseFieldInRange("nan", "t", kTimeRange, &v).message(),
            "t 'nan' is not a finite number");
  EXPECT_EQ(CheckFieldRange(1e13, "information", FieldRange{-1e12, 1e12, ""}).message(),
            "information '10000000000000' is outside [-1000000000000, 1000000000000]");
  EXPECT_FALSE(InFieldRange(std::nan(""), kHeadingRange));
}

// The first case: a finite but absurd mount offset made `adit run` die with bad_alloc.
TEST(FieldRangesTest, CarmenMountOffsetBeyondTenMetresIsRefusedWithFileLineAndField) {
  const std::string log = "PARAM robot_frontlaser_offset -1e308 nohost 0\n" + kGoodFlaser;
  const std::string path = WriteTemp("offset.clf", log);
  absl::StatusOr<CarmenLog> strict = ReadCarmenLog(path, {.strict = true});
  ASSERT_FALSE(strict.ok());
  EXPECT_EQ(strict.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(
      std::string(strict.status().message()),
      HasSubstr(path + ":1: PARAM robot_frontlaser_offset '-1e308' is outside [-10, 10] m"));
  // Leniently the line is a warning and is not applied: the scan keeps a zero offset.
  absl::StatusOr<CarmenLog> lenient = ReadCarmenLog(path);
  ASSERT_TRUE(lenient.ok()) << lenient.status();
  EXPECT_EQ(lenient->stats.malformed, 1);
  EXPECT_EQ(lenient->params.count("robot_frontlaser_offset"), 0u);
  ASSERT_EQ(lenient->scans.size(), 1u);
  EXPECT_EQ(lenient->scans[0].base_from_laser.x(), 0.0);
  // At the edge, and the rear offset, a non-number and the other numeric keys likewise.
  EXPECT_EQ(StrictError("offset10.clf", "PARAM robot_rearlaser_offset -10 h 0\n" + kGoodFlaser),
            "accepted");
  EXPECT_THAT(StrictError("rear.clf", "PARAM robot_rearlaser_offset 10.5 h 0\n"),
              HasSubstr(":1: PARAM robot_rearlaser_offset '10.5' is outside [-10, 10] m"));
  EXPECT_THAT(StrictError("word.clf", "PARAM robot_frontlaser_offset abc h 0\n"),
              HasSubstr(":1: PARAM robot_frontlaser_offset 'abc' is not a finite number"));
  EXPECT_THAT(StrictError("fov.clf", "PARAM laser_front_laser_fov 1e300 h 0\n"),
              HasSubstr(":1: PARAM laser_front_laser_fov '1e300' is outside [-720, 720] deg"));
  EXPECT_THAT(StrictError("max.clf", "PARAM robot_front_laser_max 2e4 h 0\n"),
              HasSubstr(":1: PARAM robot_front_laser_max '2e4' is outside [-10000, 10000] m"));
  // Other PARAM values stay text.
  EXPECT_EQ(StrictError("text.clf", "PARAM robot_use_laser on nohost 0\n" + kGoodFlaser),
            "accepted");
}

// fr079's PARAM lines have CARMEN's six fields ("PARAM key value ipc_ts host logger_ts"): the
// reader keeps "value ipc_ts" as the value, which ParamDouble never reads as a number, so such a
// line is read (strictly too) and its offset is not applied, as before the range checks. (Found
// by slam_bench --perturb on fr079, which reads strictly; applying these offsets would change
// the benchmark logs' figures and is left for a change of its own.)
TEST(FieldRangesTest, CarmenSixFieldParamLineIsReadAndItsValueLeftAsText) {
  const std::string log =
      "PARAM robot_frontlaser_offset -0.04 1071078718.462495 merci 1071078718.462494\n" +
      kGoodFlaser;
  EXPECT_EQ(StrictError("six.clf", log), "accepted");
  absl::StatusOr<CarmenLog> read = ReadCarmenLog(WriteTemp("six2.clf", log), {.strict = true});
  ASSERT_TRUE(read.ok()) << read.status();
  ASSERT_EQ(read->scans.size(), 1u);
  EXPECT_EQ(read->scans[0].base_from_laser.x(), 0.0);
}

TEST(FieldRangesTest, CarmenPosesRangesAndTimestampsOutsideTheirRangesAreRefused) {
  struct Case {
    std::string line;
    std::string expected;
  };
  const std::vector<Case> cases = {
      {Flaser("1 1 1", "0 0 0", "1e308 0 0"),
       "FLASER: field 8 (odom_x) '1e308' is outside [-1000000, 1000000] m"},
      {Flaser("1 1 1", "0 -1000001 0", "0 0 0"), "FLASER: field 6 (laser_y) '-1000001' is outside"},
      {Flaser("1 1 1", "0 0 0", "0 0 2e6"),
       "FLASER: field 10 (odom_theta) '2e6' is outside [-1000000, 1000000] rad"},
      {Flaser("1 1 1", "0 0 0", "0 0 0", "1e11"),
       "FLASER: field 11 (ipc_timestamp) '1e11' is outside [-10000000000, 10000000000] s"},
      {Flaser("1 1 1", "0 0 0", "0 0 0", "5", "-1e300"),
       "FLASER: logger_timestamp '-1e300' is outside"},
      {Flaser("1 10001 1", "0 0 0", "0 0 0"),
       "FLASER: range at beam 1 '10001' is outside [0, 10000] m"},
      {"ODOM 0 0 0 0 0 0 1e12 h 1\n", "ODOM: field 7 (ipc_timestamp) '1e12' is outside"},
      {"ODOM 0 0 0 1e10 0 0 1 h 1\n",
       "ODOM: field 4 (tv) '1e10' is outside [-1000000000, 1000000000]"},
      {"ODOM 0 -1e7 0 0 0 0 1 h 1\n", "ODOM: field 2 (y) '-1e7' is outside"},
      {"ROBOTLASER1 0 -100 2.0 0.5 8.0 0.01 0 1 1.0 0 0 0 0 0 0 0 0 0 0 0 0 1 h 0\n",
       "ROBOTLASER1: field 2 (start_angle) '-100' is outside [-12.566370614359172, "
       "12.566370614359172] rad"},
      {"ROBOTLASER1 0 -1.0 2.0 0.5 1e5 0.01 0 1 1.0 0 0 0 0 0 0 0 0 0 0 0 0 1 h 0\n",
       "ROBOTLASER1: field 5 (maximum_range) '1e5' is outside"},
      {"ROBOTLASER1 0 -1.0 2.0 0.5 8.0 0.01 0 1 1.0 1 2e9 0 0 0 0 0 0 0 0 0 0 0 1 h 0\n",
       "ROBOTLASER1: field 11 (remission) '2e9' is outside"},
      {"ROBOTLASER2 0 -1.0 2.0 0.5 8.0 0.01 0 1 1.0 0 0 0 0 3e6 0 0 0 0 0 0 0 1 h 0\n",
       "ROBOTLASER2: field 14 (robot_x) '3e6' is outside"},
  };
  for (const Case& c : cases) {
    const std::string error = StrictError("pose.clf", kGoodFlaser + c.line);
    EXPECT_THAT(error, HasSubstr("adit_pose.clf:2: " + c.expected)) << c.line;
  }
  // The same numbers at the edge of their ranges are taken.
  const std::string edge = Flaser("0 10000 3.4", "1e6 -1e6 1e6", "-1e6 1e6 -1e6", "1e10", "-1e10") +
                           "ODOM 1e6 -1e6 -1e6 1e9 -1e9 1e9 -1e10 h 1e10\n" +
                           "ROBOTLASER1 0 -1.5 3.14 0.0175 1e4 0.01 0 1 1.0 1 1e9 1e6 -1e6 1e6 "
                           "-1e6 1e6 -1e6 0 0 0 0 0 1 h 0\n";
  const std::string path = WriteTemp("edge.clf", edge);
  absl::StatusOr<CarmenLog> log = ReadCarmenLog(path, {.strict = true});
  ASSERT_TRUE(log.ok()) << log.status();
  EXPECT_EQ(log->scans.size(), 2u);
  EXPECT_EQ(log->odometry.size(), 1u);
  // The line tools take what the reader takes, and refuse what it refuses.
  int lines = 0;
  EXPECT_TRUE(ForEachCarmenLine(path, [&](const CarmenLine&) {
                ++lines;
                return absl::OkStatus();
              }).ok());
  EXPECT_EQ(lines, 3);
  const absl::Status changed = ForEachCarmenLineOfBytes(
      "far.clf", Flaser("1 1 1", "0 0 0", "1e308 0 0"),
      [](const CarmenLine&) { return absl::OkStatus(); });
  EXPECT_EQ(changed.code(), absl::StatusCode::kInternal);
  EXPECT_THAT(std::string(changed.message()), HasSubstr("far.clf:1: FLASER: pose is not a number"));
}

TEST(FieldRangesTest, CarmenReadingsOfTheRealLogsAreWithinRange) {
  const std::string data = std::string(ADIT_SOURCE_DIR) + "/data/test/";
  absl::StatusOr<CarmenLog> log = ReadCarmenLog(data + "intel_head.clf.gz", {.strict = true});
  ASSERT_TRUE(log.ok()) << log.status();
  EXPECT_EQ(log->stats.malformed, 0);
  absl::StatusOr<CarmenLog> aces = ReadCarmenLog(data + "aces_700.clf.gz", {.strict = true});
  ASSERT_TRUE(aces.ok()) << aces.status();
}

struct GraphCase {
  std::string text;
  std::string expected;  // substring of the message, after "bad.g2o:LINE: "
};

void ExpectRefused(const std::vector<GraphCase>& cases, PoseGraphFormat format) {
  for (const GraphCase& c : cases) {
    const std::string path = WriteTemp("range.g2o", c.text);
    absl::StatusOr<PoseGraphFile> g = ReadPoseGraphFile(path, format);
    ASSERT_FALSE(g.ok()) << c.text;
    EXPECT_EQ(g.status().code(), absl::StatusCode::kInvalidArgument) << c.text;
    EXPECT_THAT(std::string(g.status().message()), HasSubstr(path + ":" + c.expected)) << c.text;
  }
}

// The second and third cases: 1e308 measurements were read, and then optimised to
// "final_chi2": null and "converged": true, or to Ceres' own message without file or line.
TEST(FieldRangesTest, PoseGraphMeasurementsVerticesAndInformationOutsideTheirRangesAreRefused) {
  ExpectRefused(
      {
          {"EDGE_SE2 0 1 1e308 1e308 1e308 1 0 0 1 0 1\n",
           "1: EDGE_SE2: field 3 (x) '1e308' is outside [-1000000, 1000000] m"},
          {"EDGE_SE2 0 1 1 0 0 1 0 0 1 0 1\nEDGE_SE2 1 2 1 0 0 1 0 0 1 0 1\n"
           "EDGE_SE2 0 2 1.7976931348623157e308 0 0 1 0 0 1 0 1\n",
           "3: EDGE_SE2: field 3 (x) '1.7976931348623157e308' is outside"},
          {"EDGE_SE2 0 1 0 2e6 0 1 0 0 1 0 1\n", "1: EDGE_SE2: field 4 (y) '2e6' is outside"},
          {"EDGE_SE2 0 1 0 0 -1e7 1 0 0 1 0 1\n",
           "1: EDGE_SE2: field 5 (theta) '-1e7' is outside [-1000000, 1000000] rad"},
          {"EDGE_SE2 0 1 1 0 0 1e13 0 0 1 0 1\n",
           "1: EDGE_SE2: field 6 (information 1) '1e13' is outside [-1000000000000, "
           "1000000000000]"},
          {"EDGE_SE2 0 1 1 0 0 1 0 0 1 0 1e300\n", "1: EDGE_SE2: field 11 (information 6) '1e300'"},
          {"VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1.7976931348623157e308 0 0\n",
           "2: VERTEX_SE2: field 2 (x) '1.7976931348623157e308' is outside"},
          {"VERTEX_SE2 0 0 0 1e300\n", "1: VERTEX_SE2: field 4 (theta) '1e300' is outside"},
          {"VERTEX2 0 0 0 0\nEDGE2 0 1 1 0 0 1 0 1 1 1e20 0\n",
           "2: EDGE2: field 10 (information 5)"},
          {"VERTEX2 0 -3e6 0 0\n", "1: VERTEX2: field 2 (x) '-3e6' is outside"},
          {"ODOMETRY 0 1 1e9 0 0 1 0 0 1 0 1\n", "1: ODOMETRY: field 3 (x) '1e9' is outside"},
          // iSAM's square root within range, its RᵀR not.
          {"ODOMETRY 0 1 1 0 0 1e7 0 0 1 0 1\n",
           "1: iSAM information entry (0, 0) '100000000000000' is outside"},
      },
      PoseGraphFormat::kAuto);
  // At the edge: read, and its g2o text reads back the same.
  const std::string edge = "VERTEX_SE2 0 1e6 -1e6 0.5\nVERTEX_SE2 1 -1e6 1e6 -1e6\n"
                           "EDGE_SE2 0 1 -1e6 1e6 1e6 1e12 0 0 1e12 0 1e12\n";
  absl::StatusOr<PoseGraphFile> g = ReadPoseGraphFile(WriteTemp("edge.g2o", edge));
  ASSERT_TRUE(g.ok()) << g.status();
  absl::StatusOr<PoseGraphFile> again = ReadPoseGraphBytes("again.g2o", ToG2oString(*g));
  ASSERT_TRUE(again.ok()) << again.status();
  EXPECT_EQ(again->edges.size(), 1u);
  EXPECT_EQ(again->vertices.size(), 2u);
}

TEST(FieldRangesTest, RelationsOutsideTheirRangesAreRefused) {
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"1e308 -1e308 1e308 1e308 0 0 0 1e308\n", ":2: relation: field 1 (t1) '1e308' is outside"},
      {"1 2 1e7 0 0 0 0 0\n", ":2: relation: field 3 (x) '1e7' is outside [-1000000, 1000000] m"},
      {"1 2 0 0 0 0 0 -2e6\n", ":2: relation: field 8 (yaw) '-2e6' is outside"},
      {"1 2 0 0 nan 0 0 0\n", ":2: relation: field 5 (z) 'nan' is not a finite number"},
  };
  for (const auto& [line, expected] : cases) {
    const std::string path = WriteTemp("range.relations", "0 1 0.1 0 0 0 0 0\n" + line);
    absl::StatusOr<std::vector<Relation>> r = ReadRelations(path);
    ASSERT_FALSE(r.ok()) << line;
    EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(std::string(r.status().message()), HasSubstr(path + expected)) << line;
  }
  absl::StatusOr<std::vector<Relation>> edge = ReadRelationsBytes(
      "edge.relations", "1e10 -1e10 1e6 -1e6 1e6 1e6 -1e6 1e6\n");
  ASSERT_TRUE(edge.ok()) << edge.status();
  EXPECT_EQ(edge->size(), 1u);
}

TEST(FieldRangesTest, TrajectoriesOutsideTheirRangesAreRefused) {
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"0 0 0 0\n1 1e308 0 0\n", ":2: trajectory: field 2 (x) '1e308' is outside"},
      {"0 0 0 0\n1 0 0 1e300\n", ":2: trajectory: field 4 (theta) '1e300' is outside"},
      {"0 0 0 0\n2e10 0 0 0\n", ":2: trajectory: field 1 (timestamp) '2e10' is outside"},
      {"0 0 0 0 0 0 0 1\n1 0 0 0 0 0 1e300 1\n", ":2: trajectory: field 7 (qz) '1e300' is outside"},
      {"0 0 0 0 0 0 0 1\n1 0 0 -5e6 0 0 0 1\n", ":2: trajectory: field 4 (z) '-5e6' is outside"},
  };
  for (const auto& [text, expected] : cases) {
    const std::string path = WriteTemp("range_trajectory.txt", text);
    absl::StatusOr<std::vector<TimedPose2>> r = ReadTrajectory(path);
    ASSERT_FALSE(r.ok()) << text;
    EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(std::string(r.status().message()), HasSubstr(path + expected)) << text;
  }
  const std::string edge = WriteTemp("edge_trajectory.txt", "1e10 1e6 -1e6 1e6\n");
  absl::StatusOr<std::vector<TimedPose2>> r = ReadTrajectoryText(edge);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(r->size(), 1u);
}

TEST(FieldRangesTest, RosMapResolutionAndOriginOutsideTheirRangesAreRefused) {
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"image: m.pgm\nresolution: 1e308\norigin: [0, 0, 0]\n",
       ":2: yaml: resolution '1e308' is outside [0.001, 1000] m"},
      {"image: m.pgm\nresolution: 1e-9\norigin: [0, 0, 0]\n", ":2: yaml: resolution '1e-9'"},
      {"image: m.pgm\nresolution: 0.05\norigin: [1e308, 0, 0]\n",
       ":3: yaml: origin x '1e+308' is outside [-10000000, 10000000] m"},
      {"image: m.pgm\nresolution: 0.05\norigin: [0, -2e7, 0]\n", ":3: yaml: origin y"},
  };
  for (const auto& [text, expected] : cases) {
    const std::string path = WriteTemp("range_map.yaml", text);
    absl::StatusOr<MapImage> map = ReadRosMap(path);
    ASSERT_FALSE(map.ok()) << text;
    EXPECT_EQ(map.status().code(), absl::StatusCode::kInvalidArgument) << map.status();
    EXPECT_THAT(std::string(map.status().message()), HasSubstr(path + expected)) << text;
  }
}

}  // namespace
}  // namespace adit::core
