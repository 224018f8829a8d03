#include "core/trajectory_io.h"

#include <cmath>
#include <fstream>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

namespace adit::core {
namespace {

using ::testing::HasSubstr;

std::vector<TimedPose2> Sample() {
  return {{976052857.337530, Pose2(0.1, -0.2, 0.3)},
          {976052857.137530, Pose2(1.0 / 3.0, 2e-17, -3.0)},  // time runs backwards: kept
          {976052858.5, Pose2(-123.456789012345678, 9.87654321e5, 3.14159)}};
}

std::string TempPath(const std::string& name) { return ::testing::TempDir() + "/adit_traj_" + name; }

TEST(TrajectoryIoTest, TextRoundTripIsBitExactAndKeepsOrder) {
  const std::vector<TimedPose2> t = Sample();
  for (const std::string name : {"a.txt", "a.txt.gz"}) {
    const std::string path = TempPath(name);
    ASSERT_TRUE(WriteTrajectoryText(path, t).ok());
    absl::StatusOr<std::vector<TimedPose2>> back = ReadTrajectoryText(path);
    ASSERT_TRUE(back.ok()) << back.status();
    ASSERT_EQ(back->size(), t.size());
    for (size_t i = 0; i < t.size(); ++i) {
      EXPECT_EQ((*back)[i].time_s, t[i].time_s);
      EXPECT_EQ((*back)[i].pose.x(), t[i].pose.x());
      EXPECT_EQ((*back)[i].pose.y(), t[i].pose.y());
      EXPECT_EQ((*back)[i].pose.theta(), t[i].pose.theta());
    }
  }
}

TEST(TrajectoryIoTest, TumRoundTripKeepsYaw) {
  const std::vector<TimedPose2> t = Sample();
  const std::string path = TempPath("a.tum");
  ASSERT_TRUE(WriteTrajectoryTum(path, t).ok());
  absl::StatusOr<std::vector<TimedPose2>> back = ReadTrajectoryTum(path);
  ASSERT_TRUE(back.ok()) << back.status();
  ASSERT_EQ(back->size(), t.size());
  for (size_t i = 0; i < t.size(); ++i) {
    EXPECT_EQ((*back)[i].time_s, t[i].time_s);
    EXPECT_EQ((*back)[i].pose.x(), t[i].pose.x());
    EXPECT_NEAR(NormalizeAngle((*back)[i].pose.theta() - t[i].pose.theta()), 0.0, 1e-14);
  }
  // Auto-detection reads both formats.
  absl::StatusOr<std::vector<TimedPose2>> any = ReadTrajectory(path);
  ASSERT_TRUE(any.ok());
  EXPECT_EQ(any->size(), 3u);
  // The TUM line has 8 fields with z = 0 and a unit quaternion about +z.
  std::ifstream in(path);
  std::string line;
  std::getline(in, line);
  double v[8];
  std::istringstream ss(line);
  for (double& x : v) ss >> x;
  EXPECT_EQ(v[3], 0.0);
  EXPECT_NEAR(v[6] * v[6] + v[7] * v[7], 1.0, 1e-15);
  EXPECT_NEAR(2 * std::atan2(v[6], v[7]), 0.3, 1e-15);
}

TEST(TrajectoryIoTest, MalformedLineIsAnErrorWithFileAndLine) {
  const std::string path = TempPath("bad.txt");
  std::ofstream(path) << "# t x y theta\n1 2 3 4\n\n5 6 7\n";
  absl::StatusOr<std::vector<TimedPose2>> r = ReadTrajectoryText(path);
  ASSERT_FALSE(r.ok());
  EXPECT_THAT(std::string(r.status().message()), HasSubstr(path + ":4: "));
  std::ofstream(path) << "1 2 3 4\n5 6 7 nan\n";
  r = ReadTrajectoryText(path);
  ASSERT_FALSE(r.ok());
  EXPECT_THAT(std::string(r.status().message()), HasSubstr(path + ":2: "));
  EXPECT_EQ(ReadTrajectoryText(TempPath("none.txt")).status().code(), absl::StatusCode::kNotFound);
}

}  // namespace
}  // namespace adit::core
