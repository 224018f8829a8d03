// ExplorationService.NextGoal on the real server (127.0.0.1 port 0): two robots upload a few
// submaps each and ask for goals; a frontier goal with its C-space route, the goal kept when
// asked again, another goal after goal_not_reached, and the auth and status rules.
#include <cmath>
#include <fstream>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "adit/v1/exploration_service.grpc.pb.h"
#include "server/map_server.h"
#include "tests/server/test_util.h"

namespace adit::server {
namespace {

using ::testing::HasSubstr;
using testing::Context;
using testing::MakeSubmap;
using testing::TempDir;
using testing::Upload;
using adit::v1::NextGoalRequest;
using adit::v1::NextGoalResponse;

class ExplorationServiceTest : public ::testing::Test {
 protected:
  void SetUp() override {
    {
      std::ofstream out(dir_.file("tokens"));
      out << "tok-alpha robot alpha\ntok-beta robot beta\ntok-gamma robot gamma\n"
             "tok-operator operator\n";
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
    explore_ = adit::v1::ExplorationService::NewStub(channel_);
    // Each robot: three submaps 2 m apart, a free band y in [-0.75, 0.25] below a wall,
    // x in [-1, 5]; unknown beyond, so its ends and its lower edge are frontiers.
    for (const char* robot : {"alpha", "beta"}) {
      const std::string token = std::string("tok-") + robot;
      auto up = Upload(*robots_, token,
                       {MakeSubmap(robot, 0), MakeSubmap(robot, 1), MakeSubmap(robot, 2)});
      ASSERT_EQ(up.acks.size(), 3u);
    }
    server_->WaitUntilIdle();
  }

  static NextGoalRequest Request(const std::string& robot) {
    NextGoalRequest r;
    r.set_robot(robot);
    r.mutable_start()->set_x_m(2.0);
    r.mutable_start()->set_y_m(-0.25);
    return r;
  }
  grpc::Status Ask(const std::string& token, const NextGoalRequest& request,
                   NextGoalResponse* response) {
    auto ctx = Context(token);
    return explore_->NextGoal(ctx.get(), request, response);
  }

  TempDir dir_;
  std::unique_ptr<MapServer> server_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<adit::v1::RobotService::Stub> robots_;
  std::unique_ptr<adit::v1::ExplorationService::Stub> explore_;
};

void ExpectRouteToGoal(const NextGoalResponse& r) {
  ASSERT_EQ(r.reason(), NextGoalResponse::FRONTIER) << r.detail();
  ASSERT_GE(r.route_size(), 2);
  EXPECT_NEAR(r.route(0).x_m(), 2.0, 1e-9);
  const adit::v1::Pose2& end = r.route(r.route_size() - 1);
  EXPECT_LT(std::hypot(end.x_m() - r.goal().x_m(), end.y_m() - r.goal().y_m()), 0.5);
  EXPECT_GT(r.route_length_m(), 0);
  EXPECT_GE(r.route_cost(), r.route_length_m() - 1e-9);
  EXPECT_GT(r.frontier_gain_m2(), 0);
  EXPECT_GT(r.frontiers(), 0);
}

TEST_F(ExplorationServiceTest, EachRobotGetsAFrontierOfItsOwnComponentWithItsRoute) {
  NextGoalResponse a, b;
  ASSERT_TRUE(Ask("tok-alpha", Request("alpha"), &a).ok());
  ExpectRouteToGoal(a);
  ASSERT_TRUE(Ask("tok-beta", Request("beta"), &b).ok());
  ExpectRouteToGoal(b);
  // Not joined: each explores its own component (its own map frame).
  EXPECT_NE(a.component(), b.component());
  EXPECT_FALSE(a.kept());
  // Asking again keeps the goal.
  NextGoalResponse again;
  ASSERT_TRUE(Ask("tok-alpha", Request("alpha"), &again).ok());
  EXPECT_TRUE(again.kept()) << again.detail();
  EXPECT_EQ(again.frontier_id(), a.frontier_id());
  EXPECT_EQ(server_->exploration_service().HeldGoals().size(), 2u);
}

TEST_F(ExplorationServiceTest, AGoalNotReachedIsReplacedByAnother) {
  NextGoalResponse first, second;
  ASSERT_TRUE(Ask("tok-alpha", Request("alpha"), &first).ok());
  ExpectRouteToGoal(first);
  NextGoalRequest request = Request("alpha");
  request.set_goal_not_reached(true);
  ASSERT_TRUE(Ask("tok-alpha", request, &second).ok());
  ExpectRouteToGoal(second);
  EXPECT_FALSE(second.kept());
  EXPECT_GT(std::hypot(second.goal().x_m() - first.goal().x_m(),
                       second.goal().y_m() - first.goal().y_m()),
            1.0);
}

TEST_F(ExplorationServiceTest, AuthAndStatusCodes) {
  NextGoalResponse r;
  grpc::Status s = Ask("tok-beta", Request("alpha"), &r);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::PERMISSION_DENIED);
  EXPECT_THAT(s.error_message(), HasSubstr("own robot"));
  EXPECT_EQ(Ask("tok-wrong", Request("alpha"), &r).error_code(),
            grpc::StatusCode::UNAUTHENTICATED);
  s = Ask("tok-operator", Request("nobody"), &r);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::NOT_FOUND);
  EXPECT_THAT(s.error_message(), HasSubstr("nobody"));
  s = Ask("tok-operator", Request(""), &r);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("robot"));
  // A registered robot without a submap: its component has no map yet.
  {
    auto ctx = Context("tok-gamma");
    adit::v1::RegisterRobotRequest reg;
    reg.set_robot("gamma");
    adit::v1::RegisterRobotResponse registered;
    ASSERT_TRUE(robots_->RegisterRobot(ctx.get(), reg, &registered).ok());
  }
  s = Ask("tok-gamma", Request("gamma"), &r);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_THAT(s.error_message(), HasSubstr("no map yet"));
  EXPECT_THAT(s.error_message(), HasSubstr("gamma"));
  // An operator may ask for any robot; a non-finite start is refused naming the field.
  EXPECT_TRUE(Ask("tok-operator", Request("beta"), &r).ok());
  NextGoalRequest bad = Request("beta");
  bad.mutable_start()->set_x_m(std::nan(""));
  s = Ask("tok-operator", bad, &r);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("start"));
}

}  // namespace
}  // namespace adit::server
