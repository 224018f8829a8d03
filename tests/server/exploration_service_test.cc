// ExplorationService.NextGoal on the real server (127.0.0.1 port 0): two robots upload a few
// submaps each and ask for goals; a frontier goal with its C-space route, the goal kept when
// asked again, another goal after goal_not_reached, and the auth and status rules. Then the
// decision on hand-built snapshots (two robots apart, then joined into one component).
#include <cmath>
#include <fstream>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "adit/v1/exploration_service.grpc.pb.h"
#include "backend/types/map_snapshot.h"
#include "server/exploration_service.h"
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
    StartServer();
    if (HasFatalFailure()) return;
    // Each robot: three submaps 2 m apart, a free band y in [-0.75, 0.25] below a wall,
    // x in [-1, 5]; unknown beyond, so its ends and its lower edge are frontiers, except under
    // the middle submap, whose lowest row is a wall: two frontiers, west and east.
    for (const char* robot : {"alpha", "beta"}) {
      const std::string token = std::string("tok-") + robot;
      adit::v1::Submap middle = MakeSubmap(robot, 1);
      for (int ix = 0; ix < 20; ++ix) (*middle.mutable_grid()->mutable_cells())[size_t(ix)] = char(250);
      auto up = Upload(*robots_, token, {MakeSubmap(robot, 0), middle, MakeSubmap(robot, 2)});
      ASSERT_EQ(up.acks.size(), 3u);
    }
    server_->WaitUntilIdle();
  }

  void StartServer() {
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
  // The frontier's cell borders unknown space (lethal to the footprint): the route ends where
  // the footprint fits, within the planner's grown goal region (0.2 -> 0.4 -> 0.8 m).
  EXPECT_LE(std::hypot(end.x_m() - r.goal().x_m(), end.y_m() - r.goal().y_m()), 0.8 + 1e-9);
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
  // Giving that one up too leaves none this robot may take.
  NextGoalResponse third;
  ASSERT_TRUE(Ask("tok-alpha", request, &third).ok());
  EXPECT_EQ(third.reason(), NextGoalResponse::UNREACHABLE) << third.detail();
  EXPECT_EQ(third.route_size(), 0);
  EXPECT_EQ(server_->exploration_service().HeldGoals().count(0), 0u);
}

