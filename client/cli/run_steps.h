// The steps `adit run` (RunLog) and `adit rbpf` share: the CARMEN log read with the output folder
// made, the upload stream to a map server, the server's trajectory of the robot once it has
// finished it, the map and trajectory files, and the report's keys about the log and the run.
// Thread-safety: blocking calls, each on its own arguments; safe from any thread.
#pragma once

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "absl/status/statusor.h"
#include "client/map_client.h"
#include "client/submap_uploader.h"
#include "client/uploader_sink.h"
#include "core/carmen_reader.h"
#include "core/occupancy_grid.h"
#include "core/trajectory_io.h"

namespace adit::cli {

// The log at `log_path` (InvalidArgument when it has no laser scans), then `out_dir` created
// (PermissionDenied when it cannot be).
absl::StatusOr<core::CarmenLog> ReadLogAndCreateOutDir(const std::string& log_path,
                                                       const std::string& out_dir);

// Seconds from the log's first laser scan to its last (the log has one).
double DataSeconds(const core::CarmenLog& log);

// A client of a map server and the upload stream of one robot through it (the stream is closed
// before the client).
struct Upload {
  std::unique_ptr<client::MapClient> client;
  std::unique_ptr<client::UploaderSink> sink;
};
// Connects to `server` (a bearer token and a TLS CA when not empty) and opens `robot`'s upload
// stream, which retries a server that went away for patience_s (and flushes within it).
absl::StatusOr<Upload> OpenUpload(const std::string& server, const std::string& token,
                                  const std::string& tls_ca_file, const std::string& robot,
                                  double patience_s);

// The server finishes `robot`'s trajectory (all its submaps processed, a final optimisation;
// no deadline: a large log may take the server minutes, and the channel's keepalive notices a
// server that went away), then its trajectory of the robot is read back (nullopt: none).
struct FinishedTrajectory {
  client::FinishResult finish;
  std::optional<client::RobotTrajectory> trajectory;
};
absl::StatusOr<FinishedTrajectory> FinishOnServer(const client::MapClient& client,
                                                  const std::string& robot);

// map.png, map.pgm + map.yaml, trajectory.txt and trajectory.tum in `out_dir`.
absl::Status WriteMapAndTrajectory(const std::string& out_dir, const core::OccupancyGrid& map,
                                   const std::vector<core::TimedPose2>& trajectory);

// The report's keys about the log and the run: log, scans, log_warnings, max_range_m, beams,
// data_seconds, seconds_total, realtime_factor, peak_rss_mb and out.
nlohmann::json LogRunReport(const std::string& log_path, const core::CarmenLog& log,
                            double seconds_total, const std::string& out_dir);

// The report's "uploads": sent, acked, resent, duplicates, reconnects.
nlohmann::json UploadsJson(const client::UploaderStats& stats);

}  // namespace adit::cli
