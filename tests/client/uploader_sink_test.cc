// The gRPC sink against the real in-process MapServer on 127.0.0.1 port 0: Add + Flush put
// every submap into the server; the server's refusal of a submap out of order comes back from
// Flush; Add on a closed uploader fails; two robots (the two halves of
// data/test/intel_1000.clf.gz, as "a" and "b") streamed concurrently through two sinks into one
// server both arrive whole.
#include "client/uploader_sink.h"

#include <map>
#include <memory>
#include <span>
#include <string>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "client/map_client.h"
#include "client/submap_uploader.h"
#include "core/carmen_reader.h"
#include "frontend/local_slam_driver.h"
#include "proto/convert.h"
#include "server/map_server.h"
#include "tests/server/test_util.h"
#include "testing/source_dir.h"

namespace adit::client {
namespace {

using ::testing::HasSubstr;

// The server tests' synthetic submap (tests/server/test_util.h) as the robot has it.
std::shared_ptr<const core::Submap> TestSubmap(int64_t index) {
  auto submap = proto_convert::FromProto(server::testing::MakeSubmap("any", index), {});
  EXPECT_TRUE(submap.ok()) << submap.status();
  return std::make_shared<const core::Submap>(std::move(*submap));
}

class UploaderSinkTest : public ::testing::Test {
 protected:
  void SetUp() override {
    server::ServerOptions options;
    options.data_dir = dir_.path();
    options.listen_address = "127.0.0.1:0";
    options.announce = false;
    auto server = server::MapServer::Start(options);
    ASSERT_TRUE(server.ok()) << server.status();
    server_ = std::move(*server);
    ClientOptions client_options;
    client_options.server = server_->address();
    auto client = MapClient::Connect(client_options);
    ASSERT_TRUE(client.ok()) << client.status();
    client_ = std::move(*client);
  }

  std::unique_ptr<UploaderSink> OpenSink(const std::string& robot) {
    UploaderOptions options;
    options.initial_backoff_s = 0.01;
    options.max_backoff_s = 0.1;
    options.patience_s = 20;
    auto sink = UploaderSink::Open(*client_, robot, options, /*flush_timeout_s=*/60);
    EXPECT_TRUE(sink.ok()) << sink.status();
    return sink.ok() ? std::move(*sink) : nullptr;
  }

  std::map<std::string, int64_t> SubmapsPerRobot() const {
    std::map<std::string, int64_t> out;
    auto robots = client_->ListRobots();
    EXPECT_TRUE(robots.ok()) << robots.status();
    if (robots.ok()) {
      for (const RobotInfo& r : *robots) out[r.robot] = r.submaps;
    }
    return out;
  }

  server::testing::TempDir dir_;
  std::unique_ptr<server::MapServer> server_;
  std::unique_ptr<MapClient> client_;
};

TEST_F(UploaderSinkTest, AddAndFlushPutEverySubmapIntoTheServer) {
  auto sink = OpenSink("sink-bot");
  ASSERT_NE(sink, nullptr);
  EXPECT_EQ(sink->robot(), "sink-bot");
  for (int64_t k = 0; k < 6; ++k) ASSERT_TRUE(sink->Add(TestSubmap(k)).ok());
  const absl::Status flushed = sink->Flush();
  ASSERT_TRUE(flushed.ok()) << flushed;
  EXPECT_EQ(sink->uploader().stats().acked, 6);
  EXPECT_EQ(SubmapsPerRobot(), (std::map<std::string, int64_t>{{"sink-bot", 6}}));
}

TEST_F(UploaderSinkTest, TheServersRefusalOfASubmapOutOfOrderComesBackFromFlush) {
  auto sink = OpenSink("gap-bot");
  ASSERT_NE(sink, nullptr);
  ASSERT_TRUE(sink->Add(TestSubmap(1)).ok());  // queued; the server expects 0
  const absl::Status flushed = sink->Flush();
  EXPECT_EQ(flushed.code(), absl::StatusCode::kFailedPrecondition) << flushed;
  EXPECT_THAT(std::string(flushed.message()), HasSubstr("expected 0"));
}

TEST_F(UploaderSinkTest, AddOnAClosedUploaderFails) {
  auto sink = OpenSink("closed-bot");
  ASSERT_NE(sink, nullptr);
  sink->uploader().Close();
  EXPECT_EQ(sink->Add(TestSubmap(0)).code(), absl::StatusCode::kFailedPrecondition);
}

// Two robots on two threads, one LocalSlam and one sink each, into one server. Whether their
// maps merge is the server's business (not asserted here): every submap and every scan pose of
// both must be there.
TEST_F(UploaderSinkTest, TwoRobotsStreamedConcurrentlyIntoOneServerBothArriveWhole) {
  auto log = core::ReadCarmenLog(std::string(ADIT_SOURCE_DIR) + "/data/test/intel_1000.clf.gz");
  ASSERT_TRUE(log.ok()) << log.status();
  const std::span<const core::LaserScan> scans(log->scans);
  const size_t half = scans.size() / 2;
  auto sink_a = OpenSink("a");
  auto sink_b = OpenSink("b");
  ASSERT_TRUE(sink_a && sink_b);
  const auto runs = frontend::RunRobotsConcurrently(
      {{scans.first(half), sink_a.get(), 0}, {scans.subspan(half), sink_b.get(), 1}},
      frontend::FrontendOptions{});
  ASSERT_EQ(runs.size(), 2u);
  ASSERT_TRUE(runs[0].ok()) << runs[0].status();
  ASSERT_TRUE(runs[1].ok()) << runs[1].status();
  EXPECT_GT(runs[0]->submaps, 1);
  EXPECT_GT(runs[1]->submaps, 1);
  // Flushed: every submap is acknowledged, i.e. stored.
  EXPECT_EQ(sink_a->uploader().stats().acked, runs[0]->submaps);
  EXPECT_EQ(sink_b->uploader().stats().acked, runs[1]->submaps);
  EXPECT_EQ(SubmapsPerRobot(), (std::map<std::string, int64_t>{{"a", runs[0]->submaps},
                                                                {"b", runs[1]->submaps}}));
  // And all of them reach the graph, with a pose for every scan the front-end used.
  server_->WaitUntilIdle();
  EXPECT_EQ(int64_t(server_->snapshot()->submaps.size()), runs[0]->submaps + runs[1]->submaps);
  auto trajectories = client_->GetTrajectories({"a", "b"});
  ASSERT_TRUE(trajectories.ok()) << trajectories.status();
  std::map<std::string, size_t> poses;
  for (const RobotTrajectory& t : trajectories->trajectories) poses[t.robot] = t.scan_poses.size();
  EXPECT_EQ(poses["a"], runs[0]->local_trajectory.size());
  EXPECT_EQ(poses["b"], runs[1]->local_trajectory.size());
}

}  // namespace
}  // namespace adit::client
