// sim_bench: every built-in simulated world (sim/builtin_worlds.h) over seeds 1..N: the robot's
// run simulated (`adit sim run` defaults), written as a CARMEN log and read back with
// core::ReadCarmenLog (so the scans are exactly what `adit run` reads), mapped in process by the
// SLAM pipeline (testing/slam_pipeline.h: front-end + map builder with loop closure, default
// options as `adit run`), and scored against the simulator's ground truth with the aligned ATE
// and RPE of core/ate.h; the raw odometry is scored the same way as the baseline. Prints one JSON
// object per world (ATE mean ± std over the seeds) and a last line with all of them.
// Usage: sim_bench [--seeds N] [--world NAME]... [--duration-s T] [--keep DIR]
#include <chrono>
#include <cmath>
#include <filesystem>
#include <iostream>
#include <string>
#include <vector>

#include <unistd.h>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "testing/slam_pipeline.h"
#include "core/ate.h"
#include "core/carmen_reader.h"
#include "sim/builtin_worlds.h"
#include "sim/carmen_log_writer.h"
#include "sim/robot_simulator.h"

namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

struct MeanStd {
  double mean = 0, std = 0;
};

MeanStd Stats(const std::vector<double>& v) {
  MeanStd s;
  if (v.empty()) return s;
  for (double x : v) s.mean += x;
  s.mean /= double(v.size());
  for (double x : v) s.std += (x - s.mean) * (x - s.mean);
  s.std = v.size() > 1 ? std::sqrt(s.std / double(v.size() - 1)) : 0.0;
  return s;
}

nlohmann::json Json(const MeanStd& s) { return {{"mean", s.mean}, {"std", s.std}}; }

double Seconds(Clock::time_point since) {
  return std::chrono::duration<double>(Clock::now() - since).count();
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"SLAM accuracy on the simulated worlds against ground truth (ATE, prints JSON)"};
  int seeds = 3;
  std::vector<std::string> worlds;
  double duration_s = 0;
  std::string keep;
  app.add_option("--seeds", seeds, "seeds 1..N per world")->capture_default_str();
  app.add_option("--world", worlds, "world(s) to run (default: every built-in world)");
  app.add_option("--duration-s", duration_s, "cap each run at this many simulated seconds");
  app.add_option("--keep", keep, "write each run's log and truth to DIR/WORLD_SEED.clf(.truth)");
  CLI11_PARSE(app, argc, argv);
  if (worlds.empty()) {
    for (const auto& info : adit::sim::BuiltinWorlds()) worlds.push_back(info.name);
  }
  const fs::path dir = keep.empty() ? fs::temp_directory_path() / ("adit_sim_bench_" + std::to_string(getpid()))
                                    : fs::path(keep);
  fs::create_directories(dir);

  nlohmann::json summary = nlohmann::json::object();
  for (const std::string& name : worlds) {
    std::vector<double> ate, ate_odom, rpe_t, rpe_r, seconds, distance;
    nlohmann::json runs = nlohmann::json::array();
    for (int seed = 1; seed <= seeds; ++seed) {
      absl::StatusOr<adit::sim::SimWorld> world = adit::sim::MakeBuiltinWorld(name, uint64_t(seed));
      if (!world.ok()) {
        std::cerr << world.status() << "\n";
        return 1;
      }
      adit::sim::RobotSimulatorOptions options;
      options.SetSeed(uint64_t(seed));
      if (duration_s > 0) options.max_duration_s = duration_s;
      const auto sim_start = Clock::now();
      absl::StatusOr<adit::sim::SimulationResult> run =
          adit::sim::SimulateRun(world->world, world->start, world->route, options);
      if (!run.ok()) {
        std::cerr << name << " seed " << seed << ": " << run.status() << "\n";
        return 1;
      }
      const std::string log_path = (dir / (name + "_" + std::to_string(seed) + ".clf")).string();
      if (absl::Status s = adit::sim::WriteSimulatedLog(*run, log_path); !s.ok()) {
        std::cerr << s << "\n";
        return 1;
      }
      const double sim_seconds = Seconds(sim_start);
      absl::StatusOr<adit::core::CarmenLog> log = adit::core::ReadCarmenLog(log_path);
      if (!log.ok()) {
        std::cerr << log.status() << "\n";
        return 1;
      }
      const auto slam_start = Clock::now();
      absl::StatusOr<adit::bench::PipelineResult> slam =
          adit::bench::RunPipeline(log->scans, adit::bench::PipelineOptions{});
      if (!slam.ok()) {
        std::cerr << name << " seed " << seed << ": " << slam.status() << "\n";
        return 1;
      }
      const double slam_seconds = Seconds(slam_start);
      const std::vector<adit::core::TimedPose2> truth = adit::sim::LaserTruth(*run);
      std::vector<adit::core::TimedPose2> odometry;
      for (const auto& s : log->scans) odometry.push_back({s.time_s, s.laser_pose});
      absl::StatusOr<adit::core::AteResult> a = adit::core::EvaluateAte(slam->trajectory, truth);
      absl::StatusOr<adit::core::AteResult> o = adit::core::EvaluateAte(odometry, truth);
      if (!a.ok() || !o.ok()) {
        std::cerr << name << " seed " << seed << ": " << (a.ok() ? o.status() : a.status()) << "\n";
        return 1;
      }
      ate.push_back(a->rmse_m);
      ate_odom.push_back(o->rmse_m);
      rpe_t.push_back(a->rpe_trans_m);
      rpe_r.push_back(a->rpe_rot_deg);
      seconds.push_back(slam_seconds);
      distance.push_back(run->distance_m);
      runs.push_back({{"seed", seed}, {"scans", log->scans.size()}, {"distance_m", run->distance_m},
                      {"route_completed", run->route_completed}, {"ate_rmse_m", a->rmse_m},
                      {"ate_max_m", a->max_m}, {"odometry_ate_rmse_m", o->rmse_m},
                      {"rpe_trans_m", a->rpe_trans_m}, {"rpe_rot_deg", a->rpe_rot_deg},
                      {"submaps", slam->submaps}, {"loop_closures", slam->loop_closures},
                      {"seconds_sim", sim_seconds}, {"seconds_slam", slam_seconds},
                      {"real_time_factor", run->duration_s / slam_seconds}});
      if (keep.empty()) {
        fs::remove(log_path);
        fs::remove(log_path + ".truth");
      }
    }
    nlohmann::json result = {{"world", name},
                             {"seeds", seeds},
                             {"ate_rmse_m", Json(Stats(ate))},
                             {"odometry_ate_rmse_m", Json(Stats(ate_odom))},
                             {"rpe_trans_m", Json(Stats(rpe_t))},
                             {"rpe_rot_deg", Json(Stats(rpe_r))},
                             {"distance_m", Json(Stats(distance))},
                             {"seconds_slam", Json(Stats(seconds))},
                             {"runs", runs}};
    std::cout << result.dump() << std::endl;
    summary[name] = {{"ate_rmse_m", Json(Stats(ate))}, {"odometry_ate_rmse_m", Json(Stats(ate_odom))}};
  }
  if (keep.empty()) fs::remove_all(dir);
  std::cout << nlohmann::json{{"summary", summary}}.dump() << std::endl;
  return 0;
}
