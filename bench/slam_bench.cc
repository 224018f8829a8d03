// slam_bench: a CARMEN log through the front-end (LocalSlam) and the map builder (with loop
// closure, in process, no gRPC), the optimised per-scan trajectory scored with the relations
// metric (Kümmerle et al. 2009). Prints one JSON object per dataset (the last line: a summary
// of all). Defaults: ../shared/data/carmen/{intel,aces}.clf.gz with their .relations.
// Usage: slam_bench [--log LOG --relations REL]... [--config FILE] [--no-loop-closure]
//                   [--trajectory-out PREFIX]
#include <sys/resource.h>

#include <algorithm>
#include <cmath>
#include <chrono>
#include <filesystem>
#include <iostream>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "backend/backend_config.h"
#include "backend/map_builder.h"
#include "backend/types/map_snapshot.h"
#include "bench/benchmark_logs.h"
#include "bench/stats.h"
#include "core/carmen_reader.h"
#include "core/odometry_perturb.h"
#include "core/process_memory.h"
#include "core/relations.h"
#include "core/relations_json.h"
#include "core/trajectory_io.h"
#include "frontend/frontend_options.h"
#include "frontend/local_slam.h"
#include "backend/stats_json.h"
#include "testing/slam_pipeline.h"

namespace {

using adit::bench::Percentile;

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

}  // namespace

