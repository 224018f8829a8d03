// MapService.PlanRoute on the real server (127.0.0.1 port 0): a route on the global map of the
// robot's component, the start defaulting to the robot's latest pose, the auth rules (operator
// and admin for any robot, a robot token only for its own robot) and field validation.
#include <chrono>
#include <cmath>
#include <fstream>
#include <limits>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "backend/map_draw.h"
#include "backend/planning/planner.h"
#include "backend/planning/terrain.h"
#include "proto/convert.h"
#include "server/graph_worker.h"
#include "server/map_server.h"
#include "tests/server/test_util.h"

namespace adit::server {
namespace {

using ::testing::HasSubstr;
using testing::Context;
using testing::MakeSubmap;
using testing::TempDir;
using testing::Upload;

class PlanRouteTest : public ::testing::Test {
 protected:
  void SetUp() override {
    {
      std::ofstream out(dir_.file("tokens"));
      out << "tok-alpha robot alpha\ntok-beta robot beta\ntok-operator operator\n";
    }
    ServerOptions options;
    options.data_dir = dir_.file("data");
    options.listen_address = "127.0.0.1:0";
    options.announce = false;
    options.tokens_file = dir_.file("tokens");
    auto server = MapServer::Start(options);
    ASSERT_TRUE(server.ok()) << server.status();
    server_ = std::move(*server);
    channel_ = testing::InsecureChannel(server_->address());
    robots_ = adit::v1::RobotService::NewStub(channel_);
    map_ = adit::v1::MapService::NewStub(channel_);
    // Three submaps 2 m apart: a free band y in [-0.75, 0.25] below a wall, x in [-1, 5].
    auto up = Upload(*robots_, "tok-alpha",
                     {MakeSubmap("alpha", 0), MakeSubmap("alpha", 1), MakeSubmap("alpha", 2)});
    ASSERT_EQ(up.acks.size(), 3u);
    server_->WaitUntilIdle();
  }

  grpc::Status Plan(const std::string& token, const adit::v1::PlanRouteRequest& request,
                    adit::v1::PlanRouteResponse* response) {
    auto ctx = Context(token);
    return map_->PlanRoute(ctx.get(), request, response);
  }

  static adit::v1::PlanRouteRequest Request() { return testing::AlongTheBand("alpha"); }

