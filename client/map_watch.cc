#include "client/map_watch.h"

#include <algorithm>
#include <limits>

#include <grpcpp/channel.h>

#include "absl/strings/str_cat.h"
#include "client/map_client.h"
#include "core/grid_cells.h"

namespace adit::client {

absl::StatusOr<std::unique_ptr<MapWatch>> MapWatch::Open(const MapClient& client,
                                                         const WatchQuery& query) {
  std::unique_ptr<MapWatch> watch(new MapWatch());
  watch->stub_ = adit::v1::MapService::NewStub(client.channel());
  client.PrepareContext(&watch->context_, /*timeout_s=*/0);
  adit::v1::WatchMapRequest request;
  request.set_robot(query.robot);
  request.set_since_version(query.since_version);
  request.set_trajectory_tail(query.trajectory_tail);
  request.set_min_interval_s(query.min_interval_s);
  watch->reader_ = watch->stub_->WatchMap(&watch->context_, request);
  if (watch->reader_ == nullptr) return absl::InternalError("WatchMap: no stream");
  return watch;
}

MapWatch::~MapWatch() {
  if (reader_ != nullptr) {
    context_.TryCancel();
    adit::v1::WatchMapUpdate drain;
    while (reader_->Read(&drain)) {
    }
    reader_->Finish().ok();
  }
}

bool MapWatch::Next(adit::v1::WatchMapUpdate* update) { return reader_->Read(update); }

absl::Status MapWatch::Finish() {
  const grpc::Status status = reader_->Finish();
  reader_.reset();
  return ToAbslStatus(status);
}

void MapWatch::Cancel() { context_.TryCancel(); }

absl::Status LiveMap::Apply(const adit::v1::WatchMapUpdate& update) {
  const int size = update.tile_size_cells();
  if (update.tiles_size() > 0 && (size <= 0 || size > 4096 || !(update.resolution_m() > 0))) {
    return absl::InvalidArgumentError(absl::StrCat(
        "WatchMap update ", update.version(), ": tile_size_cells ", size, " / resolution_m ",
        update.resolution_m(), " cannot hold tiles"));
  }
  // Decode first: a bad tile leaves what is held unchanged.
  std::vector<std::pair<std::pair<int32_t, int32_t>, std::vector<uint8_t>>> decoded;
  for (const adit::v1::MapTile& tile : update.tiles()) {
    std::vector<uint8_t> cells;
    if (!tile.cells_zlib().empty()) {
      absl::StatusOr<std::vector<uint8_t>> inflated =
          core::InflateCells(tile.cells_zlib(), size_t(size) * size_t(size));
      if (!inflated.ok()) {
        return absl::InvalidArgumentError(absl::StrCat("WatchMap update ", update.version(),
                                                       ": tile (", tile.tile_x(), ", ", tile.tile_y(),
                                                       "): ", inflated.status().message()));
      }
      cells = std::move(*inflated);
    }
    decoded.emplace_back(std::make_pair(tile.tile_x(), tile.tile_y()), std::move(cells));
  }
  if (!update.full() && !tiles_.empty() && update.tiles_size() > 0 &&
      (size != tile_size_ || update.resolution_m() != resolution_m_)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "WatchMap update ", update.version(), ": the tile geometry changed without a full update"));
  }
  if (update.full()) tiles_.clear();
  if (update.full() || update.tiles_size() > 0) {
    tile_size_ = size;
    resolution_m_ = update.resolution_m();
  }
  for (auto& [key, cells] : decoded) {
    if (cells.empty()) {
      tiles_.erase(key);
    } else {
      tiles_[key] = std::move(cells);
    }
  }
  last_ = update;
  last_.clear_tiles();
  ++updates_;
  return absl::OkStatus();
}

core::OccupancyGrid LiveMap::Render() const {
  core::OccupancyGridOptions options;
  options.resolution_m = resolution_m_ > 0 ? resolution_m_ : 0.05;
  options.min_log_odds = -50;
  options.max_log_odds = 50;
  const int s = tile_size_;
  // Box of the known cells, in lattice cells.
  int64_t lo_x = std::numeric_limits<int64_t>::max(), lo_y = lo_x;
  int64_t hi_x = std::numeric_limits<int64_t>::min(), hi_y = hi_x;
  for (const auto& [key, cells] : tiles_) {
    for (int y = 0; y < s; ++y) {
      for (int x = 0; x < s; ++x) {
        if (cells[size_t(y) * s + x] == 0) continue;
        const int64_t gx = int64_t(key.first) * s + x, gy = int64_t(key.second) * s + y;
        lo_x = std::min(lo_x, gx);
        hi_x = std::max(hi_x, gx);
        lo_y = std::min(lo_y, gy);
        hi_y = std::max(hi_y, gy);
      }
    }
  }
  if (lo_x > hi_x) return core::OccupancyGrid(options);
  core::GridGeometry geometry;
  geometry.resolution_m = options.resolution_m;
  geometry.origin_m = Eigen::Vector2d(double(lo_x) * options.resolution_m,
                                      double(lo_y) * options.resolution_m);
  geometry.width = int(hi_x - lo_x + 1);
  geometry.height = int(hi_y - lo_y + 1);
  std::vector<uint8_t> bytes(size_t(geometry.width) * size_t(geometry.height), 0);
  for (const auto& [key, cells] : tiles_) {
    for (int y = 0; y < s; ++y) {
      const int64_t gy = int64_t(key.second) * s + y;
      if (gy < lo_y || gy > hi_y) continue;
      for (int x = 0; x < s; ++x) {
        const int64_t gx = int64_t(key.first) * s + x;
        if (gx < lo_x || gx > hi_x) continue;
        bytes[size_t(gy - lo_y) * geometry.width + size_t(gx - lo_x)] = cells[size_t(y) * s + x];
      }
    }
  }
  return core::OccupancyGrid::FromBytes(options, geometry, bytes);
}

}  // namespace adit::client