int main(int argc, char** argv) {
  adit::core::ReturnLargeAllocationsToSystem();  // as the server and `adit run` do
  CLI::App app{"SLAM accuracy and speed benchmark on CARMEN logs (prints JSON)"};
  std::vector<std::string> logs, relations;
  std::string config, trajectory_out;
  bool no_loop_closure = false, print_config = false;
  app.add_flag("--print-config", print_config, "print the front-end options as JSON and exit");
  app.add_option("--log", logs, "CARMEN log(s); default ../shared/data/carmen/{intel,aces,fr079}.clf.gz");
  app.add_option("--relations", relations, "relations file per log (same order); none: no accuracy figures");
  app.add_option("--config", config, "front-end JSON config (default: built-in defaults)");
  std::string server_config;
  app.add_option("--server-config", server_config,
                 "back-end JSON config: map_builder + loop_closure (default: built-in defaults)");
  app.add_flag("--no-loop-closure", no_loop_closure, "front-end + sequential chaining only");
  app.add_option("--trajectory-out", trajectory_out, "write PREFIX<dataset>.txt trajectories");
  // Perturbed odometry (core/odometry_perturb.h, as `adit log perturb`): with --perturb every
  // log also runs with its odometry re-integrated with these errors (scans untouched).
  bool perturb = false;
  adit::core::OdometryPerturbation perturbation;
  perturbation.rot_bias_deg_per_m = 2.0;
  perturbation.rot_noise_deg_per_m = 1.0;
  perturbation.seed = 1;
  app.add_flag("--perturb", perturb, "also run every log with perturbed odometry");
  app.add_option("--rot-bias", perturbation.rot_bias_deg_per_m, "perturbation: heading bias, deg per m")
      ->capture_default_str();
  app.add_option("--rot-noise", perturbation.rot_noise_deg_per_m,
                 "perturbation: heading noise std, deg per m of each increment")
      ->capture_default_str();
  app.add_option("--trans-scale", perturbation.trans_scale, "perturbation: translation scale")
      ->capture_default_str();
  app.add_option("--seed", perturbation.seed, "perturbation: noise seed")->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  if (absl::Status s = perturbation.Validate(); !s.ok()) {
    std::cerr << "error: " << s.message() << "\n";
    return 2;
  }

  if (!adit::bench::ResolveBenchmarkLogs(&logs, &relations)) return 2;
  adit::frontend::FrontendOptions options;
  if (!config.empty()) {
    auto loaded = adit::frontend::LoadFrontendOptions(config);
    if (!loaded.ok()) {
      std::cerr << "error: " << loaded.status().message() << "\n";
      return 2;
    }
    options = *loaded;
  }
  adit::backend::BackendConfig backend_config;
  if (!server_config.empty()) {
    auto loaded = adit::backend::LoadBackendConfig(server_config);
    if (!loaded.ok()) {
      std::cerr << "error: " << loaded.status().message() << "\n";
      return 2;
    }
    backend_config = *loaded;
  }
  if (print_config) {
    std::cout << adit::frontend::FrontendOptionsToJson(options);
    return 0;
  }
  nlohmann::ordered_json summary = nlohmann::ordered_json::array();
  for (size_t run = 0; run < logs.size() * (perturb ? 2 : 1); ++run) {
    const size_t i = perturb ? run / 2 : run;
    const bool perturbed = perturb && run % 2 == 1;
    std::string dataset = fs::path(logs[i]).filename().string();
    dataset = dataset.substr(0, dataset.find('.'));
    const auto t0 = Clock::now();
    absl::StatusOr<adit::core::CarmenLog> log;
    if (perturbed) {
      auto p = adit::core::PerturbCarmenLog(logs[i], perturbation);
      if (p.ok()) log = std::move(p->perturbed);
      else log = p.status();
    } else {
      log = adit::core::ReadCarmenLog(logs[i]);
    }
    if (!log.ok()) {
      std::cerr << "error: " << log.status().message() << "\n";
      return 1;
    }
    absl::StatusOr<std::vector<adit::core::Relation>> rel = std::vector<adit::core::Relation>{};
    if (!relations.empty()) rel = adit::core::ReadRelations(relations[i]);
    if (!rel.ok()) {
      std::cerr << "error: " << rel.status().message() << "\n";
      return 1;
    }
    const double read_s = std::chrono::duration<double>(Clock::now() - t0).count();
    adit::bench::PipelineOptions pipeline_options;
    pipeline_options.frontend = options;
    pipeline_options.loop_closure = !no_loop_closure;
    pipeline_options.loop_closure_options = backend_config.loop_closure;
    pipeline_options.map_builder = backend_config.map_builder;
    auto result = adit::bench::RunPipeline(log->scans, pipeline_options);
    if (!result.ok()) {
      std::cerr << "error: " << result.status().message() << "\n";
      return 1;
    }
    const double total_s = std::chrono::duration<double>(Clock::now() - t0).count();
    double t_min = 1e300, t_max = -1e300;
    for (const auto& s : log->scans) {
      t_min = std::min(t_min, s.time_s);
      t_max = std::max(t_max, s.time_s);
    }
    const double duration = log->scans.empty() ? 0 : t_max - t_min;
    const auto eval = adit::core::EvaluateRelations(result->trajectory, *rel);
    const auto local_eval = adit::core::EvaluateRelations(result->local_trajectory, *rel);
    // Relations between scans close in time (< 5 s) measure local accuracy alone.
    std::vector<adit::core::Relation> short_rel;
    for (const auto& r : *rel) {
      if (std::abs(r.t2_s - r.t1_s) < 5.0) short_rel.push_back(r);
    }
    const auto short_local = adit::core::EvaluateRelations(result->local_trajectory, short_rel);
    const auto short_eval = adit::core::EvaluateRelations(result->trajectory, short_rel);
    if (!trajectory_out.empty()) {
      const std::string name = trajectory_out + dataset + (perturbed ? "_perturbed" : "");
      (void)adit::core::WriteTrajectoryText(name + ".txt", result->trajectory);
      (void)adit::core::WriteTrajectoryText(name + "_frontend.txt", result->local_trajectory);
    }
    nlohmann::ordered_json j;
    j["dataset"] = dataset;
    j["odometry"] = perturbed ? "perturbed" : "plain";
    if (perturbed) {
      j["perturbation"] = {{"rot_bias_deg_per_m", perturbation.rot_bias_deg_per_m},
                           {"rot_noise_deg_per_m", perturbation.rot_noise_deg_per_m},
                           {"trans_scale", perturbation.trans_scale},
                           {"seed", perturbation.seed}};
    }
    j["scans"] = log->scans.size();
    j["trajectory_poses"] = result->trajectory.size();
    j["submaps"] = result->submaps;
    j["loop_closures"] = result->loop_closures;
    if (!relations.empty()) {
      j["pairs"] = eval.pairs;
      j["missing"] = eval.missing;
      j["trans_mean_m"] = eval.trans_mean_m;
      j["trans_std_m"] = eval.trans_std_m;
      j["rot_mean_deg"] = eval.rot_mean_deg;
      j["rot_std_deg"] = eval.rot_std_deg;
      j["trans_max_m"] = eval.trans_max_m;
      j["rot_max_deg"] = eval.rot_max_deg;
      j["frontend_trans_mean_m"] = local_eval.trans_mean_m;
      j["frontend_rot_mean_deg"] = local_eval.rot_mean_deg;
      j["short_pairs"] = short_eval.pairs;
      j["short_trans_mean_m"] = short_eval.trans_mean_m;
      j["short_rot_mean_deg"] = short_eval.rot_mean_deg;
      j["frontend_short_trans_mean_m"] = short_local.trans_mean_m;
      j["frontend_short_rot_mean_deg"] = short_local.rot_mean_deg;
      // Per time-gap bin: the whole pipeline, the front-end alone and the raw odometry (the
      // laser pose as logged), and the bins where the front-end alone is worse than odometry.
      std::vector<adit::core::TimedPose2> odometry;
      odometry.reserve(log->scans.size());
      for (const auto& s : log->scans) odometry.push_back({s.time_s, s.laser_pose});
      const auto odometry_eval = adit::core::EvaluateRelations(odometry, *rel);
      j["by_gap"] = adit::core::RelationsByGapToJson(eval);
      j["frontend_by_gap"] = adit::core::RelationsByGapToJson(local_eval);
      j["odometry_trans_mean_m"] = odometry_eval.trans_mean_m;
      j["odometry_rot_mean_deg"] = odometry_eval.rot_mean_deg;
      j["odometry_by_gap"] = adit::core::RelationsByGapToJson(odometry_eval);
      j["frontend_worse_than_odometry_bins"] =
          adit::core::WorseThanBaselineBins(local_eval, odometry_eval);
    }
    j["seconds_read"] = read_s;
    j["seconds_frontend"] = result->seconds_frontend;
    j["seconds_backend"] = result->seconds_backend;
    j["seconds_total"] = total_s;
    j["log_duration_s"] = duration;
    j["realtime_factor"] = total_s > 0 ? duration / total_s : 0;
    j["peak_rss_mb"] = adit::core::PeakRssMb();
    const auto& fs = result->frontend_stats;
    j["frontend"] = adit::frontend::LocalSlamStatsToJson(fs);
    j["proposals"] = result->proposals;
    const auto& ls = result->loop_closure_stats;
    j["backend"] = adit::backend::LoopClosureStatsToJson(ls);
    j["backend"]["seconds_optimize"] = result->seconds_optimize;
    j["backend"]["seconds_loop_closure"] = ls.seconds;
    j["data_association"] = adit::backend::AssociationStatsToJson(result->association);
    const int max_iterations =
        result->update_iterations.empty()
            ? 0
            : *std::max_element(result->update_iterations.begin(), result->update_iterations.end());
    j["updates"] = {{"count", result->update_seconds.size()},
                    {"p50_ms", 1e3 * Percentile(result->update_seconds, 0.5)},
                    {"p95_ms", 1e3 * Percentile(result->update_seconds, 0.95)},
                    {"max_ms", 1e3 * Percentile(result->update_seconds, 1.0)},
                    {"optimize_p50_ms", 1e3 * Percentile(result->update_optimize_seconds, 0.5)},
                    {"optimize_max_ms", 1e3 * Percentile(result->update_optimize_seconds, 1.0)},
                    {"max_iterations", max_iterations},
                    {"final_optimize_ms", 1e3 * result->seconds_final_optimize}};
    std::cout << j.dump() << std::endl;
    summary.push_back(j);
  }
  nlohmann::ordered_json out;
  out["results"] = summary;
  if (perturb && !relations.empty()) {
    // Perturbed / plain translational error per log (goal: within 20 %).
    nlohmann::ordered_json ratio = nlohmann::ordered_json::object();
    for (size_t k = 0; k + 1 < summary.size(); k += 2) {
      const double plain = summary[k]["trans_mean_m"].get<double>();
      ratio[summary[k]["dataset"].get<std::string>()] =
          plain > 0 ? summary[k + 1]["trans_mean_m"].get<double>() / plain : 0.0;
    }
    out["perturbed_over_plain_trans"] = ratio;
  }
  if (summary.size() > 1) std::cout << out.dump() << std::endl;
  return 0;
}