  TempDir dir_;
  std::unique_ptr<MapServer> server_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<adit::v1::RobotService::Stub> robots_;
  std::unique_ptr<adit::v1::MapService::Stub> map_;
};

TEST_F(PlanRouteTest, PlansARouteAlongTheGlobalMap) {
  adit::v1::PlanRouteResponse r;
  ASSERT_TRUE(Plan("tok-operator", Request(), &r).ok());
  ASSERT_TRUE(r.found()) << r.reason();
  ASSERT_GE(r.path_size(), 2);
  EXPECT_EQ(r.path_size(), r.reverse_size());
  EXPECT_NEAR(r.path(0).x_m(), 0.0, 1e-9);
  const adit::v1::Pose2& end = r.path(r.path_size() - 1);
  EXPECT_LE(std::hypot(end.x_m() - 3.5, end.y_m() + 0.25), r.goal_radius_m() + 1e-9);
  EXPECT_GT(r.length_m(), 3.0);
  EXPECT_LT(r.length_m(), 4.0);
  EXPECT_GT(r.version(), 0u);
  for (const adit::v1::Pose2& p : r.path()) {
    EXPECT_GT(p.y_m(), -0.75 + 0.3);  // the footprint and its clearance stay in the band
    EXPECT_LT(p.y_m(), 0.25 - 0.3);
  }
}

// The planner's map comes from the live view's tiles and follows a new version by rewriting only
// the tiles that changed; the routes equal those planned on maps drawn from the submaps.
TEST_F(PlanRouteTest, FollowsNewVersionsFromTheLiveViewsTiles) {
  adit::v1::PlanRouteResponse first;
  ASSERT_TRUE(Plan("tok-operator", Request(), &first).ok());
  ASSERT_TRUE(first.found()) << first.reason();
  EXPECT_GE(first.map_tiles_changed(), 1);  // from tiles (-1: drawn from the submaps)
  adit::v1::PlanRouteResponse again;
  ASSERT_TRUE(Plan("tok-operator", Request(), &again).ok());
  EXPECT_EQ(again.version(), first.version());
  EXPECT_EQ(again.map_update_s(), 0.0);
  EXPECT_EQ(again.map_tiles_changed(), 0);

  // A fourth submap extends the band to x = 7.
  auto up = Upload(*robots_, "tok-alpha", {MakeSubmap("alpha", 3)});
  ASSERT_EQ(up.acks.size(), 1u);
  server_->WaitUntilIdle();
  // A component planned on a moment ago takes the latest view without waiting: let the
  // publisher (following since the calls above) draw the new version first.
  const uint64_t graph_version = server_->worker().snapshot()->version;
  for (int i = 0; i < 10 && server_->publisher().latest()->version() < graph_version; ++i) {
    server_->publisher().WaitNewer(server_->publisher().latest()->version(),
                                   std::chrono::steady_clock::now() + std::chrono::seconds(5));
  }
  ASSERT_GE(server_->publisher().latest()->version(), graph_version);
  adit::v1::PlanRouteRequest farther = Request();
  farther.set_goal_x_m(5.5);
  adit::v1::PlanRouteResponse grown;
  ASSERT_TRUE(Plan("tok-operator", farther, &grown).ok());
  ASSERT_TRUE(grown.found()) << grown.reason();
  EXPECT_GT(grown.version(), first.version());
  EXPECT_GE(grown.map_tiles_changed(), 1);
  EXPECT_GT(grown.length_m(), 5.0);

  // The same plan in process on GetMap's grid of that version, with a C-space built from
  // scratch: the same path (the server's C-space was updated tile by tile).
  adit::v1::GetMapRequest get;
  get.set_robot("alpha");
  adit::v1::GetMapResponse got;
  {
    auto ctx = Context("tok-operator");
    ASSERT_TRUE(map_->GetMap(ctx.get(), get, &got).ok());
  }
  ASSERT_EQ(got.version(), grown.version());
  core::OccupancyGridOptions grid_options;
  grid_options.min_log_odds = -backend::map_draw::kMapLogOddsLimit;
  grid_options.max_log_odds = backend::map_draw::kMapLogOddsLimit;
  auto grid = proto_convert::FromProto(got.grid(), "grid", proto_convert::SubmapLimits::Unlimited(),
                                       grid_options);
  ASSERT_TRUE(grid.ok()) << grid.status();
  backend::planning::CSpace cspace(backend::planning::FootprintOptions{}, 64);
  cspace.Update(std::make_shared<backend::planning::CostGrid>(
                    backend::planning::CostFromOccupancy(*grid)),
                1);
  backend::planning::Planner planner(&cspace, backend::planning::PlannerOptions{});
  auto local = planner.Plan({core::Pose2(0.0, -0.25, 0.0), Eigen::Vector2d(5.5, -0.25), std::nullopt});
  ASSERT_TRUE(local.ok()) << local.status();
  ASSERT_TRUE(local->found);
  ASSERT_EQ(int(local->path.size()), grown.path_size());
  for (int i = 0; i < grown.path_size(); ++i) {
    EXPECT_EQ(local->path[size_t(i)].x_m, grown.path(i).x_m()) << i;
    EXPECT_EQ(local->path[size_t(i)].y_m, grown.path(i).y_m()) << i;
    EXPECT_EQ(local->path[size_t(i)].theta_rad, grown.path(i).theta_rad()) << i;
  }
  EXPECT_EQ(local->cost, grown.cost());
}

TEST_F(PlanRouteTest, UnreachableGoalIsAnAnswerWithAReason) {
  adit::v1::PlanRouteRequest request = Request();
  request.set_goal_y_m(3.0);  // beyond the wall, unknown space
  adit::v1::PlanRouteResponse r;
  ASSERT_TRUE(Plan("tok-operator", request, &r).ok());
  EXPECT_FALSE(r.found());
  EXPECT_THAT(r.reason(), HasSubstr("unnavigable"));
}

TEST_F(PlanRouteTest, StartDefaultsToTheRobotsLatestPose) {
  adit::v1::GetTrajectoriesResponse trajectories;
  {
    auto ctx = Context("tok-operator");
    ASSERT_TRUE(map_->GetTrajectories(ctx.get(), {}, &trajectories).ok());
  }
  ASSERT_EQ(trajectories.trajectories_size(), 1);
  const auto& poses = trajectories.trajectories(0).poses();
  ASSERT_FALSE(poses.empty());
  const adit::v1::Pose2& latest = poses[poses.size() - 1].pose();
  adit::v1::PlanRouteRequest request = Request();
  request.clear_start();
  adit::v1::PlanRouteResponse r;
  ASSERT_TRUE(Plan("tok-alpha", request, &r).ok());
  EXPECT_NEAR(r.start().x_m(), latest.x_m(), 1e-9);
  EXPECT_NEAR(r.start().y_m(), latest.y_m(), 1e-9);
  EXPECT_NEAR(r.start().theta_rad(), latest.theta_rad(), 1e-9);
}

TEST_F(PlanRouteTest, GoAheadGoalFollowsTheRobotsRecentDirection) {
  adit::v1::PlanRouteRequest request;
  request.set_robot("alpha");
  request.mutable_start()->set_x_m(0.0);
  request.mutable_start()->set_y_m(-0.25);
  request.set_go_ahead_m(1.5);
  adit::v1::PlanRouteResponse r;
  ASSERT_TRUE(Plan("tok-operator", request, &r).ok());
  adit::v1::GetTrajectoriesResponse trajectories;
  {
    auto ctx = Context("tok-operator");
    ASSERT_TRUE(map_->GetTrajectories(ctx.get(), {}, &trajectories).ok());
  }
  const auto& poses = trajectories.trajectories(0).poses();
  const adit::v1::Pose2& latest = poses[poses.size() - 1].pose();
  // The robot drove along +x (up to the small heading drift of the test submaps).
  EXPECT_NEAR(r.goal().x_m(), latest.x_m() + 1.5, 0.1);
  EXPECT_NEAR(r.goal().y_m(), latest.y_m(), 0.1);
  EXPECT_NEAR(r.goal().theta_rad(), 0.0, 0.1);
  request.set_go_ahead_m(-1);
  const grpc::Status s = Plan("tok-operator", request, &r);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("go_ahead_m"));
}

TEST_F(PlanRouteTest, RobotTokensPlanOnlyForTheirOwnRobot) {
  adit::v1::PlanRouteResponse r;
  EXPECT_TRUE(Plan("tok-alpha", Request(), &r).ok());
  const grpc::Status other = Plan("tok-beta", Request(), &r);
  EXPECT_EQ(other.error_code(), grpc::StatusCode::PERMISSION_DENIED);
  EXPECT_THAT(other.error_message(), HasSubstr("own robot"));
  EXPECT_EQ(Plan("", Request(), &r).error_code(), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_EQ(Plan("tok-wrong", Request(), &r).error_code(), grpc::StatusCode::UNAUTHENTICATED);
}

TEST_F(PlanRouteTest, InvalidFieldsAreRefusedNamingTheField) {
  adit::v1::PlanRouteResponse r;
  adit::v1::PlanRouteRequest request = Request();
  request.set_goal_x_m(std::numeric_limits<double>::quiet_NaN());
  grpc::Status s = Plan("tok-operator", request, &r);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("goal_x_m"));
  request = Request();
  request.mutable_start()->set_theta_rad(std::numeric_limits<double>::infinity());
  s = Plan("tok-operator", request, &r);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("start.theta_rad"));
  request = Request();
  request.set_robot("");
  s = Plan("tok-operator", request, &r);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("robot"));
  request = Request();
  request.set_robot("nobody");
  EXPECT_EQ(Plan("tok-operator", request, &r).error_code(), grpc::StatusCode::NOT_FOUND);
}

