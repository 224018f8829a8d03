#include "proto/convert.h"

#include <cmath>
#include <limits>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

namespace adit::proto_convert {
namespace {

using ::testing::HasSubstr;
using ::testing::StartsWith;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

core::Submap MakeSubmap() {
  core::Submap s;
  s.id.index = 3;
  s.first_scan_time_s = 10.0;
  s.last_scan_time_s = 12.5;
  s.grid_geometry.resolution_m = 0.1;
  s.grid_geometry.origin_m = Eigen::Vector2d(-2.0, -1.5);
  s.grid_geometry.width = 40;
  s.grid_geometry.height = 30;
  std::vector<uint8_t> cells(40 * 30);
  for (size_t i = 0; i < cells.size(); ++i) cells[i] = uint8_t(i % 256);
  s.grid_cells = core::GridCells(cells);
  for (int i = 0; i < 50; ++i) s.points.emplace_back(0.1f * i, -0.05f * i);
  s.scan_poses = {{10.0, core::Pose2(0, 0, 0)}, {11.0, core::Pose2(0.5, 0.1, 0.2)},
                  {12.5, core::Pose2(1.0, 0.3, -0.4)}};
  s.previous_from_this = core::Pose2(4.0, 1.0, 0.3);
  s.covariance << 0.04, 0.01, 0.0, 0.01, 0.05, 0.002, 0.0, 0.002, 0.01;
  s.local_pose = core::Pose2(10.0, -3.0, 1.2);
  return s;
}

adit::v1::Submap MakeProto() {
  adit::v1::Submap p;
  ToProto(MakeSubmap(), "robot_1", &p);
  return p;
}

void ExpectRefused(const adit::v1::Submap& p, const std::string& field_prefix,
                   const std::string& detail = "") {
  auto r = FromProto(p, SubmapLimits{});
  ASSERT_FALSE(r.ok()) << "accepted a bad submap; expected refusal naming " << field_prefix;
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(r.status().message()), StartsWith(field_prefix));
  if (!detail.empty()) {
    EXPECT_THAT(std::string(r.status().message()), HasSubstr(detail));
  }
}

TEST(ProtoConvertTest, SubmapRoundTripKeepsEveryField) {
  const core::Submap in = MakeSubmap();
  adit::v1::Submap p;
  ToProto(in, "robot_1", &p);
  EXPECT_EQ(p.robot(), "robot_1");
  auto out = FromProto(p, SubmapLimits{});
  ASSERT_TRUE(out.ok()) << out.status();
  EXPECT_EQ(out->id.robot, 0);
  EXPECT_EQ(out->id.index, 3);
  EXPECT_EQ(out->first_scan_time_s, in.first_scan_time_s);
  EXPECT_EQ(out->last_scan_time_s, in.last_scan_time_s);
  EXPECT_EQ(out->grid_geometry, in.grid_geometry);
  EXPECT_EQ(out->grid_cells.Decode(), in.grid_cells.Decode());
  ASSERT_EQ(out->points.size(), in.points.size());
  for (size_t i = 0; i < in.points.size(); ++i) EXPECT_EQ(out->points[i], in.points[i]);
  ASSERT_EQ(out->scan_poses.size(), in.scan_poses.size());
  for (size_t i = 0; i < in.scan_poses.size(); ++i) {
    EXPECT_EQ(out->scan_poses[i].time_s, in.scan_poses[i].time_s);
    EXPECT_EQ(out->scan_poses[i].pose.vector(), in.scan_poses[i].pose.vector());
  }
  EXPECT_EQ(out->previous_from_this.vector(), in.previous_from_this.vector());
  EXPECT_EQ(out->covariance, in.covariance);
  EXPECT_EQ(out->local_pose.vector(), in.local_pose.vector());
  // Converting back gives the same bytes.
  adit::v1::Submap again;
  ToProto(*out, "robot_1", &again);
  EXPECT_EQ(again.SerializeAsString(), p.SerializeAsString());
}

TEST(ProtoConvertTest, RefusesBadRobotNames) {
  auto p = MakeProto();
  p.set_robot("");
  ExpectRefused(p, "submap.robot", "empty");
  p.set_robot("bad name");
  ExpectRefused(p, "submap.robot", "[A-Za-z0-9_.-]");
  p.set_robot(std::string(65, 'a'));
  ExpectRefused(p, "submap.robot", "64");
  p.set_robot(std::string(64, 'a'));
  EXPECT_TRUE(FromProto(p, SubmapLimits{}).ok());
  EXPECT_TRUE(ValidateRobotName("a-b_c.9", "robot").ok());
  EXPECT_FALSE(ValidateRobotName("a/b", "robot").ok());
}

TEST(ProtoConvertTest, RefusesNegativeIndex) {
  auto p = MakeProto();
  p.set_index(-1);
  ExpectRefused(p, "submap.index");
}

TEST(ProtoConvertTest, RefusesBadTimes) {
  auto p = MakeProto();
  p.set_first_scan_time_s(kNaN);
  ExpectRefused(p, "submap.first_scan_time_s", "not finite");
  p = MakeProto();
  p.set_last_scan_time_s(std::numeric_limits<double>::infinity());
  ExpectRefused(p, "submap.last_scan_time_s", "not finite");
  p = MakeProto();
  p.set_first_scan_time_s(20.0);
  ExpectRefused(p, "submap.last_scan_time_s", "before first_scan_time_s");
}

TEST(ProtoConvertTest, RefusesBadGridGeometry) {
  auto p = MakeProto();
  p.mutable_grid()->clear_geometry();
  ExpectRefused(p, "submap.grid.geometry", "missing");
  p = MakeProto();
  p.mutable_grid()->mutable_geometry()->set_resolution_m(0);
  ExpectRefused(p, "submap.grid.geometry.resolution_m");
  p.mutable_grid()->mutable_geometry()->set_resolution_m(-0.05);
  ExpectRefused(p, "submap.grid.geometry.resolution_m");
  p.mutable_grid()->mutable_geometry()->set_resolution_m(kNaN);
  ExpectRefused(p, "submap.grid.geometry.resolution_m");
  p.mutable_grid()->mutable_geometry()->set_resolution_m(11.0);
  ExpectRefused(p, "submap.grid.geometry.resolution_m");
  p.mutable_grid()->mutable_geometry()->set_resolution_m(10.0000001);  // quoted exactly
  ExpectRefused(p, "submap.grid.geometry.resolution_m", "got 10.0000001");
  p = MakeProto();
  p.mutable_grid()->mutable_geometry()->set_origin_x_m(kNaN);
  ExpectRefused(p, "submap.grid.geometry.origin_x_m", "not finite");
  p = MakeProto();
  p.mutable_grid()->mutable_geometry()->set_width(0);
  ExpectRefused(p, "submap.grid.geometry.width");
  p = MakeProto();
  p.mutable_grid()->mutable_geometry()->set_height(-3);
  ExpectRefused(p, "submap.grid.geometry.height");
  p = MakeProto();
  p.mutable_grid()->mutable_geometry()->set_width(1 << 16);
  p.mutable_grid()->mutable_geometry()->set_height(1 << 16);  // overflow-free product check
  ExpectRefused(p, "submap.grid.geometry", "limit");
}

TEST(ProtoConvertTest, RefusesCellCountThatDoesNotMatchGrid) {
  auto p = MakeProto();
  p.mutable_grid()->set_cells(std::string(1000, '\x01'));
  ExpectRefused(p, "submap.grid.cells", "1000 bytes for a 40x30 grid");
}

TEST(ProtoConvertTest, RefusesBadPoints) {
  auto p = MakeProto();
  p.add_points_xy(1.0f);
  ExpectRefused(p, "submap.points_xy", "odd");
  p = MakeProto();
  p.set_points_xy(7, std::numeric_limits<float>::quiet_NaN());
  ExpectRefused(p, "submap.points_xy[7]", "not finite");
  p = MakeProto();
  SubmapLimits limits;
  limits.max_points = 10;
  auto r = FromProto(p, limits);
  ASSERT_FALSE(r.ok());
  EXPECT_THAT(std::string(r.status().message()), StartsWith("submap.points_xy"));
}

TEST(ProtoConvertTest, RefusesBadScanPoses) {
  auto p = MakeProto();
  p.clear_scan_poses();
  ExpectRefused(p, "submap.scan_poses", "empty");
  p = MakeProto();
  p.mutable_scan_poses(1)->mutable_pose()->set_theta_rad(kNaN);
  ExpectRefused(p, "submap.scan_poses[1].pose.theta_rad", "not finite");
  p = MakeProto();
  p.mutable_scan_poses(2)->set_time_s(kNaN);
  ExpectRefused(p, "submap.scan_poses[2].time_s", "not finite");
  p = MakeProto();
  SubmapLimits limits;
  limits.max_scan_poses = 2;
  auto r = FromProto(p, limits);
  ASSERT_FALSE(r.ok());
  EXPECT_THAT(std::string(r.status().message()), StartsWith("submap.scan_poses"));
}

TEST(ProtoConvertTest, RefusesNonFinitePoses) {
  auto p = MakeProto();
  p.mutable_previous_from_this()->set_x_m(kNaN);
  ExpectRefused(p, "submap.previous_from_this.x_m", "not finite");
  p = MakeProto();
  p.mutable_local_pose()->set_y_m(-std::numeric_limits<double>::infinity());
  ExpectRefused(p, "submap.local_pose.y_m", "not finite");
}

TEST(ProtoConvertTest, RefusesCoordinatesBeyondTheirBoundsNamingTheField) {
  auto p = MakeProto();
  p.mutable_grid()->mutable_geometry()->set_origin_x_m(1e12);
  ExpectRefused(p, "submap.grid.geometry.origin_x_m", "outside [-1000, 1000] m");
  p = MakeProto();
  p.mutable_grid()->mutable_geometry()->set_origin_y_m(999.0);  // the far corner is beyond
  ExpectRefused(p, "submap.grid.geometry (far corner y)");
  p = MakeProto();
  p.set_index(0);
  p.mutable_previous_from_this()->set_x_m(1e300);
  ExpectRefused(p, "submap.previous_from_this.x_m", "position in the map frame");
  p.mutable_previous_from_this()->set_x_m(5e5);  // a first pose far out in the map frame is fine
  EXPECT_TRUE(FromProto(p, SubmapLimits{}).ok());
  p = MakeProto();
  p.mutable_previous_from_this()->set_y_m(-1500);  // index 3: a step from the previous submap
  ExpectRefused(p, "submap.previous_from_this.y_m", "step from the previous submap");
  p = MakeProto();
  p.mutable_scan_poses(1)->mutable_pose()->set_x_m(2e3);
  ExpectRefused(p, "submap.scan_poses[1].pose.x_m");
  p = MakeProto();
  p.set_points_xy(7, 1e5f);
  ExpectRefused(p, "submap.points_xy[7]");
  p = MakeProto();
  p.mutable_local_pose()->set_x_m(-2e6);
  ExpectRefused(p, "submap.local_pose.x_m");
}

TEST(ProtoConvertTest, RefusesBadCovariance) {
  auto p = MakeProto();
  p.mutable_covariance()->clear_values();
  ExpectRefused(p, "submap.covariance", "0 values, expected 9");
  p = MakeProto();
  p.mutable_covariance()->add_values(1.0);
  ExpectRefused(p, "submap.covariance", "10 values");
  p = MakeProto();
  p.mutable_covariance()->set_values(4, kNaN);
  ExpectRefused(p, "submap.covariance.values[4]", "not finite");
  p = MakeProto();
  p.mutable_covariance()->set_values(1, 0.03);  // (0,1) != (1,0)
  ExpectRefused(p, "submap.covariance", "not symmetric positive-definite");
  p = MakeProto();
  p.mutable_covariance()->set_values(8, -0.01);  // negative variance
  ExpectRefused(p, "submap.covariance", "not symmetric positive-definite");
  p = MakeProto();
  for (int i = 0; i < 9; ++i) p.mutable_covariance()->set_values(i, 0.0);
  ExpectRefused(p, "submap.covariance", "not symmetric positive-definite");
}

TEST(ProtoConvertTest, GridRoundTripKeepsCells) {
  core::GridGeometry g;
  g.resolution_m = 0.2;
  g.origin_m = Eigen::Vector2d(1.0, 2.0);
  g.width = 8;
  g.height = 5;
  std::vector<uint8_t> cells(40, 0);
  cells[3] = 1;
  cells[17] = 128;
  cells[39] = 255;
  const auto grid = core::OccupancyGrid::FromBytes({}, g, cells);
  adit::v1::Grid p;
  ToProto(grid, &p);
  EXPECT_EQ(p.cells().size(), 40u);
  auto back = FromProto(p, "grid", SubmapLimits{});
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->geometry(), g);
  EXPECT_EQ(back->ToBytes(), grid.ToBytes());
  p.set_cells("abc");
  auto bad = FromProto(p, "grid", SubmapLimits{});
  ASSERT_FALSE(bad.ok());
  EXPECT_THAT(std::string(bad.status().message()), StartsWith("grid.cells: 3 bytes for a 8x5"));
}

