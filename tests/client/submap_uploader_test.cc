// SubmapUploader against an in-process fake RobotService with injected faults: every submap is
// acknowledged; dropped links are survived with resends and no loss or duplicate; refusals are
// reported and not resent; an absent server exhausts the patience. Waits use Flush deadlines and
// condition variables, never sleeps.
#include "client/submap_uploader.h"

#include <chrono>
#include <mutex>
#include <set>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "tests/client/fake_services.h"

namespace adit::client {
namespace {

using ::adit::client::testing::Action;
using ::adit::client::testing::FakeRobotService;
using ::adit::client::testing::FakeServer;
using ::adit::client::testing::FakeStore;
using ::testing::HasSubstr;

constexpr char kRobot[] = "scout-1";

core::Submap MakeSubmap(int64_t index) {
  core::Submap s;
  s.id.index = index;
  s.first_scan_time_s = 100.0 + index;
  s.last_scan_time_s = 100.5 + index;
  s.grid_geometry.resolution_m = 0.05;
  s.grid_geometry.origin_m = {-0.1 * double(index), 0.2};
  s.grid_geometry.width = 4;
  s.grid_geometry.height = 3;
  std::vector<uint8_t> cells(12, 0);
  for (int i = 0; i < 12; ++i) cells[i] = uint8_t((i * 17 + index) % 256);
  s.grid_cells = core::GridCells(cells);
  s.points = {{1.0f, 2.0f}, {float(index), -1.0f}};
  s.scan_poses = {{100.0 + index, core::Pose2(0, 0, 0)}, {100.5 + index, core::Pose2(0.5, 0, 0.1)}};
  s.previous_from_this = core::Pose2(1.0, 0.1 * double(index), 0.05);
  s.covariance = Eigen::Matrix3d::Identity() * 0.01;
  return s;
}

ClientOptions TestClientOptions(const std::string& address) {
  ClientOptions options;
  options.server = address;
  options.token = ::adit::client::testing::kToken;
  options.rpc_timeout_s = 5;
  options.min_reconnect_backoff_s = 0.01;
  options.max_reconnect_backoff_s = 0.05;
  return options;
}

UploaderOptions FastUploaderOptions() {
  UploaderOptions options;
  options.initial_backoff_s = 0.005;
  options.max_backoff_s = 0.05;
  options.patience_s = 10;
  return options;
}

std::unique_ptr<SubmapUploader> OpenOrDie(const std::string& address,
                                          const UploaderOptions& options) {
  auto client = MapClient::Connect(TestClientOptions(address));
  EXPECT_TRUE(client.ok()) << client.status();
  auto uploader = (*client)->OpenUploader(kRobot, options);
  EXPECT_TRUE(uploader.ok()) << uploader.status();
  return uploader.ok() ? std::move(*uploader) : nullptr;
}

// Every index 0..n-1 stored exactly once, each with the content that was sent.
void ExpectStoredExactlyOnce(FakeStore& store, int64_t n, const std::set<int64_t>& except = {}) {
  std::lock_guard<std::mutex> lock(store.mu);
  EXPECT_EQ(int64_t(store.stored.size()), n - int64_t(except.size()));
  for (int64_t i = 0; i < n; ++i) {
    if (except.count(i)) {
      EXPECT_EQ(store.stored.count(i), 0u) << "index " << i;
      continue;
    }
    ASSERT_EQ(store.stored.count(i), 1u) << "index " << i << " missing";
    EXPECT_EQ(store.stores[i], 1) << "index " << i << " stored twice";
    const v1::Submap& s = store.stored[i];
    EXPECT_EQ(s.robot(), kRobot);
    EXPECT_EQ(s.index(), i);
    EXPECT_DOUBLE_EQ(s.first_scan_time_s(), 100.0 + double(i));
    EXPECT_EQ(s.grid().geometry().width(), 4);
    EXPECT_EQ(s.grid().cells().size(), 12u);
    EXPECT_EQ(uint8_t(s.grid().cells()[5]), uint8_t((5 * 17 + i) % 256));
    EXPECT_EQ(s.scan_poses_size(), 2);
  }
}

TEST(SubmapUploaderTest, EverySubmapIsAcknowledgedAndFlushSucceeds) {
  FakeStore store;
  FakeRobotService service(&store, nullptr);
  FakeServer server({&service});
  ASSERT_TRUE(server.ok());
  auto uploader = OpenOrDie(server.address(), FastUploaderOptions());
  ASSERT_NE(uploader, nullptr);
  EXPECT_EQ(uploader->registration().robot_id, 7);
  EXPECT_EQ(uploader->registration().next_submap_index, 0);
  constexpr int kCount = 30;
  for (int i = 0; i < kCount; ++i) ASSERT_TRUE(uploader->Send(MakeSubmap(i)).ok());
  ASSERT_TRUE(uploader->Flush(10).ok());
  const UploaderStats stats = uploader->stats();
  EXPECT_EQ(stats.queued, kCount);
  EXPECT_EQ(stats.sent, kCount);
  EXPECT_EQ(stats.acked, kCount);
  EXPECT_EQ(stats.resent, 0);
  EXPECT_EQ(stats.reconnects, 0);
  EXPECT_EQ(stats.duplicates, 0);
  EXPECT_EQ(stats.pending, 0);
  EXPECT_GT(stats.last_ack_latency_s, 0);
  EXPECT_TRUE(uploader->Pending().empty());
  ExpectStoredExactlyOnce(store, kCount);
  std::lock_guard<std::mutex> lock(store.mu);
  EXPECT_EQ(store.streams.size(), 1u);  // one stream for everything
}

TEST(SubmapUploaderTest, DroppedLinksAreSurvivedWithResendsAndNoLossOrDuplicates) {
  FakeStore store;
  // Stream 0: stores 0..5 but the link drops before index 5 is acknowledged.
  // Stream 1: the link drops on index 12 before it is stored. Later streams are healthy.
  FakeRobotService service(&store, [](int stream, int64_t index) {
    if (stream == 0 && index == 5) return Action::kStoreThenDrop;
    if (stream == 1 && index == 12) return Action::kDrop;
    return Action::kStoreAndAck;
  });
  FakeServer server({&service});
  ASSERT_TRUE(server.ok());
  auto uploader = OpenOrDie(server.address(), FastUploaderOptions());
  ASSERT_NE(uploader, nullptr);
  constexpr int kCount = 30;
  for (int i = 0; i < kCount; ++i) ASSERT_TRUE(uploader->Send(MakeSubmap(i)).ok());
  const absl::Status flushed = uploader->Flush(10);
  ASSERT_TRUE(flushed.ok()) << flushed;
  const UploaderStats stats = uploader->stats();
  EXPECT_EQ(stats.acked, kCount);
  EXPECT_EQ(stats.pending, 0);
  EXPECT_EQ(stats.reconnects, 2);
  EXPECT_GE(stats.resent, 2);           // at least 5 and 12 went again
  EXPECT_GE(stats.duplicates, 1);       // 5 was stored before: acknowledged as a duplicate
  ExpectStoredExactlyOnce(store, kCount);
  std::lock_guard<std::mutex> lock(store.mu);
  EXPECT_EQ(store.received[5], 2);      // stored, ack lost, resent, recognised
  EXPECT_EQ(store.received[12], 2);
  EXPECT_EQ(store.received[0], 1);      // acknowledged ones are never resent
  ASSERT_EQ(store.streams.size(), 3u);
  // Each new stream resends in index order, starting with the oldest unacknowledged submap.
  for (size_t s = 1; s < store.streams.size(); ++s) {
    EXPECT_TRUE(std::is_sorted(store.streams[s].begin(), store.streams[s].end())) << "stream " << s;
  }
  EXPECT_EQ(store.streams[1].front(), 5);
  EXPECT_EQ(store.streams[2].front(), 12);
  EXPECT_EQ(store.registrations, 3);    // Open + one per reconnection
}

TEST(SubmapUploaderTest, RefusalIsReportedOnceAndNeverResent) {
  FakeStore store;
  FakeRobotService service(&store, [](int stream, int64_t index) {
    if (index == 3) return Action::kRefuse;
    if (stream == 0 && index == 8) return Action::kDrop;  // force a reconnection after the refusal
    return Action::kStoreAndAck;
  });
  FakeServer server({&service});
  ASSERT_TRUE(server.ok());
  std::mutex mu;
  std::vector<std::pair<int64_t, absl::Status>> reported;
  UploaderOptions options = FastUploaderOptions();
  options.on_refused = [&](int64_t index, const absl::Status& status) {
    std::lock_guard<std::mutex> lock(mu);
    reported.emplace_back(index, status);
  };
  auto uploader = OpenOrDie(server.address(), options);
  ASSERT_NE(uploader, nullptr);
  constexpr int kCount = 12;
  for (int i = 0; i < kCount; ++i) ASSERT_TRUE(uploader->Send(MakeSubmap(i)).ok());
  const absl::Status flushed = uploader->Flush(10);
  EXPECT_EQ(flushed.code(), absl::StatusCode::kInvalidArgument) << flushed;
  EXPECT_THAT(std::string(flushed.message()), HasSubstr("submap 3"));
  EXPECT_THAT(std::string(flushed.message()), HasSubstr("submap.covariance"));
  {
    std::lock_guard<std::mutex> lock(mu);
    ASSERT_EQ(reported.size(), 1u);
    EXPECT_EQ(reported[0].first, 3);
    EXPECT_EQ(reported[0].second.code(), absl::StatusCode::kInvalidArgument);
  }
  ASSERT_EQ(uploader->Refusals().size(), 1u);
  const UploaderStats stats = uploader->stats();
  EXPECT_EQ(stats.refused, 1);
  EXPECT_EQ(stats.acked, kCount - 1);
  EXPECT_EQ(stats.pending, 0);
  EXPECT_EQ(stats.reconnects, 1);
  ExpectStoredExactlyOnce(store, kCount, /*except=*/{3});
  std::lock_guard<std::mutex> lock(store.mu);
  EXPECT_EQ(store.received[3], 1);  // not resent after the reconnection
}

TEST(SubmapUploaderTest, TransientRefusalAndItsOutOfOrderConsequencesAreResentNotDropped) {
  FakeStore store;
  // Stream 0: the server cannot store 4 now; it then refuses 5, 6, ... as out of order.
  FakeRobotService service(&store, [](int stream, int64_t index) {
    if (stream == 0 && index == 4) return Action::kTransient;
    if (stream == 0 && index > 4) return Action::kOutOfOrder;
    return Action::kStoreAndAck;
  });
  FakeServer server({&service});
  ASSERT_TRUE(server.ok());
  auto uploader = OpenOrDie(server.address(), FastUploaderOptions());
  ASSERT_NE(uploader, nullptr);
  constexpr int kCount = 10;
  for (int i = 0; i < kCount; ++i) ASSERT_TRUE(uploader->Send(MakeSubmap(i)).ok());
  const absl::Status flushed = uploader->Flush(10);
  ASSERT_TRUE(flushed.ok()) << flushed;
  const UploaderStats stats = uploader->stats();
  EXPECT_EQ(stats.refused, 0);
  EXPECT_EQ(stats.acked, kCount);
  EXPECT_EQ(stats.reconnects, 1);
  EXPECT_TRUE(uploader->Refusals().empty());
  ExpectStoredExactlyOnce(store, kCount);
  std::lock_guard<std::mutex> lock(store.mu);
  ASSERT_EQ(store.streams.size(), 2u);
  EXPECT_EQ(store.streams[1].front(), 4);
}

TEST(SubmapUploaderTest, AbsentServerExhaustsPatienceAndFlushFailsUnavailable) {
  FakeStore store;
  FakeRobotService service(&store, nullptr);
  FakeServer server({&service});
  ASSERT_TRUE(server.ok());
  UploaderOptions options = FastUploaderOptions();
  options.patience_s = 0.2;
  auto uploader = OpenOrDie(server.address(), options);
  ASSERT_NE(uploader, nullptr);
  ASSERT_TRUE(uploader->Send(MakeSubmap(0)).ok());
  ASSERT_TRUE(uploader->Flush(10).ok());
  server.Shutdown();  // the server goes away for good
  for (int i = 1; i <= 5; ++i) ASSERT_TRUE(uploader->Send(MakeSubmap(i)).ok());
  const auto start = std::chrono::steady_clock::now();
  const absl::Status flushed = uploader->Flush(30);
  const double waited_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  EXPECT_EQ(flushed.code(), absl::StatusCode::kUnavailable) << flushed;
  EXPECT_THAT(std::string(flushed.message()), HasSubstr("5 submap(s) still pending"));
  EXPECT_LT(waited_s, 10.0);  // gave up after the patience, not at the Flush deadline
  EXPECT_EQ(uploader->Pending(), (std::vector<int64_t>{1, 2, 3, 4, 5}));
  EXPECT_EQ(uploader->Send(MakeSubmap(6)).code(), absl::StatusCode::kUnavailable);
  EXPECT_EQ(uploader->stats().acked, 1);
}

TEST(SubmapUploaderTest, RestartedServerOnTheSamePortEndsWithEverySubmap) {
  FakeStore store;  // survives the restart, like the server's data directory
  auto first_service = std::make_unique<FakeRobotService>(&store, nullptr);
  auto first = std::make_unique<FakeServer>(std::vector<grpc::Service*>{first_service.get()});
  ASSERT_TRUE(first->ok());
  const int port = first->port();
  auto uploader = OpenOrDie(first->address(), FastUploaderOptions());
  ASSERT_NE(uploader, nullptr);
  for (int i = 0; i < 10; ++i) ASSERT_TRUE(uploader->Send(MakeSubmap(i)).ok());
  ASSERT_TRUE(uploader->Flush(10).ok());
  first->Shutdown();
  for (int i = 10; i < 20; ++i) ASSERT_TRUE(uploader->Send(MakeSubmap(i)).ok());
  // Queued while the server is down: nothing can be acknowledged.
  EXPECT_EQ(uploader->Flush(0.05).code(), absl::StatusCode::kDeadlineExceeded);
  FakeRobotService second_service(&store, nullptr);
  FakeServer second({&second_service}, port);
  ASSERT_TRUE(second.ok()) << "could not listen again on port " << port;
  const absl::Status flushed = uploader->Flush(10);
  ASSERT_TRUE(flushed.ok()) << flushed;
  EXPECT_EQ(uploader->stats().acked, 20);
  EXPECT_GE(uploader->stats().reconnects, 1);
  EXPECT_EQ(uploader->stats().server_next_index, 10);  // the restarted server held 0..9
  ExpectStoredExactlyOnce(store, 20);
}

TEST(SubmapUploaderTest, FlushTimesOutNamingPendingCountWhileAcksAreWithheld) {
  FakeStore store;
  FakeRobotService service(&store, [](int, int64_t) { return Action::kHold; });
  FakeServer server({&service});
  ASSERT_TRUE(server.ok());
  auto uploader = OpenOrDie(server.address(), FastUploaderOptions());
  ASSERT_NE(uploader, nullptr);
  for (int i = 0; i < 3; ++i) ASSERT_TRUE(uploader->Send(MakeSubmap(i)).ok());
  const absl::Status flushed = uploader->Flush(0.1);
  EXPECT_EQ(flushed.code(), absl::StatusCode::kDeadlineExceeded) << flushed;
  EXPECT_THAT(std::string(flushed.message()), HasSubstr("3 submap(s) still pending"));
  EXPECT_EQ(uploader->stats().pending, 3);
  uploader->Close();  // cancels the held stream; Close is prompt
  EXPECT_EQ(uploader->Send(MakeSubmap(3)).code(), absl::StatusCode::kFailedPrecondition);
}

TEST(SubmapUploaderTest, SilentServerIsDetectedByAckTimeoutAndTheStreamRestarted) {
  FakeStore store;
  FakeRobotService service(&store, [](int stream, int64_t) {
    return stream == 0 ? Action::kHold : Action::kStoreAndAck;
  });
  FakeServer server({&service});
  ASSERT_TRUE(server.ok());
  UploaderOptions options = FastUploaderOptions();
  options.ack_timeout_s = 0.1;
  auto uploader = OpenOrDie(server.address(), options);
  ASSERT_NE(uploader, nullptr);
  for (int i = 0; i < 4; ++i) ASSERT_TRUE(uploader->Send(MakeSubmap(i)).ok());
  const absl::Status flushed = uploader->Flush(10);
  ASSERT_TRUE(flushed.ok()) << flushed;
  EXPECT_EQ(uploader->stats().reconnects, 1);
  EXPECT_GE(uploader->stats().resent, 1);  // what stream 0 had written went again
  ExpectStoredExactlyOnce(store, 4);
}

TEST(SubmapUploaderTest, WrongTokenFailsOpenWithUnauthenticated) {
  FakeStore store;
  FakeRobotService service(&store, nullptr);
  FakeServer server({&service});
  ASSERT_TRUE(server.ok());
  ClientOptions client_options = TestClientOptions(server.address());
  client_options.token = "not-the-token";
  auto client = MapClient::Connect(client_options);
  ASSERT_TRUE(client.ok());
  auto uploader = (*client)->OpenUploader(kRobot, FastUploaderOptions());
  ASSERT_FALSE(uploader.ok());
  EXPECT_EQ(uploader.status().code(), absl::StatusCode::kUnauthenticated);
  EXPECT_THAT(std::string(uploader.status().message()), HasSubstr("unknown token"));
}

TEST(SubmapUploaderTest, SendRejectsNegativeAndStillPendingIndices) {
  FakeStore store;
  FakeRobotService service(&store, [](int, int64_t) { return Action::kHold; });
  FakeServer server({&service});
  ASSERT_TRUE(server.ok());
  auto uploader = OpenOrDie(server.address(), FastUploaderOptions());
  ASSERT_NE(uploader, nullptr);
  EXPECT_EQ(uploader->Send(MakeSubmap(-1)).code(), absl::StatusCode::kInvalidArgument);
  ASSERT_TRUE(uploader->Send(MakeSubmap(0)).ok());
  EXPECT_EQ(uploader->Send(MakeSubmap(0)).code(), absl::StatusCode::kInvalidArgument);
  UploaderOptions tiny = FastUploaderOptions();
  tiny.max_message_bytes = 16;
  auto small = OpenOrDie(server.address(), tiny);
  ASSERT_NE(small, nullptr);
  EXPECT_EQ(small->Send(MakeSubmap(1)).code(), absl::StatusCode::kResourceExhausted);
}

}  // namespace
}  // namespace adit::client
