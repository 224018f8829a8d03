// adit rbpf LOG [--particles N] [--out DIR] [--config FILE] [--seed S] [--threads T]
//           [--server HOST:PORT [--token T] [--tls-ca F] [--robot NAME] [--patience S]]
// The Rao-Blackwellized particle-filter mapper (frontend/rbpf) on a CARMEN log; writes the
// outputs of `run` for the best particle (DESIGN.md "The command-line contract"): map.png,
// map.pgm + map.yaml, trajectory.txt / .tum (every laser scan), graph.g2o (the processed scans'
// poses as a chain), report.json (scans, particles, resamplings, seconds_total, peak_rss_mb,
// N_eff and the particle cloud's volume per processed scan). With --server, the best particle's
// trajectory is also streamed as submaps to that adit-server while the filter runs (the gRPC
// sink of `adit run`, RbpfSubmapStreamer: a fixed lag, the front-end's submap builder with its
// defaults), the robot's trajectory is finished there at the end, and the server's trajectory
// of the robot is written to server_trajectory.txt.
#include <chrono>
#include <filesystem>

#include "client/cli/cli.h"
#include "client/cli/progress_bar.h"
#include "client/cli/run_steps.h"
#include "client/map_client.h"
#include "client/submap_uploader.h"
#include "client/uploader_sink.h"
#include "core/carmen_reader.h"
#include "core/g2o_io.h"
#include "core/line_reader.h"
#include "core/trajectory_io.h"
#include "frontend/rbpf/motion_model.h"
#include "frontend/rbpf/rbpf_run.h"

