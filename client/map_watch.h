// The live map from a server's WatchMap stream: MapWatch is the open stream (its updates as
// they come), LiveMap what a watcher holds (the tiles applied update after update, the robots and
// loop closures of the last update) and can draw as one map.
//   ASSIGN_OR_RETURN(auto watch, client::MapWatch::Open(*client, {.robot = "alpha"}));
//   client::LiveMap live;
//   adit::v1::WatchMapUpdate update;
//   while (watch->Next(&update)) { RETURN_IF_ERROR(live.Apply(update)); ... live.Render() ... }
//   RETURN_IF_ERROR(watch->Finish());
// Thread-safety: MapWatch::Next/Finish from one thread; Cancel from any. LiveMap: none.
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"
#include "adit/v1/map_service.grpc.pb.h"
#include "core/occupancy_grid.h"

namespace adit::client {

class MapClient;

struct WatchQuery {
  std::string robot;            // whose component (empty: the largest)
  uint64_t since_version = 0;   // resume: the version held
  int trajectory_tail = 0;      // 0 = the server's default (200)
  double min_interval_s = 0;    // 0 = the server's default (0.2 s)
};

class MapWatch {
 public:
  // Opens the stream (no deadline: it lasts until cancelled or the server ends it).
  static absl::StatusOr<std::unique_ptr<MapWatch>> Open(const MapClient& client,
                                                        const WatchQuery& query);
  ~MapWatch();
  // Blocks for the next update; false when the stream ended (Finish() says why).
  bool Next(adit::v1::WatchMapUpdate* update);
  absl::Status Finish();  // after Next returned false; Cancelled after Cancel()
  void Cancel();          // ends a blocked Next (thread-safe)

 private:
  MapWatch() = default;
  std::unique_ptr<adit::v1::MapService::Stub> stub_;
  grpc::ClientContext context_;
  std::unique_ptr<grpc::ClientReader<adit::v1::WatchMapUpdate>> reader_;
};

class LiveMap {
 public:
  // Applies an update: its tiles replace (or clear) those held, all tiles are dropped first for
  // a full update; InvalidArgument (naming the tile) for a tile that does not decode, leaving
  // what is held unchanged.
  absl::Status Apply(const adit::v1::WatchMapUpdate& update);

  uint64_t version() const { return last_.version(); }
  const std::string& component() const { return last_.component(); }
  // The last update without its tiles: robots, loop closures, components.
  const adit::v1::WatchMapUpdate& last() const { return last_; }
  size_t tile_count() const { return tiles_.size(); }
  int64_t updates() const { return updates_; }

  // The held tiles as one map over the box of the known cells (an empty grid when none):
  // OccupancyGrid cells at the tiles' resolution, the same cells GetMap gives for the box.
  core::OccupancyGrid Render() const;

 private:
  adit::v1::WatchMapUpdate last_;
  double resolution_m_ = 0;
  int tile_size_ = 0;
  std::map<std::pair<int32_t, int32_t>, std::vector<uint8_t>> tiles_;
  int64_t updates_ = 0;
};

}  // namespace adit::client
