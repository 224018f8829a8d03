// WatchMap on the real server (127.0.0.1:0): a first update with every tile, then only what
// changed; the tiles a client assembles are GetMap's cells; robots' status; the component a
// watcher follows; a watcher that resumes from a version; validation and the watcher limit.
// Also the WatchSession's coalescing (a slow watcher gets the union of changes, not a backlog),
// tiles encoded once per version and shared by every session, and GetMap answering from the
// latest view at once while the publisher is behind the graph.
#include <fstream>
#include <future>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "client/map_client.h"
#include "client/map_watch.h"
#include "server/graph_worker.h"
#include "server/live_map.h"
#include "server/map_server.h"
#include "tests/server/test_util.h"

namespace adit::server {
namespace {

using ::testing::HasSubstr;
using testing::Context;
using testing::MakeSubmap;
using testing::TempDir;
using testing::Upload;

std::unique_ptr<MapServer> StartServer(const TempDir& dir, int max_watchers = 32,
                                       double min_redraw_interval_s = 0) {
  ServerOptions o;
  o.map_publisher.min_redraw_interval_s = min_redraw_interval_s;
  o.data_dir = dir.file("data");
  o.listen_address = "127.0.0.1:0";
  o.announce = false;
  o.map_query.max_watchers = max_watchers;
  auto server = MapServer::Start(o);
  EXPECT_TRUE(server.ok()) << server.status();
  return server.ok() ? std::move(*server) : nullptr;
}

std::unique_ptr<client::MapClient> ClientOf(const MapServer& server) {
  client::ClientOptions options;
  options.server = server.address();
  auto c = client::MapClient::Connect(options);
  EXPECT_TRUE(c.ok()) << c.status();
  return c.ok() ? std::move(*c) : nullptr;
}

void UploadAndWait(MapServer& server, const std::vector<adit::v1::Submap>& submaps) {
  auto channel = testing::InsecureChannel(server.address());
  auto stub = adit::v1::RobotService::NewStub(channel);
  const testing::UploadResult r = Upload(*stub, "", submaps);
  ASSERT_TRUE(r.status.ok()) << r.status.error_message();
  for (const auto& ack : r.acks) ASSERT_EQ(ack.code(), 0) << ack.message();
  server.WaitUntilIdle();
}

// GetMap's cells at the tiles' resolution, over the box of its known cells.
core::OccupancyGrid GetMapKnownBox(const client::MapClient& client, const std::string& robot = "") {
  client::MapQuery query;
  query.format = client::MapFormat::kGrid;
  query.robot = robot;
  absl::StatusOr<client::MapResult> map = client.GetMap(query);
  EXPECT_TRUE(map.ok()) << map.status();
  if (!map.ok()) return core::OccupancyGrid();
  absl::StatusOr<core::OccupancyGrid> grid = map->ToOccupancyGrid();
  EXPECT_TRUE(grid.ok()) << grid.status();
  return grid.ok() ? std::move(*grid) : core::OccupancyGrid();
}

// Every known cell of `got` (the watcher's map) has GetMap's byte at the same world position,
// and both know the same number of cells.
void ExpectSameCells(const core::OccupancyGrid& got, const core::OccupancyGrid& expected) {
  ASSERT_GT(got.width(), 0);
  ASSERT_NEAR(got.resolution_m(), expected.resolution_m(), 1e-12);
  const std::vector<uint8_t> a = got.ToBytes(), b = expected.ToBytes();
  int64_t known_a = 0, known_b = 0;
  for (uint8_t v : b) known_b += v != 0;
  for (int y = 0; y < got.height(); ++y) {
    for (int x = 0; x < got.width(); ++x) {
      const uint8_t v = a[size_t(y) * got.width() + x];
      if (v == 0) continue;
      ++known_a;
      const Eigen::Array2i c = expected.CellOf(got.CellCenter(x, y));
      ASSERT_TRUE(expected.Contains(c.x(), c.y())) << x << "," << y;
      ASSERT_EQ(v, b[size_t(c.y()) * expected.width() + c.x()]) << x << "," << y;
    }
  }
  EXPECT_EQ(known_a, known_b);
}

TEST(WatchMapTest, FirstUpdateHasEveryTileThenOnlyWhatChangedAndTheTilesAreGetMapsCells) {
  TempDir dir;
  auto server = StartServer(dir);
  ASSERT_TRUE(server);
  UploadAndWait(*server, {MakeSubmap("alpha", 0), MakeSubmap("alpha", 1)});
  auto client = ClientOf(*server);
  ASSERT_TRUE(client);
  auto watch = client::MapWatch::Open(*client, {.min_interval_s = 0.01});
  ASSERT_TRUE(watch.ok()) << watch.status();
  client::LiveMap live;
  adit::v1::WatchMapUpdate update;
  ASSERT_TRUE((*watch)->Next(&update));
  EXPECT_TRUE(update.full());
  EXPECT_EQ(update.version(), server->snapshot()->version);
  EXPECT_EQ(update.component(), "alpha");
  EXPECT_THAT(update.components(), ::testing::ElementsAre("alpha"));
  EXPECT_EQ(update.tile_size_cells(), 256);
  EXPECT_DOUBLE_EQ(update.resolution_m(), 0.05);
  ASSERT_GT(update.tiles_size(), 0);
  ASSERT_EQ(update.robots_size(), 1);
  const adit::v1::RobotStatus& alpha = update.robots(0);
  EXPECT_EQ(alpha.robot(), "alpha");
  EXPECT_EQ(alpha.submaps_in_graph(), 2);
  EXPECT_EQ(alpha.submaps_acknowledged(), 2);
  EXPECT_FALSE(alpha.connected());  // its upload stream has ended
  EXPECT_GE(alpha.last_ack_age_s(), 0);
  ASSERT_TRUE(alpha.has_pose());
  EXPECT_EQ(alpha.trajectory_tail_size(), 10);  // 5 scans per submap
  EXPECT_DOUBLE_EQ(alpha.pose_time_s(), 114.0);
  ASSERT_TRUE(live.Apply(update).ok());
  ExpectSameCells(live.Render(), GetMapKnownBox(*client));
  const uint64_t first = update.version();

  // A third submap 2 m on: the next update holds only tiles drawn after the first version.
  UploadAndWait(*server, {MakeSubmap("alpha", 2)});
  do {
    ASSERT_TRUE((*watch)->Next(&update));
  } while (update.version() < server->snapshot()->version);
  EXPECT_FALSE(update.full());
  EXPECT_GT(update.version(), first);
  EXPECT_GT(update.tiles_size(), 0);
  for (const adit::v1::MapTile& tile : update.tiles()) EXPECT_GT(tile.version(), first);
  EXPECT_EQ(update.robots(0).submaps_in_graph(), 3);
  ASSERT_TRUE(live.Apply(update).ok());
  ExpectSameCells(live.Render(), GetMapKnownBox(*client));
  // GetMap at the tiles' resolution was cut from the tiles.
  EXPECT_GT(server->map_service().maps_from_tiles(), 0);

  (*watch)->Cancel();
  while ((*watch)->Next(&update)) {
  }
  EXPECT_EQ((*watch)->Finish().code(), absl::StatusCode::kCancelled);
}

TEST(WatchMapTest, FollowsTheAskedRobotsComponentAndResumesFromAVersion) {
  TempDir dir;
  auto server = StartServer(dir);
  ASSERT_TRUE(server);
  UploadAndWait(*server, {MakeSubmap("alpha", 0), MakeSubmap("alpha", 1), MakeSubmap("beta", 0)});
  auto client = ClientOf(*server);
  ASSERT_TRUE(client);
  adit::v1::WatchMapUpdate update;
  {
    auto watch = client::MapWatch::Open(*client, {.robot = "beta"});
    ASSERT_TRUE(watch.ok());
    ASSERT_TRUE((*watch)->Next(&update));
    EXPECT_EQ(update.component(), "beta");
    ASSERT_EQ(update.robots_size(), 1);  // the robots of beta's component only
    EXPECT_EQ(update.robots(0).robot(), "beta");
    EXPECT_THAT(update.components(), ::testing::ElementsAre("alpha", "beta"));
    client::LiveMap live;
    ASSERT_TRUE(live.Apply(update).ok());
    ExpectSameCells(live.Render(), GetMapKnownBox(*client, "beta"));
  }
  // Resuming at the version held: nothing has changed since, so no tile is sent again.
  const uint64_t held = server->snapshot()->version;
  auto watch = client::MapWatch::Open(*client, {.since_version = held});
  ASSERT_TRUE(watch.ok());
  ASSERT_TRUE((*watch)->Next(&update));
  EXPECT_FALSE(update.full());
  EXPECT_EQ(update.version(), held);
  EXPECT_EQ(update.tiles_size(), 0);
  EXPECT_EQ(update.component(), "alpha");  // the largest
}

TEST(WatchMapTest, RefusesBadRequestsNamingTheFieldAndLimitsWatchers) {
  TempDir dir;
  auto server = StartServer(dir, /*max_watchers=*/1);
  ASSERT_TRUE(server);
  auto channel = testing::InsecureChannel(server->address());
  auto stub = adit::v1::MapService::NewStub(channel);
  const auto refusal = [&](const adit::v1::WatchMapRequest& request) {
    auto context = Context("");
    auto reader = stub->WatchMap(context.get(), request);
    adit::v1::WatchMapUpdate update;
    EXPECT_FALSE(reader->Read(&update));
    return reader->Finish();
  };
  adit::v1::WatchMapRequest request;
  request.set_robot("nobody");
  grpc::Status s = refusal(request);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::NOT_FOUND);
  EXPECT_THAT(s.error_message(), HasSubstr("robot:"));
  request.Clear();
  request.set_trajectory_tail(-1);
  s = refusal(request);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("trajectory_tail"));
  request.Clear();
  request.set_min_interval_s(1000);
  s = refusal(request);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("min_interval_s"));

  // One watcher open (an empty map still answers); a second is refused while it is.
  auto client = ClientOf(*server);
  auto first = client::MapWatch::Open(*client, {});
  ASSERT_TRUE(first.ok());
  adit::v1::WatchMapUpdate update;
  ASSERT_TRUE((*first)->Next(&update));
  EXPECT_EQ(update.tiles_size(), 0);
  EXPECT_EQ(update.robots_size(), 0);
  s = refusal(adit::v1::WatchMapRequest());
  EXPECT_EQ(s.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_THAT(s.error_message(), HasSubstr("watchers"));
  (*first)->Cancel();
  while ((*first)->Next(&update)) {
  }
  (*first)->Finish().IgnoreError();
  // The slot is released when the handler returns; a new watcher gets in then.
  for (;;) {
    auto again = client::MapWatch::Open(*client, {});
    ASSERT_TRUE(again.ok());
    if ((*again)->Next(&update)) break;
    const absl::Status finished = (*again)->Finish();
    ASSERT_EQ(finished.code(), absl::StatusCode::kResourceExhausted) << finished;
  }
}