TEST(ProtoConvertTest, PoseAndMatrixConversions) {
  adit::v1::Pose2 p;
  ToProto(core::Pose2(1.5, -2.0, 0.7), &p);
  EXPECT_EQ(p.x_m(), 1.5);
  EXPECT_EQ(p.y_m(), -2.0);
  EXPECT_DOUBLE_EQ(p.theta_rad(), 0.7);
  auto back = FromProto(p, "pose");
  ASSERT_TRUE(back.ok());
  EXPECT_EQ(back->vector(), core::Pose2(1.5, -2.0, 0.7).vector());

  adit::v1::TimedPose2 tp;
  ToProto(core::TimedPose2{3.25, core::Pose2(1, 2, 3)}, &tp);
  auto tback = FromProto(tp, "t");
  ASSERT_TRUE(tback.ok());
  EXPECT_EQ(tback->time_s, 3.25);

  Eigen::Matrix3d m;
  m << 1, 2, 3, 4, 5, 6, 7, 8, 9;
  adit::v1::Matrix3 pm;
  ToProto(m, &pm);
  EXPECT_EQ(pm.values(1), 2.0);  // row-major
  EXPECT_EQ(pm.values(3), 4.0);
  auto mback = FromProto(pm, "m", /*require_spd=*/false);
  ASSERT_TRUE(mback.ok());
  EXPECT_EQ(*mback, m);
  EXPECT_FALSE(FromProto(pm, "m", /*require_spd=*/true).ok());
}

