// The RBPF mapper on the benchmark logs (seed 000 Fig. 6): per log, the improved proposal with
// adaptive resampling against the plain odometry proposal resampled every step, the same
// particle count; relations error (Kümmerle et al. 2009), wall and CPU time, × real time, the run's
// peak RSS (each run in its own forked process, so the peaks are per run), resamplings, map
// memory (shared tiles vs N full copies). JSON on stdout (and --json FILE).
// Defaults: ../shared/data/carmen/{intel,aces,fr079}.clf.gz with their .relations, 30 particles.
// Usage: rbpf_bench [--log LOG --relations REL]... [--particles N[,N...]] [--config FILE]
//                   [--seed S] [--modes improved,odometry] [--maps DIR] [--json FILE]
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "bench/benchmark_logs.h"
#include "bench/neff_plot.h"
#include "core/carmen_reader.h"
#include "core/map_io.h"
#include "core/process_memory.h"
#include "core/relations.h"
#include "core/relations_json.h"
#include "frontend/rbpf/rbpf_options.h"
#include "frontend/rbpf/rbpf_run.h"

namespace fs = std::filesystem;
using adit::frontend::RbpfOptions;

namespace {

// One run (in the calling process): the log, the filter, the relations.
nlohmann::json RunOne(const std::string& log_path, const std::string& relations_path, const RbpfOptions& options,
                      const std::string& mode, const std::string& map_png) {
  const auto t0 = std::chrono::steady_clock::now();
  nlohmann::json j = {{"log", fs::path(log_path).filename().string()}, {"mode", mode},
                      {"particles", options.filter.particles}, {"seed", options.filter.seed}};
  auto log = adit::core::ReadCarmenLog(log_path);
  if (!log.ok()) return {{"error", std::string(log.status().message())}};
  auto run = adit::frontend::RunRbpf(log->scans, options);
  if (!run.ok()) return {{"error", std::string(run.status().message())}};
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const double data_seconds = log->scans.back().time_s - log->scans.front().time_s;
  double min_neff = options.filter.particles;
  for (const auto& s : run->steps) min_neff = std::min(min_neff, s.neff);
  j["scans"] = int64_t(log->scans.size());
  j["scans_processed"] = int64_t(run->steps.size());
  j["resamplings"] = run->resamplings;
  j["proposal_fallbacks"] = run->fallbacks;
  j["odometry_doubted"] = run->odometry_doubted;
  j["odometry_replaced"] = run->odometry_replaced;
  j["motion"] = {{"source", adit::frontend::MotionSourceName(options.motion_input.source)},
                 {"steps_replaced", run->motion_steps_replaced},
                 {"front_end_rejected_scans", run->front_end_rejected_scans},
                 {"seconds_front_end", run->seconds_front_end}};
  j["min_neff"] = min_neff;
  j["seconds_filter"] = run->seconds;
  j["seconds_total"] = seconds;
  j["realtime_factor"] = data_seconds / seconds;
  // CPU time of the run (all threads): on a loaded machine wall time overstates the cost.
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  const double cpu_seconds = double(usage.ru_utime.tv_sec + usage.ru_stime.tv_sec) +
                             1e-6 * double(usage.ru_utime.tv_usec + usage.ru_stime.tv_usec);
  j["cpu_seconds"] = cpu_seconds;
  j["realtime_factor_per_cpu_second"] = data_seconds / cpu_seconds;
  j["peak_rss_mb"] = adit::core::PeakRssMb();
  j["map_held_mb"] = run->peak_map_bytes_held / 1048576.0;
  j["map_full_copies_mb"] = run->map_bytes_full_copies / 1048576.0;
  if (!relations_path.empty()) {
    auto relations = adit::core::ReadRelations(relations_path);
    if (!relations.ok()) return {{"error", std::string(relations.status().message())}};
    j["relations"] = adit::core::RelationsResultToJson(adit::core::EvaluateRelations(run->trajectory, *relations));
  }
  if (!map_png.empty()) {
    if (auto s = adit::core::WritePng(adit::core::RenderMap(run->map), map_png); !s.ok()) {
      j["map_error"] = std::string(s.message());
    }
    // Seed 000 Fig. 7: N_eff / N over the run, beside the map (LOG_MODE_neff.png).
    std::vector<double> neff_fraction;
    std::vector<bool> resampled;
    for (const auto& s : run->steps) {
      neff_fraction.push_back(s.neff / options.filter.particles);
      resampled.push_back(s.resampled);
    }
    const std::string plot = map_png.substr(0, map_png.size() - 4) + "_neff.png";
    const double threshold = options.filter.adaptive_resampling ? options.filter.resample_threshold : 1.0;
    if (auto s = adit::core::WritePng(adit::bench::NeffPlot(neff_fraction, resampled, threshold), plot);
        !s.ok()) {
      j["plot_error"] = std::string(s.message());
    }
  }
  return j;
}

// RunOne in a child process (its own peak RSS); the JSON comes back through a pipe.
nlohmann::json RunForked(const std::string& log_path, const std::string& relations_path, const RbpfOptions& options,
                         const std::string& mode, const std::string& map_png) {
  int fds[2];
  if (pipe(fds) != 0) return {{"error", "pipe failed"}};
  const pid_t pid = fork();
  if (pid == 0) {
    close(fds[0]);
    const std::string text = RunOne(log_path, relations_path, options, mode, map_png).dump();
    size_t off = 0;
    while (off < text.size()) {
      const ssize_t n = write(fds[1], text.data() + off, text.size() - off);
      if (n <= 0) break;
      off += size_t(n);
    }
    close(fds[1]);
    _exit(0);
  }
  close(fds[1]);
  std::string text;
  char buffer[4096];
  ssize_t n;
  while ((n = read(fds[0], buffer, sizeof(buffer))) > 0) text.append(buffer, size_t(n));
  close(fds[0]);
  int status = 0;
  waitpid(pid, &status, 0);
  return nlohmann::json::parse(text, nullptr, /*allow_exceptions=*/false);
}

}  // namespace