// A slow watcher skips versions: its next update holds every tile changed since the version it
// holds (the union), each once, at its latest version.
TEST(WatchSessionTest, ASlowWatcherGetsTheUnionOfChangesAtTheirLatestVersion) {
  backend::MapSnapshot snapshot;
  backend::TiledMapOptions options;
  options.tile_size_cells = 16;
  backend::TiledMapBuilder builder(options, 0);
  const auto add = [&](int64_t index, double x) {
    auto submap = std::make_shared<core::Submap>();
    submap->id = core::SubmapId{0, index};
    submap->grid_geometry.resolution_m = 0.05;
    submap->grid_geometry.width = 10;
    submap->grid_geometry.height = 10;
    submap->grid_cells = core::GridCells(std::vector<uint8_t>(100, 30));
    submap->scan_poses = {{double(index), core::Pose2(0, 0, 0)}};
    snapshot.submaps[submap->id] = submap;
    snapshot.submap_poses[submap->id] = core::Pose2(x, 0, 0);
    snapshot.robot_component = backend::RobotComponents(snapshot);
    ++snapshot.version;
    auto view = std::make_shared<MapView>();
    view->snapshot = std::make_shared<backend::MapSnapshot>(snapshot);
    view->maps[0] = builder.Update(*view->snapshot);
    return view;
  };
  WatchSession session(WatchOptions{}, LiveMapSources{});
  auto update = session.Next(*add(0, 0.0));
  ASSERT_TRUE(update);
  EXPECT_TRUE(update->full());
  EXPECT_EQ(update->tiles_size(), 1);
  add(1, 2.0);              // 2.0-2.5 m: tiles (2, 0) and (3, 0) (0.8 m each)
  add(2, 4.0);              // 4.0-4.5 m: tile (5, 0)
  auto view = add(3, 2.1);  // 2.1-2.6 m: tiles (2, 0) and (3, 0) again
  update = session.Next(*view);
  ASSERT_TRUE(update);
  EXPECT_FALSE(update->full());
  EXPECT_EQ(update->version(), 4u);
  std::map<int32_t, uint64_t> versions;
  for (const auto& tile : update->tiles()) versions[tile.tile_x()] = tile.version();
  EXPECT_EQ(versions, (std::map<int32_t, uint64_t>{{2, 4}, {3, 4}, {5, 3}}));
  EXPECT_FALSE(session.Next(*view));  // nothing new
  ASSERT_EQ(update->robots_size(), 1);
  EXPECT_EQ(update->robots(0).robot(), "0");  // no store: the id
  EXPECT_EQ(update->robots(0).submaps_in_graph(), 4);
}


