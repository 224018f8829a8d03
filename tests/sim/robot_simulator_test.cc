// sim::SimulateRun and the CARMEN log it writes: the scans read back through core::CarmenReader
// equal the simulated ones (ranges to the millimetre, poses, timestamps, mount offset; ROBOTLASER1
// and FLASER), the truth file has one `timestamp x y theta` line per scan equal to the laser's
// true pose, the run follows the route, odometry carries noise but starts at the truth, and a
// route through a wall is an error.
#include "sim/robot_simulator.h"

#include <cmath>
#include <fstream>
#include <sstream>
#include <string>

#include <gtest/gtest.h>

#include "core/carmen_reader.h"
#include "core/trajectory_io.h"
#include "sim/builtin_worlds.h"
#include "sim/carmen_log_writer.h"

namespace adit::sim {
namespace {

// A 12 x 6 m room with a pillar; route: round the pillar.
World Room() {
  World world({-7, -4}, {7, 4}, 0.02);
  world.AddRectangleOutline({-6, -3}, {6, 3}, 0.1);
  world.AddFilledRectangle({-1, -0.5}, {1, 0.5});
  return world;
}

const std::vector<Eigen::Vector2d> kRoute = {{4, -2}, {4, 2}, {-4, 2}, {-4, -2}, {0, -2}};

RobotSimulatorOptions Options(const core::Pose2& base_from_laser = {}) {
  RobotSimulatorOptions o;
  o.SetSeed(4);
  o.base_from_laser = base_from_laser;
  o.laser.SetFieldOfView(91, M_PI);
  o.laser.p_dropout = 0.01;
  o.laser.p_spurious_long = 0.01;
  o.follower.max_speed_mps = 1.0;
  return o;
}

TEST(RobotSimulatorTest, RunFollowsTheRouteWithGroundTruthBesideEveryMeasurement) {
  const core::Pose2 offset(0.2, 0.05, 0.1);
  absl::StatusOr<SimulationResult> run = SimulateRun(Room(), core::Pose2(0, -2, 0), kRoute, Options(offset));
  ASSERT_TRUE(run.ok()) << run.status();
  EXPECT_TRUE(run->route_completed);
  EXPECT_EQ(run->waypoints_reached, kRoute.size());
  EXPECT_NEAR(run->distance_m, 4 + 4 + 8 + 4 + 4, 1.5);
  // 5 Hz laser, 20 Hz odometry over the run.
  EXPECT_NEAR(double(run->scans.size()), run->duration_s * 5, 2);
  EXPECT_NEAR(double(run->odometry.size()), run->duration_s * 20, 2);
  for (const SimulatedScan& s : run->scans) {
    const core::Pose2 laser = s.map_from_base * offset;
    EXPECT_NEAR((laser.translation() - s.map_from_laser.translation()).norm(), 0, 1e-12);
    EXPECT_NEAR(s.scan.laser_pose.between(s.scan.odom_pose * offset).translation().norm(), 0, 1e-12);
  }
  // The odometry starts at the truth and drifts from it.
  EXPECT_NEAR(run->odometry.front().reading.pose.x(), 0.0, 1e-12);
  EXPECT_NEAR(run->odometry.front().reading.pose.y(), -2.0, 1e-12);
  const SimulatedOdometry& last = run->odometry.back();
  const double drift = (last.reading.pose.translation() - last.map_from_base.translation()).norm();
  EXPECT_GT(drift, 0.01);
  EXPECT_LT(drift, 3.0);
  // The robot ends near the last waypoint.
  EXPECT_LT((run->scans.back().map_from_base.translation() - kRoute.back()).norm(), 0.3);
}

// Stepping a RobotSimulator along one route gives SimulateRun's measurements exactly; a new route
// set while driving is followed from where the robot is, without stopping.
TEST(RobotSimulatorTest, SteppingGivesTheSameRunAndANewRouteIsFollowedWhileDriving) {
  const World world = Room();
  const RobotSimulatorOptions options = Options();
  absl::StatusOr<SimulationResult> whole = SimulateRun(world, core::Pose2(0, -2, 0), kRoute, options);
  ASSERT_TRUE(whole.ok()) << whole.status();
  absl::StatusOr<RobotSimulator> sim = RobotSimulator::Create(&world, core::Pose2(0, -2, 0), options);
  ASSERT_TRUE(sim.ok()) << sim.status();
  sim->SetRoute(kRoute);
  SimulationResult stepped;
  while (stepped.scans.size() < whole->scans.size()) {
    sim->Measure(&stepped);
    ASSERT_TRUE(sim->Move(&stepped).ok());
  }
  for (size_t i = 0; i < whole->scans.size(); ++i) {
    ASSERT_EQ(stepped.scans[i].scan.ranges_m, whole->scans[i].scan.ranges_m) << i;
    ASSERT_EQ(stepped.scans[i].scan.time_s, whole->scans[i].scan.time_s) << i;
  }
  // Drive towards (4, -2), then turn back to (-4, -2) half way, without stopping.
  absl::StatusOr<RobotSimulator> loop = RobotSimulator::Create(&world, core::Pose2(0, -2, 0), options);
  ASSERT_TRUE(loop.ok());
  loop->SetRoute({{4, -2}});
  SimulationResult run;
  while (loop->truth().x() < 2.0) {
    loop->Measure(&run);
    ASSERT_TRUE(loop->Move(&run).ok());
    ASSERT_LT(loop->elapsed_s(), 60);
  }
  loop->SetRoute({{-4, -2}});
  EXPECT_FALSE(loop->route_done());
  while (!loop->route_done()) {
    loop->Measure(&run);
    ASSERT_TRUE(loop->Move(&run).ok());
    ASSERT_LT(loop->elapsed_s(), 120);
  }
  EXPECT_LT((loop->truth().translation() - Eigen::Vector2d(-4, -2)).norm(), 0.3);
  EXPECT_GT(run.distance_m, 2.0 + 6.0 - 0.5);
}

TEST(RobotSimulatorTest, RouteThroughAWallIsAnError) {
  const absl::StatusOr<SimulationResult> run =
      SimulateRun(Room(), core::Pose2(-4, 0, 0), {{4, 0}}, Options());
  ASSERT_FALSE(run.ok());
  EXPECT_NE(run.status().message().find("hit an obstacle"), std::string::npos) << run.status();
}

void ExpectLogReadsBackAsSimulated(CarmenLaserMessage message, const core::Pose2& offset) {
  absl::StatusOr<SimulationResult> run =
      SimulateRun(Room(), core::Pose2(0, -2, 0), kRoute, Options(offset));
  ASSERT_TRUE(run.ok()) << run.status();
  const std::string path = ::testing::TempDir() + "/adit_sim_log_" +
                           std::to_string(int(message)) + ".clf.gz";
  CarmenLogWriterOptions writer;
  writer.laser_message = message;
  ASSERT_TRUE(WriteSimulatedLog(*run, path, writer).ok());
  core::CarmenReaderOptions ro;
  ro.strict = true;
  absl::StatusOr<core::CarmenLog> log = core::ReadCarmenLog(path, ro);
  ASSERT_TRUE(log.ok()) << log.status();
  ASSERT_EQ(log->scans.size(), run->scans.size());
  ASSERT_EQ(log->odometry.size(), run->odometry.size());
  for (size_t i = 0; i < run->scans.size(); ++i) {
    const core::LaserScan& want = run->scans[i].scan;
    const core::LaserScan& got = log->scans[i];
    ASSERT_EQ(got.ranges_m.size(), want.ranges_m.size());
    EXPECT_EQ(got.time_s, want.time_s);
    EXPECT_NEAR(got.angle_min_rad, want.angle_min_rad, 1e-6);
    EXPECT_NEAR(got.angle_increment_rad, want.angle_increment_rad, 1e-6);
    EXPECT_NEAR(got.max_range_m, want.max_range_m, 1e-6);
    for (size_t b = 0; b < want.ranges_m.size(); ++b) {
      ASSERT_NEAR(got.ranges_m[b], want.ranges_m[b], 5.1e-4) << i << " beam " << b;
    }
    EXPECT_NEAR(got.odom_pose.between(want.odom_pose).translation().norm(), 0, 2e-6);
    EXPECT_NEAR(got.laser_pose.between(want.laser_pose).translation().norm(), 0, 3e-6);
    EXPECT_NEAR(core::NormalizeAngle(got.laser_pose.theta() - want.laser_pose.theta()), 0, 2e-6);
    EXPECT_NEAR(got.base_from_laser.between(offset).translation().norm(), 0, 3e-6);
    EXPECT_NEAR(core::NormalizeAngle(got.base_from_laser.theta() - offset.theta()), 0, 3e-6);
  }
  for (size_t i = 0; i < run->odometry.size(); ++i) {
    EXPECT_EQ(log->odometry[i].time_s, run->odometry[i].reading.time_s);
    EXPECT_NEAR(log->odometry[i].pose.x(), run->odometry[i].reading.pose.x(), 1e-6);
  }

  // LOG.truth: one "timestamp x y theta" line per scan, the laser's true pose.
  std::ifstream truth_file(path + ".truth");
  std::string line;
  size_t lines = 0;
  while (std::getline(truth_file, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream fields(line);
    double t, x, y, th;
    std::string extra;
    ASSERT_TRUE(fields >> t >> x >> y >> th) << line;
    EXPECT_FALSE(fields >> extra) << line;
    EXPECT_EQ(t, run->scans[lines].scan.time_s);
    ++lines;
  }
  EXPECT_EQ(lines, run->scans.size());
  absl::StatusOr<std::vector<core::TimedPose2>> truth = core::ReadTrajectoryText(path + ".truth");
  ASSERT_TRUE(truth.ok()) << truth.status();
  for (size_t i = 0; i < truth->size(); ++i) {
    EXPECT_EQ((*truth)[i].time_s, log->scans[i].time_s);
    EXPECT_EQ((*truth)[i].pose.x(), run->scans[i].map_from_laser.x());
    EXPECT_EQ((*truth)[i].pose.theta(), run->scans[i].map_from_laser.theta());
  }
}

TEST(RobotSimulatorTest, RobotLaserLogReadsBackAsSimulatedWithTheFullMountOffset) {
  ExpectLogReadsBackAsSimulated(CarmenLaserMessage::kRobotLaser1, core::Pose2(0.2, 0.05, 0.1));
}

TEST(RobotSimulatorTest, FlaserLogReadsBackAsSimulatedWithAForwardOffset) {
  ExpectLogReadsBackAsSimulated(CarmenLaserMessage::kFlaser, core::Pose2(0.15, 0, 0));
}

TEST(RobotSimulatorTest, FlaserCannotCarryALateralOffset) {
  absl::StatusOr<SimulationResult> run =
      SimulateRun(Room(), core::Pose2(0, -2, 0), {{2, -2}}, Options(core::Pose2(0.1, 0.1, 0)));
  ASSERT_TRUE(run.ok()) << run.status();
  CarmenLogWriterOptions writer;
  writer.laser_message = CarmenLaserMessage::kFlaser;
  EXPECT_FALSE(FormatCarmenLog(*run, writer).ok());
}

TEST(RobotSimulatorTest, SameSeedSameRun) {
  absl::StatusOr<SimWorld> world = MakeBuiltinWorld("mine_grid", 3);
  ASSERT_TRUE(world.ok());
  RobotSimulatorOptions o;
  o.SetSeed(9);
  o.max_duration_s = 15;
  absl::StatusOr<SimulationResult> a = SimulateRun(world->world, world->start, world->route, o);
  absl::StatusOr<SimulationResult> b = SimulateRun(world->world, world->start, world->route, o);
  ASSERT_TRUE(a.ok() && b.ok());
  ASSERT_EQ(a->scans.size(), b->scans.size());
  EXPECT_EQ(a->scans.back().scan.ranges_m, b->scans.back().scan.ranges_m);
  EXPECT_EQ(a->odometry.back().reading.pose.x(), b->odometry.back().reading.pose.x());
  EXPECT_FALSE(a->route_completed);  // 15 s of a longer route
}

}  // namespace
}  // namespace adit::sim
