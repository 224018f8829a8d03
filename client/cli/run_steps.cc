#include "client/cli/run_steps.h"

#include <filesystem>

#include "absl/strings/str_cat.h"
#include "core/map_io.h"
#include "core/process_memory.h"

namespace adit::cli {

absl::StatusOr<core::CarmenLog> ReadLogAndCreateOutDir(const std::string& log_path,
                                                       const std::string& out_dir) {
  auto log = core::ReadCarmenLog(log_path);
  if (!log.ok()) return log.status();
  if (log->scans.empty()) {
    return absl::InvalidArgumentError(absl::StrCat(log_path, ": no laser scans (FLASER, ROBOTLASER1)"));
  }
  std::error_code ec;
  std::filesystem::create_directories(out_dir, ec);
  if (ec) return absl::PermissionDeniedError(absl::StrCat(out_dir, ": cannot create: ", ec.message()));
  return log;
}

double DataSeconds(const core::CarmenLog& log) {
  return log.scans.back().time_s - log.scans.front().time_s;
}

absl::StatusOr<Upload> OpenUpload(const std::string& server, const std::string& token,
                                  const std::string& tls_ca_file, const std::string& robot,
                                  double patience_s) {
  client::ClientOptions client_options;
  client_options.server = server;
  client_options.token = token;
  client_options.tls_root_cert_file = tls_ca_file;
  auto connected = client::MapClient::Connect(client_options);
  if (!connected.ok()) return connected.status();
  Upload upload;
  upload.client = std::move(*connected);
  client::UploaderOptions uploader_options;
  uploader_options.patience_s = patience_s;
  auto opened = client::UploaderSink::Open(*upload.client, robot, uploader_options,
                                           /*flush_timeout_s=*/patience_s);
  if (!opened.ok()) return opened.status();
  upload.sink = std::move(*opened);
  return upload;
}

absl::StatusOr<FinishedTrajectory> FinishOnServer(const client::MapClient& client,
                                                  const std::string& robot) {
  FinishedTrajectory finished;
  auto finish = client.FinishTrajectory(robot, 0.0);
  if (!finish.ok()) return finish.status();
  finished.finish = *std::move(finish);
  auto trajectories = client.GetTrajectories({robot});
  if (!trajectories.ok()) return trajectories.status();
  for (auto& t : trajectories->trajectories) {
    if (t.robot == robot) finished.trajectory = std::move(t);
  }
  return finished;
}

absl::Status WriteMapAndTrajectory(const std::string& out_dir, const core::OccupancyGrid& map,
                                   const std::vector<core::TimedPose2>& trajectory) {
  const std::filesystem::path out(out_dir);
  const core::MapImage image = core::RenderMap(map);
  if (absl::Status s = core::WritePng(image, (out / "map.png").string()); !s.ok()) return s;
  if (absl::Status s = core::WriteRosMap(image, (out / "map.yaml").string()); !s.ok()) return s;
  if (absl::Status s = core::WriteTrajectoryText((out / "trajectory.txt").string(), trajectory); !s.ok()) return s;
  return core::WriteTrajectoryTum((out / "trajectory.tum").string(), trajectory);
}

nlohmann::json LogRunReport(const std::string& log_path, const core::CarmenLog& log,
                            double seconds_total, const std::string& out_dir) {
  const double data_seconds = DataSeconds(log);
  nlohmann::json report;
  report["log"] = log_path;
  report["scans"] = int64_t(log.scans.size());
  report["log_warnings"] = log.stats.malformed;
  report["max_range_m"] = log.scans.front().max_range_m;
  report["beams"] = int64_t(log.scans.front().ranges_m.size());
  report["data_seconds"] = data_seconds;
  report["seconds_total"] = seconds_total;
  report["realtime_factor"] = seconds_total > 0 ? data_seconds / seconds_total : 0;
  report["peak_rss_mb"] = core::PeakRssMb();
  report["out"] = out_dir;
  return report;
}

nlohmann::json UploadsJson(const client::UploaderStats& stats) {
  return {{"sent", stats.sent}, {"acked", stats.acked}, {"resent", stats.resent},
          {"duplicates", stats.duplicates}, {"reconnects", stats.reconnects}};
}

}  // namespace adit::cli