TEST(ProtoConvertTest, ConstraintToGraphConstraint) {
  backend::Constraint c;
  c.id.value = 42;
  c.from = {1, 4};
  c.to = {2, 7};
  c.from_to = core::Pose2(1.0, 2.0, 0.5);
  c.information = Eigen::Matrix3d::Identity() * 10.0;
  c.type = backend::ConstraintType::kInterRobot;
  c.status = backend::ConstraintStatus::kRejected;
  c.level = 17;
  c.log_likelihood = -2.5;
  c.accept_cost = 31.25;
  adit::v1::GraphConstraint p;
  ToProto(c, "alpha", "beta", &p);
  // The data-association decision travels with it.
  EXPECT_EQ(p.level(), 17);
  EXPECT_EQ(p.log_likelihood(), -2.5);
  EXPECT_EQ(p.accept_cost(), 31.25);
  EXPECT_EQ(p.id(), 42);
  EXPECT_EQ(p.from_robot(), "alpha");
  EXPECT_EQ(p.from_index(), 4);
  EXPECT_EQ(p.to_robot(), "beta");
  EXPECT_EQ(p.to_index(), 7);
  EXPECT_EQ(p.from_to().x_m(), 1.0);
  ASSERT_EQ(p.information().values_size(), 9);
  EXPECT_EQ(p.information().values(0), 10.0);
  EXPECT_EQ(p.information().values(1), 0.0);
  EXPECT_EQ(p.type(), adit::v1::CONSTRAINT_TYPE_INTER_ROBOT);
  EXPECT_EQ(p.status(), adit::v1::CONSTRAINT_STATUS_REJECTED);
  EXPECT_EQ(ToProto(backend::ConstraintType::kSequential), adit::v1::CONSTRAINT_TYPE_SEQUENTIAL);
  EXPECT_EQ(ToProto(backend::ConstraintType::kLoopClosure),
            adit::v1::CONSTRAINT_TYPE_LOOP_CLOSURE);
  EXPECT_EQ(ToProto(backend::ConstraintStatus::kCandidate),
            adit::v1::CONSTRAINT_STATUS_CANDIDATE);
}

