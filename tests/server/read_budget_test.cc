// The read budget (docs/operations.md "Read budget") on a real MapServer (127.0.0.1 port 0):
// GetTrajectories and /api/watch wait for room, then are refused naming the budget; the
// planner cache keeps the most recently used planners within its byte cap and holds their bytes
// in the budget; a plan whose map can never fit is refused before anything is allocated.
#include "server/map_service.h"

#include <chrono>
#include <string>
#include <thread>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "server/map_server.h"
#include "tests/server/test_util.h"

// After Eigen (through the server's headers): glibc's resolv.h, which httplib includes, defines
// a macro `_res` that Eigen uses as a name.
#include <httplib.h>

namespace adit::server {
namespace {

using ::testing::HasSubstr;
using testing::Context;
using testing::MakeSubmap;
using testing::TempDir;
using testing::Upload;
using Clock = std::chrono::steady_clock;

class ReadBudgetTest : public ::testing::Test {
 protected:
  // No tokens (loopback clients), no loop closures: every robot stays its own component.
  void Start(const std::function<void(ServerOptions&)>& change = {}) {
    ServerOptions options;
    options.data_dir = dir_.file("data");
    options.listen_address = "127.0.0.1:0";
    options.http_listen = "127.0.0.1:0";
    options.announce = false;
    options.map_builder.search_loop_closures = false;
    options.map_query.read_budget_wait_s = 0.2;
    if (change) change(options);
    auto server = MapServer::Start(options);
    ASSERT_TRUE(server.ok()) << server.status();
    server_ = std::move(*server);
    channel_ = testing::InsecureChannel(server_->address());
    robots_ = adit::v1::RobotService::NewStub(channel_);
    maps_ = adit::v1::MapService::NewStub(channel_);
  }
  void Feed(const std::string& robot, int n) {
    std::vector<adit::v1::Submap> submaps;
    for (int k = 0; k < n; ++k) submaps.push_back(MakeSubmap(robot, k));
    ASSERT_EQ(Upload(*robots_, "", submaps).acks.size(), size_t(n));
    server_->WaitUntilIdle();
  }
  MemoryBudget& budget() { return server_->map_service().read_budget(); }
  // The budget's use once the calls have ended on the server too (a call's lease may be returned
  // just after its client has the answer), waiting up to 5 s for it to reach `bytes`.
  int64_t InUseWhenSettled(int64_t bytes = 0) {
    const auto end = Clock::now() + std::chrono::seconds(5);
    while (budget().in_use() != bytes && Clock::now() < end) {
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
    return budget().in_use();
  }
  // Holds all of the budget but `left` bytes (as running calls would).
  MemoryBudget::Lease HoldAllBut(int64_t left) {
    absl::StatusOr<MemoryBudget::Lease> lease =
        budget().Acquire(budget().capacity() - budget().in_use() - left, "the test", 0);
    EXPECT_TRUE(lease.ok()) << lease.status();
    return lease.ok() ? *std::move(lease) : MemoryBudget::Lease();
  }
  adit::v1::PlanRouteResponse Plan(const std::string& robot, grpc::Status* status = nullptr) {
    adit::v1::PlanRouteResponse response;
    auto ctx = Context("");
    const grpc::Status s = maps_->PlanRoute(ctx.get(), testing::AlongTheBand(robot), &response);
    if (status != nullptr) {
      *status = s;
    } else {
      EXPECT_TRUE(s.ok()) << s.error_message();
    }
    return response;
  }

  TempDir dir_;
  std::unique_ptr<MapServer> server_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<adit::v1::RobotService::Stub> robots_;
  std::unique_ptr<adit::v1::MapService::Stub> maps_;
};

TEST_F(ReadBudgetTest, GetTrajectoriesBeyondTheBudgetIsRefusedAfterTheWait) {
  Start();
  Feed("alpha", 3);
  adit::v1::GetTrajectoriesRequest request;
  adit::v1::GetTrajectoriesResponse response;
  {
    auto ctx = Context("");
    ASSERT_TRUE(maps_->GetTrajectories(ctx.get(), request, &response).ok());
    EXPECT_EQ(response.trajectories(0).poses_size(), 15);
    EXPECT_EQ(InUseWhenSettled(), 0);  // returned when the call ends
    EXPECT_EQ(server_->map_service().call_leases().held(), 0);
  }
  // Other calls hold the budget: this one waits read_budget_wait_s, then is refused.
  MemoryBudget::Lease held = HoldAllBut(100);
  auto ctx = Context("");
  const auto t0 = Clock::now();
  const grpc::Status s = maps_->GetTrajectories(ctx.get(), request, &response);
  const double waited = std::chrono::duration<double>(Clock::now() - t0).count();
  EXPECT_EQ(s.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_THAT(s.error_message(), HasSubstr("GetTrajectories of 18 poses"));
  EXPECT_THAT(s.error_message(), HasSubstr("read budget (--read-budget-mb)"));
  EXPECT_GE(waited, 0.2);
  EXPECT_LT(waited, 5.0);
  held.Release();
  auto again = Context("");
  EXPECT_TRUE(maps_->GetTrajectories(again.get(), request, &response).ok());
}

TEST_F(ReadBudgetTest, WatchBeyondTheBudgetIs503NamingIt) {
  Start();
  Feed("alpha", 3);
  httplib::Client client("127.0.0.1", server_->web()->port());
  client.set_read_timeout(30);
  httplib::Result ok = client.Get("/api/watch?since=0&robot=alpha&tail=100000");
  ASSERT_TRUE(ok);
  EXPECT_EQ(ok->status, 200);
  EXPECT_THAT(ok->body, HasSubstr("\"trajectory_tail\""));
  EXPECT_EQ(InUseWhenSettled(), 0);
  MemoryBudget::Lease held = HoldAllBut(100);
  httplib::Result refused = client.Get("/api/watch?since=0&robot=alpha&tail=100000");
  ASSERT_TRUE(refused);
  EXPECT_EQ(refused->status, 503);
  EXPECT_THAT(refused->body, HasSubstr("/api/watch's update"));
  EXPECT_THAT(refused->body, HasSubstr("read budget (--read-budget-mb)"));
}

// Six components planned on in turn with a cache of 2 MiB: it never holds more than that, keeps
// the most recently used planner (a replan builds no C-space tile) and drops the oldest; the
// budget holds exactly the cache's bytes between calls.
TEST_F(ReadBudgetTest, PlannerCacheEvictsTheLeastRecentlyUsedWithinItsCap) {
  Start([](ServerOptions& o) { o.map_query.planner_cache_mb = 2; });
  const std::vector<std::string> robots = {"r0", "r1", "r2", "r3", "r4", "r5"};
  for (const std::string& r : robots) Feed(r, 3);
  MapServiceImpl& maps = server_->map_service();
  for (const std::string& r : robots) {
    const adit::v1::PlanRouteResponse response = Plan(r);
    EXPECT_TRUE(response.found()) << r << ": " << response.reason();
    EXPECT_GT(maps.planners_cached(), 0);
    EXPECT_LE(maps.planner_cache_bytes(), int64_t{2} << 20);
    EXPECT_EQ(budget().in_use(), maps.planner_cache_bytes());
  }
  EXPECT_LT(maps.planners_cached(), int(robots.size()));
  const adit::v1::PlanRouteResponse last = Plan("r5");  // the most recent: still cached
  EXPECT_EQ(last.cspace_tiles_built(), 0);
  EXPECT_EQ(last.map_update_s(), 0.0);
  const adit::v1::PlanRouteResponse first = Plan("r0");  // the oldest: evicted, built again
  EXPECT_GT(first.cspace_tiles_built(), 0);
  EXPECT_LE(maps.planner_cache_bytes(), int64_t{2} << 20);
}

TEST_F(ReadBudgetTest, APlanWhoseMapCanNeverFitIsRefusedAtOnce) {
  Start([](ServerOptions& o) {
    o.map_query.read_budget_mb = 1;
    o.map_query.planner_cache_mb = 1;
    o.map_query.plan_tiles_mb = 1;
    o.map_query.read_budget_wait_s = 60;  // a wait would show
  });
  // 80 submaps 2 m apart: a map of 160 m x 1.5 m, 3220 x 30 cells at 0.05 m: ~2 MiB to draw;
  // refused naming the budget, without waiting, and nothing is kept.
  Feed("alpha", 80);
  grpc::Status status;
  const auto t0 = Clock::now();
  Plan("alpha", &status);
  EXPECT_LT(std::chrono::duration<double>(Clock::now() - t0).count(), 5.0);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_THAT(status.error_message(), HasSubstr("PlanRoute's map of"));
  EXPECT_THAT(status.error_message(), HasSubstr("more than the whole read budget"));
  EXPECT_EQ(budget().in_use(), 0);
}

// The planner's time budget (--plan-time-budget-s): a search that runs out of it answers at
// once, not found, with the reason naming it.
TEST_F(ReadBudgetTest, APlanOutOfTimeAnswersWithTheReason) {
  Start([](ServerOptions& o) { o.map_query.planner.max_plan_s = 1e-6; });
  Feed("alpha", 3);
  const auto t0 = Clock::now();
  const adit::v1::PlanRouteResponse response = Plan("alpha");
  EXPECT_LT(std::chrono::duration<double>(Clock::now() - t0).count(), 2.0);
  EXPECT_FALSE(response.found());
  EXPECT_THAT(response.reason(), HasSubstr("out of time"));
  EXPECT_THAT(response.reason(), HasSubstr("max_plan_s"));
}

}  // namespace
}  // namespace adit::server