namespace adit::cli {
namespace {

struct RbpfCommandOptions {
  std::string log_path;
  std::string out_dir = "out/rbpf";
  std::string config_path;
  std::string frontend_config_path;  // front-end JSON (the motion input's check, the streamed submaps)
  int particles = -1;   // -1: from the configuration
  int64_t seed = -1;
  int threads = -1;
  bool progress = true;
  // Streaming to a map server (as `adit run --server`); empty server = none.
  std::string server;
  std::string token;
  std::string tls_ca_file;
  std::string robot = "robot0";
  double patience_s = 120;
};

// The processed scans' poses as a g2o chain (vertex id = scan index), each edge the relative
// pose with the motion model's information.
core::PoseGraphFile ChainGraph(const frontend::RbpfRunResult& result, const frontend::RbpfOptions& options) {
  const frontend::MotionModel motion(options);
  core::PoseGraphFile graph;
  const std::vector<core::TimedPose2>& t = result.trajectory;
  for (size_t k = 0; k < result.steps.size(); ++k) {
    const int64_t id = result.steps[k].scan_index;
    graph.vertices[id] = t[size_t(id)].pose;
    if (k == 0) continue;
    const int64_t prev = result.steps[k - 1].scan_index;
    core::PoseGraphFile::Edge e;
    e.from = prev;
    e.to = id;
    e.measurement = t[size_t(prev)].pose.between(t[size_t(id)].pose);
    const Eigen::Vector3d sigma = motion.Sigma(e.measurement);
    e.information = sigma.cwiseProduct(sigma).cwiseInverse().asDiagonal();
    graph.edges.push_back(e);
  }
  if (!result.steps.empty()) graph.fixed.insert(result.steps.front().scan_index);
  return graph;
}

// The filter's options (--config with the flags that override it, checked) and the front-end's
// (--frontend-config).
absl::Status LoadOptions(const RbpfCommandOptions& cmd, frontend::RbpfOptions* rbpf_options,
                         frontend::FrontendOptions* frontend_options) {
  frontend::RbpfOptions& options = *rbpf_options;
  if (!cmd.config_path.empty()) {
    auto loaded = frontend::LoadRbpfOptions(cmd.config_path);
    if (!loaded.ok()) return loaded.status();
    options = *loaded;
  }
  if (!cmd.frontend_config_path.empty()) {
    auto loaded = frontend::LoadFrontendOptions(cmd.frontend_config_path);
    if (!loaded.ok()) return loaded.status();
    *frontend_options = *loaded;
  }
  if (cmd.particles >= 0) options.filter.particles = cmd.particles;
  if (cmd.seed >= 0) options.filter.seed = cmd.seed;
  if (cmd.threads >= 0) options.filter.threads = cmd.threads;
  return options.Validate();
}

// The server finishes the robot's trajectory (all its submaps processed, a final
// optimisation), as after `adit run`; then its trajectory of the robot is written to
// server_trajectory.txt. Returns the report's "streamed".
absl::StatusOr<nlohmann::json> FinishStreaming(const RbpfCommandOptions& cmd, const Upload& upload,
                                               const frontend::RbpfRunResult& result,
                                               const frontend::RbpfOptions& options) {
  auto finished = FinishOnServer(*upload.client, cmd.robot);
  if (!finished.ok()) return finished.status();
  std::vector<core::TimedPose2> server_trajectory;
  if (finished->trajectory) server_trajectory = finished->trajectory->scan_poses;
  if (absl::Status s = core::WriteTrajectoryText((std::filesystem::path(cmd.out_dir) / "server_trajectory.txt").string(),
                                                 server_trajectory);
      !s.ok()) {
    return s;
  }
  return nlohmann::json{{"server", cmd.server},
                        {"robot", cmd.robot},
                        {"submaps", result.submaps},
                        {"lag_steps", options.streaming.submap_lag_steps},
                        {"scans_sent", int64_t(result.streamed_trajectory.size())},
                        {"server_trajectory_poses", int64_t(server_trajectory.size())},
                        {"server_submaps", finished->finish.submaps},
                        {"final_chi2", finished->finish.final_chi2},
                        // How far the final best trajectory moved from the poses sent.
                        {"rms_change_after_sent_m", result.streamed_rms_change_m},
                        {"max_change_after_sent_m", result.streamed_max_change_m},
                        {"rms_change_after_sent_rad", result.streamed_rms_change_rad},
                        {"uploads", UploadsJson(upload.sink->uploader().stats())}};
}

// report.json (the printed line leaves the per-scan series out).
nlohmann::json Report(const RbpfCommandOptions& cmd, const core::CarmenLog& log,
                      const frontend::RbpfRunResult& result, const frontend::RbpfOptions& options,
                      double seconds_total) {
  nlohmann::json neff = nlohmann::json::array(), volume = nlohmann::json::array();
  nlohmann::json processed = nlohmann::json::array(), resampled_at = nlohmann::json::array();
  for (const frontend::RbpfStep& s : result.steps) {
    processed.push_back(s.scan_index);
    neff.push_back(s.neff);
    volume.push_back(s.cloud_volume);
    if (s.resampled) resampled_at.push_back(s.scan_index);
  }
  nlohmann::json report = LogRunReport(cmd.log_path, log, seconds_total, cmd.out_dir);
  report["scans_processed"] = int64_t(result.steps.size());
  report["particles"] = options.filter.particles;
  report["resamplings"] = result.resamplings;
  report["improved_proposal"] = options.filter.improved_proposal;
  report["adaptive_resampling"] = options.filter.adaptive_resampling;
  report["seed"] = options.filter.seed;
  report["threads"] = options.filter.threads;
  report["proposal_matched"] = result.matched;
  report["proposal_fallbacks"] = result.fallbacks;
  report["odometry_doubted"] = result.odometry_doubted;
  report["odometry_replaced"] = result.odometry_replaced;
  report["motion"] = {{"source", frontend::MotionSourceName(options.motion_input.source)},
                      {"steps_replaced", result.motion_steps_replaced},
                      {"front_end_rejected_scans", result.front_end_rejected_scans},
                      {"seconds_front_end", result.seconds_front_end}};
  report["seconds_filter"] = result.seconds;
  report["map"] = {{"width", result.map.width()}, {"height", result.map.height()},
                   {"resolution_m", result.map.resolution_m()}};
  report["map_memory"] = {{"held_mb", result.map_bytes_held / 1048576.0},
                          {"full_copies_mb", result.map_bytes_full_copies / 1048576.0},
                          {"peak_held_mb", result.peak_map_bytes_held / 1048576.0}};
  // Per processed scan (index into the log's scans): N_eff before resampling and the volume of
  // the PCA-oriented bounding box of the particle cloud (m² rad), the exploration's H(t).
  report["processed_scans"] = processed;
  report["neff"] = neff;
  report["uncertainty_volume"] = volume;
  report["resampled_at"] = resampled_at;
  return report;
}

absl::StatusOr<nlohmann::json> RunRbpfCommand(const RbpfCommandOptions& cmd) {
  const auto t_start = std::chrono::steady_clock::now();
  frontend::RbpfOptions options;
  frontend::FrontendOptions frontend_options;
  if (absl::Status s = LoadOptions(cmd, &options, &frontend_options); !s.ok()) return s;
  auto log = ReadLogAndCreateOutDir(cmd.log_path, cmd.out_dir);
  if (!log.ok()) return log.status();

  // The map server the best particle's submaps go to (optional).
  Upload upload;
  if (!cmd.server.empty()) {
    auto opened = OpenUpload(cmd.server, cmd.token, cmd.tls_ca_file, cmd.robot, cmd.patience_s);
    if (!opened.ok()) return opened.status();
    upload = *std::move(opened);
  }

  ProgressBar progress(cmd.progress && StderrIsTerminal(), int64_t(log->scans.size()),
                       DataSeconds(*log), "resamplings");
  auto result = frontend::RunRbpf(
      log->scans, options, [&progress](int64_t done, int64_t resamplings) { progress.Update(done, resamplings); },
      upload.sink.get(), frontend_options);
  if (!result.ok()) return result.status();
  nlohmann::json streamed;
  if (upload.client != nullptr) {
    progress.Note("filter done; waiting for the server to absorb the submaps...");
    auto finished = FinishStreaming(cmd, upload, *result, options);
    if (!finished.ok()) return finished.status();
    streamed = *std::move(finished);
  }

  if (absl::Status s = WriteMapAndTrajectory(cmd.out_dir, result->map, result->trajectory); !s.ok()) return s;
  const std::filesystem::path out(cmd.out_dir);
  if (absl::Status s = core::WriteG2oFile((out / "graph.g2o").string(), ChainGraph(*result, options)); !s.ok()) return s;

  const double seconds_total =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
  nlohmann::json report = Report(cmd, *log, *result, options, seconds_total);
  if (!streamed.is_null()) report["streamed"] = streamed;
  if (absl::Status s = core::WriteFileAtomically((out / "report.json").string(), report.dump(2) + "\n"); !s.ok()) return s;
  // The printed line leaves the per-scan series out (they are in report.json).
  for (const char* key : {"processed_scans", "neff", "uncertainty_volume", "resampled_at"}) report.erase(key);
  return report;
}

ADIT_CLI_COMMAND([](CLI::App& root) {
  auto options = std::make_shared<RbpfCommandOptions>();
  CLI::App* cmd = root.add_subcommand(
      "rbpf", "Map a CARMEN log with the Rao-Blackwellized particle filter (improved proposal, "
              "adaptive resampling; seed 000) and write the best particle's map and trajectory");
  cmd->add_option("log", options->log_path, "CARMEN log (.clf/.log, plain or .gz)")->required();
  cmd->add_option("--out", options->out_dir,
                  "output folder: map.png, map.pgm + map.yaml, trajectory.txt, trajectory.tum, "
                  "graph.g2o, report.json")->capture_default_str();
  cmd->add_option("--particles", options->particles, "number of particles (default 30, or the config's)")
      ->check(CLI::Range(1, 100000));
  cmd->add_option("--config", options->config_path, "RBPF JSON configuration (config/rbpf.json)");
  cmd->add_option("--frontend-config", options->frontend_config_path,
                  "front-end JSON configuration (config/frontend.json): the front-end that checks the motion "
                  "input (motion_source) and builds the streamed submaps");
  cmd->add_option("--seed", options->seed, "random seed (default 1, or the config's)")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--threads", options->threads, "threads for the per-particle work (default 2)")
      ->check(CLI::Range(1, 256));
  cmd->add_option("--server", options->server,
                  "HOST:PORT of a running adit-server: stream the best particle's submaps to it");
  cmd->add_option("--token", options->token, "bearer token for --server (or ADIT_TOKEN)")
      ->envname("ADIT_TOKEN");
  cmd->add_option("--tls-ca", options->tls_ca_file, "PEM CA certificate of a TLS server");
  cmd->add_option("--robot", options->robot, "robot name on the server")->capture_default_str();
  cmd->add_option("--patience", options->patience_s,
                  "seconds to keep retrying a server that went away")->capture_default_str();
  cmd->add_flag("!--no-progress", options->progress, "no progress bar");
  SetRunner(cmd, [options]() -> absl::Status {
    auto report = RunRbpfCommand(*options);
    if (!report.ok()) return report.status();
    PrintJsonResult(*report);
    return absl::OkStatus();
  });
});

}  // namespace
}  // namespace adit::cli