// While the publisher follows the graph, GetMap at the tiles' resolution is cut from its latest
// view at once, naming that view's version, even when the graph is a version ahead; with the
// publisher idle (nothing read yet) it is drawn from the current snapshot's submaps.
TEST(WatchMapTest, GetMapAnswersFromTheLatestViewWithoutWaitingForThePublisher) {
  TempDir dir;
  // The publisher redraws at most once a minute: after its first view it stays behind.
  auto server = StartServer(dir, 32, /*min_redraw_interval_s=*/60);
  ASSERT_TRUE(server);
  UploadAndWait(*server, {MakeSubmap("alpha", 0), MakeSubmap("alpha", 1)});
  auto client = ClientOf(*server);
  ASSERT_TRUE(client);
  client::MapQuery query;
  query.format = client::MapFormat::kGrid;
  const uint64_t first = server->snapshot()->version;
  absl::StatusOr<client::MapResult> idle = client->GetMap(query);
  ASSERT_TRUE(idle.ok()) << idle.status();
  EXPECT_EQ(idle->version, first);
  EXPECT_EQ(server->map_service().maps_from_tiles(), 0);  // idle publisher: from the submaps
  // That read woke the publisher; its first view shows `first`.
  const auto view = server->publisher().WaitNewer(first - 1, std::chrono::steady_clock::now() +
                                                                 std::chrono::seconds(20));
  ASSERT_EQ(view->version(), first);

  UploadAndWait(*server, {MakeSubmap("alpha", 2)});
  ASSERT_GT(server->snapshot()->version, first);
  // A region (not the cached whole map of version `first`): cut from the view's tiles.
  query.region = client::Region{-1, -1, 1, 1};
  const auto start = std::chrono::steady_clock::now();
  absl::StatusOr<client::MapResult> cut = client->GetMap(query);
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  ASSERT_TRUE(cut.ok()) << cut.status();
  EXPECT_EQ(cut->version, first);  // the view's version, honestly
  EXPECT_EQ(server->map_service().maps_from_tiles(), 1);
  int64_t known = 0;
  for (uint8_t c : cut->cells) known += c != 0;
  EXPECT_GT(known, 0);
  EXPECT_LT(seconds, 0.9);  // the publisher is a minute away from its next view
  // At a multiple of the tiles' resolution the tiles are sampled only from a view of the current
  // snapshot; this view is behind, so the current snapshot is drawn from the submaps, as off the
  // tiles' resolution.
  for (const double resolution_m : {0.1, 0.07}) {
    query.resolution_m = resolution_m;
    absl::StatusOr<client::MapResult> drawn = client->GetMap(query);
    ASSERT_TRUE(drawn.ok()) << drawn.status();
    EXPECT_EQ(drawn->version, server->snapshot()->version) << resolution_m;
    EXPECT_EQ(server->map_service().maps_from_tiles(), 1) << resolution_m;
  }
}