TEST_F(ExplorationServiceTest, AfterARestartTheRobotsGetGoalsAgain) {
  NextGoalResponse before, after;
  ASSERT_TRUE(Ask("tok-alpha", Request("alpha"), &before).ok());
  ExpectRouteToGoal(before);
  // The assignments are not stored: the restarted server gives goals anew as robots ask.
  server_.reset();
  StartServer();
  ASSERT_FALSE(HasFatalFailure());
  server_->WaitUntilIdle();
  EXPECT_TRUE(server_->exploration_service().HeldGoals().empty());
  ASSERT_TRUE(Ask("tok-alpha", Request("alpha"), &after).ok());
  ExpectRouteToGoal(after);
  EXPECT_FALSE(after.kept());
  EXPECT_EQ(after.frontier_id(), before.frontier_id());  // the same map, the same best frontier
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

// A 20 x 10 m room (0.1 m cells) with openings into unknown space at its west and east ends.
std::shared_ptr<core::Submap> RoomSubmap(int32_t robot) {
  auto submap = std::make_shared<core::Submap>();
  submap->id = core::SubmapId{robot, 0};
  submap->grid_geometry.resolution_m = 0.1;
  submap->grid_geometry.width = 200;
  submap->grid_geometry.height = 100;
  std::vector<uint8_t> cells(200 * 100);
  for (int iy = 0; iy < 100; ++iy) {
    for (int ix = 0; ix < 200; ++ix) {
      const bool wall = ix == 0 || ix == 199 || iy == 0 || iy == 99;
      const bool opening = (ix == 0 || ix == 199) && iy > 40 && iy < 60;
      cells[size_t(iy) * 200 + ix] = wall && !opening ? 250 : 20;
    }
  }
  submap->grid_cells = core::GridCells(std::move(cells));
  submap->scan_poses.push_back({0.0, core::Pose2(10, 5, 0)});
  return submap;
}

TEST(ExplorationDecision, AfterAJoinTheJoinedRobotsGoalIsWithdrawnAndGivenAnew) {
  auto apart = std::make_shared<backend::MapSnapshot>();
  apart->version = 1;
  for (int32_t robot : {0, 1}) {
    auto submap = RoomSubmap(robot);
    apart->submaps[submap->id] = submap;
    apart->submap_poses[submap->id] = core::Pose2();
    apart->robot_component[robot] = robot;
  }
  std::shared_ptr<const backend::MapSnapshot> current = apart;
  ExplorationSources sources;
  sources.find_robot = [](const std::string& name) -> std::optional<int32_t> {
    if (name == "r0") return 0;
    if (name == "r1") return 1;
    return std::nullopt;
  };
  sources.snapshot = [&current] { return current; };
  // A straight route (the decision's logic, not the planner, is under test here).
  sources.route = [](const adit::v1::PlanRouteRequest& request, std::function<bool()>) {
    adit::v1::PlanRouteResponse route;
    route.set_found(true);
    *route.add_path() = request.start();
    adit::v1::Pose2* end = route.add_path();
    end->set_x_m(request.goal_x_m());
    end->set_y_m(request.goal_y_m());
    route.set_length_m(std::hypot(request.goal_x_m() - request.start().x_m(),
                                  request.goal_y_m() - request.start().y_m()));
    route.set_cost(route.length_m());
    return absl::StatusOr<adit::v1::PlanRouteResponse>(route);
  };
  double now = 0;
  ExplorationServiceImpl service(sources, nullptr, {}, nullptr, [&now] { return now; });
  auto ask = [&](const std::string& robot, double x) {
    NextGoalRequest request;
    request.set_robot(robot);
    request.mutable_start()->set_x_m(x);
    request.mutable_start()->set_y_m(5.0);
    absl::StatusOr<NextGoalResponse> r = service.Decide(request);
    EXPECT_TRUE(r.ok()) << r.status();
    return r.ok() ? *r : NextGoalResponse{};
  };
  // Apart, both robots near the west end take the west opening of their own map.
  const NextGoalResponse a = ask("r0", 4.0), b = ask("r1", 4.0);
  ASSERT_EQ(a.reason(), NextGoalResponse::FRONTIER) << a.detail();
  ASSERT_EQ(b.reason(), NextGoalResponse::FRONTIER) << b.detail();
  EXPECT_LT(a.goal().x_m(), 1.0);
  EXPECT_LT(b.goal().x_m(), 1.0);
  EXPECT_EQ(a.frontiers(), 2);
  // Joined (robot 1's frame is now robot 0's; the same room): robot 1's goal is withdrawn and
  // it gets the east opening, robot 0 keeps the west one.
  auto joined = std::make_shared<backend::MapSnapshot>(*apart);
  joined->version = 2;
  joined->robot_component[1] = 0;
  current = joined;
  now = 1;
  const NextGoalResponse b2 = ask("r1", 4.0);
  ASSERT_EQ(b2.reason(), NextGoalResponse::FRONTIER) << b2.detail();
  EXPECT_TRUE(b2.withdrawn()) << b2.detail();
  EXPECT_THAT(b2.detail(), HasSubstr("component changed from 1 to 0"));
  EXPECT_GT(b2.goal().x_m(), 19.0);
  EXPECT_EQ(b2.component(), 0);
  const NextGoalResponse a2 = ask("r0", 4.5);
  EXPECT_TRUE(a2.kept()) << a2.detail();
  EXPECT_LT(a2.goal().x_m(), 1.0);
  // A third request by robot 1 after the lease of robot 0 ran out: the west opening is free.
  now = 1 + 61;
  NextGoalRequest give_up;
  give_up.set_robot("r1");
  give_up.mutable_start()->set_x_m(4.0);
  give_up.mutable_start()->set_y_m(5.0);
  give_up.set_goal_not_reached(true);
  absl::StatusOr<NextGoalResponse> b3 = service.Decide(give_up);
  ASSERT_TRUE(b3.ok()) << b3.status();
  EXPECT_LT(b3->goal().x_m(), 1.0) << b3->detail();
  EXPECT_EQ(service.HeldGoals().count(0), 0u);
}

}  // namespace
}  // namespace adit::server