// A finite but absurd heading (issue 27: 1e300 made remainder() meaningless and the search ran
// to max_expansions at every goal radius, 74 s) is refused at once naming the field; headings
// within the range are normalised.
TEST_F(PlanRouteTest, AbsurdAnglesAreRefusedAtOnceNamingTheField) {
  adit::v1::PlanRouteResponse r;
  adit::v1::PlanRouteRequest request = Request();
  request.set_has_goal_theta(true);
  request.set_goal_theta_rad(1e300);
  const auto t0 = std::chrono::steady_clock::now();
  grpc::Status s = Plan("tok-operator", request, &r);
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), 1.0);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("goal_theta_rad"));
  EXPECT_THAT(s.error_message(), HasSubstr("1e+06 rad"));
  request = Request();
  request.mutable_start()->set_theta_rad(-2e6);
  s = Plan("tok-operator", request, &r);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("start.theta_rad"));
  request = Request();
  request.mutable_start()->set_theta_rad(4 * M_PI + 0.25);
  request.set_has_goal_theta(true);
  request.set_goal_theta_rad(-6 * M_PI);
  ASSERT_TRUE(Plan("tok-operator", request, &r).ok());
  EXPECT_NEAR(r.start().theta_rad(), 0.25, 1e-9);
  EXPECT_NEAR(r.goal().theta_rad(), 0.0, 1e-9);
  EXPECT_TRUE(r.found()) << r.reason();
}

// The call's cancellation reaches the planner: a cancelled call stops with CANCELLED and the
// planner is free for the next plan at once.
TEST_F(PlanRouteTest, ACancelledCallStopsTheSearch) {
  MapServiceImpl& maps = server_->map_service();
  int polls = 0;
  absl::StatusOr<adit::v1::PlanRouteResponse> cancelled =
      maps.Route(Request(), [&polls] { return ++polls >= 1; });
  EXPECT_EQ(cancelled.status().code(), absl::StatusCode::kCancelled) << cancelled.status();
  EXPECT_GE(polls, 1);
  absl::StatusOr<adit::v1::PlanRouteResponse> next = maps.Route(Request());
  ASSERT_TRUE(next.ok()) << next.status();
  EXPECT_TRUE(next->found()) << next->reason();
}

}  // namespace
}  // namespace adit::server