// A tile's zlib bytes are made once, when it is drawn: every session sends those bytes, and a
// tile not redrawn keeps its object (and bytes) in the next version.
TEST(WatchSessionTest, TilesAreEncodedOncePerVersionAndSharedByEverySession) {
  backend::MapSnapshot snapshot;
  backend::TiledMapOptions options;
  options.tile_size_cells = 16;
  backend::TiledMapBuilder builder(options, 0);
  const auto add = [&](int64_t index, double x) {
    auto submap = std::make_shared<core::Submap>();
    submap->id = core::SubmapId{0, index};
    submap->grid_geometry.resolution_m = 0.05;
    submap->grid_geometry.width = 10;
    submap->grid_geometry.height = 10;
    submap->grid_cells = core::GridCells(std::vector<uint8_t>(100, uint8_t(30 + index)));
    submap->scan_poses = {{double(index), core::Pose2(0, 0, 0)}};
    snapshot.submaps[submap->id] = submap;
    snapshot.submap_poses[submap->id] = core::Pose2(x, 0, 0);
    snapshot.robot_component = backend::RobotComponents(snapshot);
    ++snapshot.version;
    auto view = std::make_shared<MapView>();
    view->snapshot = std::make_shared<backend::MapSnapshot>(snapshot);
    view->maps[0] = builder.Update(*view->snapshot);
    return view;
  };
  add(0, 0.0);
  const auto v1 = add(1, 2.0);
  const auto v2 = add(2, 4.0);  // only tile (5, 0) is drawn
  const auto& before = v1->maps.at(0)->tiles();
  const auto& after = v2->maps.at(0)->tiles();
  ASSERT_EQ(after.size(), before.size() + 1);
  for (const auto& [key, tile] : before) {
    EXPECT_EQ(after.at(key), tile);  // the same object
    EXPECT_EQ(after.at(key)->compressed.zlib().data(), tile->compressed.zlib().data());
  }
  WatchSession a(WatchOptions{}, LiveMapSources{}), b(WatchOptions{}, LiveMapSources{});
  const auto ua = a.Next(*v2), ub = b.Next(*v2);
  ASSERT_TRUE(ua && ub);
  ASSERT_EQ(ua->tiles_size(), int(after.size()));
  ASSERT_EQ(ub->tiles_size(), ua->tiles_size());
  for (int i = 0; i < ua->tiles_size(); ++i) {
    const auto& tile = after.at({ua->tiles(i).tile_x(), ua->tiles(i).tile_y()});
    EXPECT_EQ(ua->tiles(i).cells_zlib(), tile->compressed.zlib());
    EXPECT_EQ(ub->tiles(i).cells_zlib(), tile->compressed.zlib());
  }
}

}  // namespace
}  // namespace adit::server