int main(int argc, char** argv) {
  adit::core::ReturnLargeAllocationsToSystem();
  CLI::App app{"RBPF mapper benchmark (seed 000 Fig. 6)"};
  std::vector<std::string> logs, relations, modes = {"improved", "odometry"};
  std::string config, maps_dir, json_path;
  std::vector<int> particle_counts = {30};
  int64_t seed = -1;
  app.add_option("--log", logs, "CARMEN log(s); default ../shared/data/carmen/{intel,aces,fr079}.clf.gz");
  app.add_option("--relations", relations, "relations file per log (same order)");
  app.add_option("--particles", particle_counts, "particle count(s), e.g. 1,5,10,30,100 (default 30)")
      ->check(CLI::Range(1, 10000))->delimiter(',');
  app.add_option("--seed", seed, "random seed (default: the config's)")->check(CLI::NonNegativeNumber);
  app.add_option("--config", config, "RBPF JSON configuration (config/rbpf.json)");
  app.add_option("--modes", modes,
                 "improved (improved proposal, adaptive resampling) and/or odometry (plain odometry "
                 "proposal, resampling every step)")->delimiter(',');
  app.add_option("--maps", maps_dir, "folder for the maps (LOG_MODE.png)");
  app.add_option("--json", json_path, "also write the JSON here (docs/results/rbpf_bench.json)");
  CLI11_PARSE(app, argc, argv);
  if (!adit::bench::ResolveBenchmarkLogs(&logs, &relations)) return 2;
  RbpfOptions base;
  if (!config.empty()) {
    auto loaded = adit::frontend::LoadRbpfOptions(config);
    if (!loaded.ok()) {
      std::cerr << "error: " << loaded.status().message() << "\n";
      return 2;
    }
    base = *loaded;
  }
  if (seed >= 0) base.filter.seed = seed;
  if (!maps_dir.empty()) fs::create_directories(maps_dir);
  nlohmann::json runs = nlohmann::json::array();
  for (size_t i = 0; i < logs.size(); ++i) {
    for (const int particles : particle_counts) {
      for (const std::string& mode : modes) {
        RbpfOptions options = base;
        options.filter.particles = particles;
        if (mode == "odometry") {
          options.filter.improved_proposal = false;
          options.filter.adaptive_resampling = false;
        } else if (mode != "improved") {
          std::cerr << "error: unknown mode " << mode << " (improved, odometry)\n";
          return 2;
        }
        const std::string stem = fs::path(logs[i]).filename().string();
        const std::string suffix = particle_counts.size() > 1 ? "_" + std::to_string(particles) : "";
        const std::string png = maps_dir.empty() ? "" : (fs::path(maps_dir) / (stem.substr(0, stem.find('.')) + "_" + mode + suffix + ".png")).string();
        nlohmann::json j = RunForked(logs[i], relations.empty() ? "" : relations[i], options, mode, png);
        std::cerr << j.dump() << "\n";
        runs.push_back(j);
      }
    }
  }
  const nlohmann::json result = {{"bench", "rbpf"},
                                 {"machine", "2-core VM"},
                                 {"options", nlohmann::json::parse(adit::frontend::RbpfOptionsToJson(base))},
                                 {"runs", runs}};
  if (!json_path.empty()) std::ofstream(json_path) << result.dump(2) << "\n";
  std::cout << result.dump() << "\n";
  return 0;
}