// Robots 0 and 2 joined (robot_component as backend::RobotComponents fills it), 1 alone, 3 without
// a submap in the snapshot.
TEST(ProtoConvertTest, ComponentFieldsNameTheRootAndTheJoinedRobots) {
  backend::MapSnapshot snapshot;
  snapshot.robot_component = {{0, 0}, {1, 1}, {2, 0}};
  const RobotNamer name = [](int32_t id) { return "r" + std::to_string(id); };
  EXPECT_EQ(RobotsOfComponent(snapshot, 0), (std::vector<int32_t>{0, 2}));
  EXPECT_EQ(RobotsOfComponent(snapshot, 1), (std::vector<int32_t>{1}));
  EXPECT_TRUE(RobotsOfComponent(snapshot, 3).empty());

  adit::v1::Trajectory t;
  t.add_joined_with("stale");
  SetComponent(snapshot, 2, name, &t);
  EXPECT_EQ(t.component(), "r0");
  ASSERT_EQ(t.joined_with_size(), 1);
  EXPECT_EQ(t.joined_with(0), "r0");
  SetComponent(snapshot, 0, name, &t);
  EXPECT_EQ(t.component(), "r0");
  ASSERT_EQ(t.joined_with_size(), 1);
  EXPECT_EQ(t.joined_with(0), "r2");

  adit::v1::RobotInfo info;
  SetComponent(snapshot, 1, name, &info);
  EXPECT_EQ(info.component(), "r1");
  EXPECT_EQ(info.joined_with_size(), 0);
  SetComponent(snapshot, 3, name, &info);  // no submap yet: its own component
  EXPECT_EQ(info.component(), "r3");
  EXPECT_EQ(info.joined_with_size(), 0);
}

}  // namespace
}  // namespace adit::proto_convert