namespace adit::server {
namespace {

// --- slots: per-token caps, the write deadline, the stalled watcher making room ---------------

// A server with two operator tokens ("tok-a", "tok-b") and an admin one ("tok-admin").
std::unique_ptr<MapServer> StartServerWithTokens(const TempDir& dir, const MapQueryOptions& query) {
  std::ofstream(dir.file("tokens")) << "tok-a operator\ntok-b operator\ntok-admin admin\n";
  ServerOptions o;
  o.data_dir = dir.file("data");
  o.listen_address = "127.0.0.1:0";
  o.announce = false;
  o.tokens_file = dir.file("tokens");
  o.map_query = query;
  auto server = MapServer::Start(o);
  EXPECT_TRUE(server.ok()) << server.status();
  return server.ok() ? std::move(*server) : nullptr;
}

// A submap whose 25 000 scan poses make a watcher's update (its trajectory tail) about 1 MB:
// more than an HTTP/2 stream window, so a client that does not read blocks the server's Write.
adit::v1::Submap LongTrajectorySubmap() {
  adit::v1::Submap s = MakeSubmap("alpha", 0);
  s.clear_scan_poses();
  constexpr int kPoses = 25000;
  for (int i = 0; i < kPoses; ++i) {
    auto* p = s.add_scan_poses();
    p->set_time_s(100.0 + 1e-4 * i);
    p->mutable_pose()->set_x_m(1e-4 * i);
    p->mutable_pose()->set_y_m(1e-5 * (i % 97));
    p->mutable_pose()->set_theta_rad(1e-6 * i);
  }
  s.set_last_scan_time_s(100.0 + 1e-4 * kPoses);
  return s;
}

// A channel whose stream windows stay at HTTP/2's 64 KiB (no BDP probing widens them).
std::shared_ptr<grpc::Channel> NarrowChannel(const MapServer& server) {
  grpc::ChannelArguments args;
  args.SetInt(GRPC_ARG_HTTP2_BDP_PROBE, 0);
  return grpc::CreateCustomChannel(server.address(), grpc::InsecureChannelCredentials(), args);
}

// An open WatchMap stream that the test does not read (unless it says so).
struct Watcher {
  std::unique_ptr<grpc::ClientContext> context;
  std::unique_ptr<grpc::ClientReader<adit::v1::WatchMapUpdate>> reader;
  // Reads what arrives until the stream ends; its status.
  grpc::Status Drain() {
    adit::v1::WatchMapUpdate update;
    while (reader->Read(&update)) {
    }
    return reader->Finish();
  }
};

Watcher OpenWatcher(adit::v1::MapService::Stub& stub, const std::string& token, int tail = 0) {
  Watcher w{Context(token), nullptr};
  adit::v1::WatchMapRequest request;
  request.set_trajectory_tail(tail);
  w.reader = stub.WatchMap(w.context.get(), request);
  return w;
}

TEST(WatchMapSlotsTest, OneTokensStreamsDoNotLockOutAnotherTokenBeyondItsCap) {
  TempDir dir;
  MapQueryOptions query;  // 32 slots, 8 per token
  auto server = StartServerWithTokens(dir, query);
  ASSERT_TRUE(server);
  auto channel = testing::InsecureChannel(server->address());
  auto stub = adit::v1::MapService::NewStub(channel);
  // 32 streams of one token that read nothing after their first update (an empty map).
  std::vector<Watcher> hog;
  for (int i = 0; i < 32; ++i) hog.push_back(OpenWatcher(*stub, "tok-a"));
  int admitted = 0;
  for (Watcher& w : hog) {
    adit::v1::WatchMapUpdate update;
    if (w.reader->Read(&update)) {
      ++admitted;
      continue;
    }
    const grpc::Status s = w.reader->Finish();
    EXPECT_EQ(s.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
    EXPECT_THAT(s.error_message(), HasSubstr("this operator token holds 8 watchers"));
    EXPECT_THAT(s.error_message(), HasSubstr("--max-watchers-per-token, is 8"));
  }
  EXPECT_EQ(admitted, 8);
  EXPECT_EQ(server->map_service().watchers(), 8);
  {  // The same token spelt otherwise is the same token.
    Watcher again = OpenWatcher(*stub, "tok-a ");
    adit::v1::WatchMapUpdate update;
    EXPECT_FALSE(again.reader->Read(&update));
    EXPECT_EQ(again.reader->Finish().error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  }
  // Another token still gets in.
  Watcher other = OpenWatcher(*stub, "tok-b");
  adit::v1::WatchMapUpdate update;
  ASSERT_TRUE(other.reader->Read(&update)) << other.reader->Finish().error_message();
  other.context->TryCancel();
  other.Drain();
  for (Watcher& w : hog) w.context->TryCancel();
}

// The map of LongTrajectorySubmap, uploaded by the admin token.
void UploadLongTrajectory(MapServer& server) {
  auto robot = adit::v1::RobotService::NewStub(testing::InsecureChannel(server.address()));
  const testing::UploadResult r = Upload(*robot, "tok-admin", {LongTrajectorySubmap()});
  ASSERT_TRUE(r.status.ok()) << r.status.error_message();
  ASSERT_EQ(r.acks.size(), 1u);
  ASSERT_EQ(r.acks[0].code(), 0) << r.acks[0].message();
  server.WaitUntilIdle();
}

TEST(WatchMapSlotsTest, AWatcherThatDoesNotReadIsDroppedAfterTheWriteDeadline) {
  TempDir dir;
  MapQueryOptions query;
  query.watch_write_deadline_s = 0.3;
  auto server = StartServerWithTokens(dir, query);
  ASSERT_TRUE(server);
  UploadLongTrajectory(*server);
  auto stub = adit::v1::MapService::NewStub(NarrowChannel(*server));
  const auto opened = std::chrono::steady_clock::now();
  Watcher stuck = OpenWatcher(*stub, "tok-a", /*tail=*/100000);  // ~1 MB, never read
  WatchSlots& slots = server->map_service().watch_slots();
  ASSERT_TRUE(slots.WaitUntilDropped(1, opened + std::chrono::seconds(10)));
  EXPECT_GE(std::chrono::steady_clock::now() - opened, std::chrono::milliseconds(300));
  // Its client learns why when it reads again.
  const grpc::Status s = stuck.Drain();
  EXPECT_EQ(s.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED) << s.error_message();
  EXPECT_THAT(s.error_message(), HasSubstr("did not read its update for 0.3 s"));
  // A watcher that reads is served.
  Watcher reading = OpenWatcher(*stub, "tok-a", /*tail=*/100000);
  adit::v1::WatchMapUpdate update;
  ASSERT_TRUE(reading.reader->Read(&update));
  EXPECT_EQ(update.robots(0).trajectory_tail_size(), 25000);
  reading.context->TryCancel();
  reading.Drain();
  EXPECT_EQ(slots.dropped(), 1);
}

TEST(WatchMapSlotsTest, WhenEverySlotIsTakenTheStalledWatcherMakesRoomForANewOne) {
  TempDir dir;
  MapQueryOptions query;
  query.max_watchers = 2;
  query.watch_write_deadline_s = 60;  // the deadline plays no part here
  auto server = StartServerWithTokens(dir, query);
  ASSERT_TRUE(server);
  UploadLongTrajectory(*server);
  auto stub = adit::v1::MapService::NewStub(NarrowChannel(*server));
  Watcher a = OpenWatcher(*stub, "tok-a", /*tail=*/100000);
  Watcher b = OpenWatcher(*stub, "tok-a", /*tail=*/100000);
  WatchSlots& slots = server->map_service().watch_slots();
  // Both blocked in a write for the eviction's minimum (1 s).
  ASSERT_TRUE(slots.WaitUntilStalled(2, std::chrono::steady_clock::now() + std::chrono::seconds(10)));
  // Before: RESOURCE_EXHAUSTED for the new watcher, for as long as the two stay connected.
  Watcher fresh = OpenWatcher(*stub, "tok-b");
  adit::v1::WatchMapUpdate update;
  ASSERT_TRUE(fresh.reader->Read(&update)) << fresh.reader->Finish().error_message();
  EXPECT_EQ(slots.dropped(), 1);
  // The dropped one's stream ends by itself with the reason; then the other is cancelled.
  std::promise<Watcher*> first;
  std::atomic<bool> told{false};
  const auto drain = [&](Watcher* w) {
    grpc::Status s = w->Drain();
    if (!told.exchange(true)) first.set_value(w);
    return s;
  };
  std::future<grpc::Status> fa = std::async(std::launch::async, drain, &a);
  std::future<grpc::Status> fb = std::async(std::launch::async, drain, &b);
  Watcher* ended = first.get_future().get();
  (ended == &a ? b : a).context->TryCancel();
  const grpc::Status sa = fa.get(), sb = fb.get();
  const grpc::Status& dropped = ended == &a ? sa : sb;
  const grpc::Status& kept = ended == &a ? sb : sa;
  EXPECT_EQ(dropped.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << dropped.error_message();
  EXPECT_THAT(dropped.error_message(), HasSubstr("dropped to admit another watcher"));
  EXPECT_THAT(dropped.error_message(), HasSubstr("every slot (2) was taken"));
  EXPECT_EQ(kept.error_code(), grpc::StatusCode::CANCELLED);  // by this test
  fresh.context->TryCancel();
  fresh.Drain();
}

}  // namespace
}  // namespace adit::server
