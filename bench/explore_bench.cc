// explore_bench: seed 001's experiments (issue 24) in the simulator, each run a full closed
// exploration loop (sim::RunExploration: RBPF, frontier explorer, planner, follower).
//   --experiment fig7: corridor_loop (the Sieg-Hall-like world), seeds S..S+N−1, each run once
//     frontier-only and once with active loop closing (--stop te); per strategy the mean
//     relative-distance error along the trajectory (ExploreResult::relative_error_m, seed 001
//     §V-C) with its 95 % confidence interval (Student's t over the seeds), the ATE, the path
//     length and their ratio (active / frontier). PNG: the two means with their intervals.
//   --experiment nested: nested_loops, active loop closing with the constant-threshold stop and
//     with the H(t_e) stop over the seeds; a run succeeds when its relative-distance error is
//     below --success-m (the outer loop mapped correctly: a corridor mapped twice or bent makes
//     the error of the pairs across it metres); success counts, and each run's map as a PNG.
// Writes OUT/<experiment>.json (every run and the summary) and OUT/<experiment>.png; prints the
// summary as the last line. Runs are sequential, the filter single-threaded (the 2-core VM).
// Usage: explore_bench --experiment fig7|nested [--seeds N] [--first-seed S] [--particles P]
//        [--time-limit-s T] [--threshold M2] [--success-m E] --out DIR
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "bench/plot_canvas.h"
#include "core/map_io.h"
#include "sim/builtin_worlds.h"
#include "sim/explore_run.h"

namespace {

namespace fs = std::filesystem;
using adit::exploration::LoopStopRule;

struct Flags {
  std::string experiment;
  int seeds = 3;
  int first_seed = 1;
  int particles = 30;
  double time_limit_s = 1800;
  double threshold_m2 = adit::exploration::LoopClosingOptions().threshold_m2;
  double success_m = 0.3;
  std::string out;
};

// Student's t quantile t_{0.975, df} (df 1..30; the normal's 1.96 beyond).
double T975(int df) {
  static const double kT[30] = {12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262,
                                2.228,  2.201, 2.179, 2.160, 2.145, 2.131, 2.120, 2.110, 2.101,
                                2.093,  2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056, 2.052,
                                2.048,  2.045, 2.042};
  return df >= 1 && df <= 30 ? kT[df - 1] : 1.96;
}

// Mean and the half-width of its 95 % confidence interval.
nlohmann::json MeanCi(const std::vector<double>& v) {
  double mean = 0, var = 0;
  for (double x : v) mean += x;
  mean /= std::max<size_t>(1, v.size());
  for (double x : v) var += (x - mean) * (x - mean);
  const double sd = v.size() > 1 ? std::sqrt(var / double(v.size() - 1)) : 0;
  const double half = v.size() > 1 ? T975(int(v.size()) - 1) * sd / std::sqrt(double(v.size())) : 0;
  return {{"mean", mean}, {"sd", sd}, {"ci95", {mean - half, mean + half}}, {"n", v.size()}};
}

struct Run {
  nlohmann::json json;
  adit::sim::ExploreResult result;
};

Run RunOne(const Flags& f, const std::string& world_name, int seed, bool active,
           LoopStopRule rule) {
  absl::StatusOr<adit::sim::SimWorld> world = adit::sim::MakeBuiltinWorld(world_name, seed);
  if (!world.ok()) throw std::runtime_error(std::string(world.status().message()));
  adit::sim::ExploreOptions o;
  o.robot.SetSeed(uint64_t(seed));
  o.rbpf.filter.particles = f.particles;
  o.rbpf.filter.seed = seed;
  o.rbpf.filter.threads = 1;
  o.time_limit_s = f.time_limit_s;
  o.active = active;
  o.loop.stop = rule;
  o.loop.threshold_m2 = f.threshold_m2;
  o.loop.robot_radius_m = o.explorer.frontiers.robot_radius_m;
  absl::StatusOr<adit::sim::ExploreResult> r = adit::sim::RunExploration(world->world, world->start, o);
  if (!r.ok()) throw std::runtime_error(std::string(r.status().message()));
  Run run;
  run.json = {{"world", world_name},
              {"seed", seed},
              {"strategy", active ? "active" : "frontier"},
              {"stop_rule", active ? adit::exploration::ToString(rule) : ""},
              {"relative_error_m", r->relative_error_m},
              {"ate_m", r->ate_m},
              {"path_length_m", r->path_length_m},
              {"coverage", r->coverage},
              {"stopped", r->stopped},
              {"sim_time_s", r->sim_time_s},
              {"wall_s", r->wall_s},
              {"oscillations", r->oscillations},
              {"resamplings", r->resamplings},
              {"loop_closings", r->loop_closings.size()},
              {"loop_opportunities", r->loop_opportunities}};
  nlohmann::json closings = nlohmann::json::array();
  for (const auto& c : r->loop_closings) {
    closings.push_back({{"start_s", c.start_s}, {"end_s", c.end_s}, {"rounds", c.rounds},
                        {"h_start_m2", c.h_start}, {"h_entry_last_m2", c.h_entry_last},
                        {"h_end_m2", c.h_end}, {"reason", c.reason}});
  }
  run.json["closings"] = closings;
  std::cerr << run.json.dump() << "\n";
  run.result = std::move(*r);
  return run;
}

// Two bars (means) with 95 % whiskers, on a 0 .. ymax axis; labels are the means in mm.
void WriteBars(const std::vector<nlohmann::json>& stats, const std::string& path) {
  adit::bench::Canvas c(360, 300);
  double ymax = 1e-6;
  for (const auto& s : stats) ymax = std::max(ymax, s["ci95"][1].get<double>() * 1.1);
  const int base = 270, top = 20;
  auto y_of = [&](double v) { return base - int((base - top) * v / ymax); };
  c.Line(30, base, 340, base, 0), c.Line(30, base, 30, top, 0);
  for (size_t i = 0; i < stats.size(); ++i) {
    const int x0 = 70 + int(i) * 140, x1 = x0 + 80, xm = (x0 + x1) / 2;
    const int y = y_of(stats[i]["mean"].get<double>());
    for (int x = x0; x <= x1; ++x) c.Line(x, base, x, y, i == 0 ? 90 : 170);
    const int lo = y_of(stats[i]["ci95"][0].get<double>()), hi = y_of(stats[i]["ci95"][1].get<double>());
    c.Line(xm, lo, xm, hi, 0), c.Line(xm - 10, lo, xm + 10, lo, 0), c.Line(xm - 10, hi, xm + 10, hi, 0);
    c.Text(x0, base + 10, std::to_string(int(std::lround(1000 * stats[i]["mean"].get<double>()))));
  }
  if (absl::Status s = adit::core::WritePng(c.image(), path); !s.ok())
    throw std::runtime_error(std::string(s.message()));
}

nlohmann::json Fig7(const Flags& f) {
  std::vector<nlohmann::json> runs;
  std::vector<double> err[2], ate[2], path[2];
  for (int seed = f.first_seed; seed < f.first_seed + f.seeds; ++seed) {
    for (int active = 0; active < 2; ++active) {
      Run r = RunOne(f, "corridor_loop", seed, active == 1, LoopStopRule::kEntryUncertainty);
      err[active].push_back(r.result.relative_error_m);
      ate[active].push_back(r.result.ate_m);
      path[active].push_back(r.result.path_length_m);
      runs.push_back(r.json);
    }
  }
  nlohmann::json summary;
  const char* names[2] = {"frontier", "active"};
  for (int k = 0; k < 2; ++k) {
    summary[names[k]] = {{"relative_error_m", MeanCi(err[k])}, {"ate_m", MeanCi(ate[k])},
                         {"path_length_m", MeanCi(path[k])}};
  }
  const double pf = summary["frontier"]["path_length_m"]["mean"], pa = summary["active"]["path_length_m"]["mean"];
  summary["path_ratio"] = pf > 0 ? pa / pf : 0;
  summary["cis_overlap"] = !(summary["active"]["relative_error_m"]["ci95"][1].get<double>() <
                                 summary["frontier"]["relative_error_m"]["ci95"][0].get<double>() ||
                             summary["frontier"]["relative_error_m"]["ci95"][1].get<double>() <
                                 summary["active"]["relative_error_m"]["ci95"][0].get<double>());
  WriteBars({summary["frontier"]["relative_error_m"], summary["active"]["relative_error_m"]},
            (fs::path(f.out) / "fig7.png").string());
  return {{"experiment", "fig7"}, {"world", "corridor_loop"}, {"summary", summary}, {"runs", runs}};
}

nlohmann::json Nested(const Flags& f) {
  std::vector<nlohmann::json> runs;
  const LoopStopRule rules[2] = {LoopStopRule::kThreshold, LoopStopRule::kEntryUncertainty};
  int success[2] = {0, 0}, total[2] = {0, 0};
  std::vector<double> err[2];
  // Seed by seed, both rules (a bench cut short still compares the rules on the same seeds).
  for (int seed = f.first_seed; seed < f.first_seed + f.seeds; ++seed) {
    for (int k = 0; k < 2; ++k) {
      Run r = RunOne(f, "nested_loops", seed, true, rules[k]);
      const bool ok = r.result.relative_error_m < f.success_m;
      r.json["success"] = ok;
      success[k] += ok, ++total[k];
      err[k].push_back(r.result.relative_error_m);
      const std::string png = (fs::path(f.out) / ("nested_" + std::string(ToString(rules[k])) +
                                                  "_" + std::to_string(seed) + ".png")).string();
      if (absl::Status s = adit::core::WritePng(adit::core::RenderMap(r.result.map), png); !s.ok())
        throw std::runtime_error(std::string(s.message()));
      runs.push_back(r.json);
    }
  }
  nlohmann::json summary;
  for (int k = 0; k < 2; ++k) {
    summary[ToString(rules[k])] = {{"success", success[k]}, {"runs", total[k]},
                                   {"relative_error_m", MeanCi(err[k])}};
  }
  summary["success_below_m"] = f.success_m;
  WriteBars({summary["threshold"]["relative_error_m"], summary["te"]["relative_error_m"]},
            (fs::path(f.out) / "nested.png").string());
  return {{"experiment", "nested"}, {"world", "nested_loops"}, {"summary", summary}, {"runs", runs}};
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"seed 001's exploration experiments: active loop closing against frontier-only"};
  Flags f;
  app.add_option("--experiment", f.experiment, "fig7 | nested")->required();
  app.add_option("--seeds", f.seeds, "runs per strategy / stop rule")->capture_default_str();
  app.add_option("--first-seed", f.first_seed)->capture_default_str();
  app.add_option("--particles", f.particles)->capture_default_str();
  app.add_option("--time-limit-s", f.time_limit_s, "simulated seconds per run")->capture_default_str();
  app.add_option("--threshold", f.threshold_m2, "H(t) threshold, m²")->capture_default_str();
  app.add_option("--success-m", f.success_m, "nested: relative-distance error of a success")
      ->capture_default_str();
  app.add_option("--out", f.out)->required();
  CLI11_PARSE(app, argc, argv);
  try {
    fs::create_directories(f.out);
    nlohmann::json j;
    if (f.experiment == "fig7") {
      j = Fig7(f);
    } else if (f.experiment == "nested") {
      j = Nested(f);
    } else {
      std::cerr << "--experiment: expected fig7 or nested, got '" << f.experiment << "'\n";
      return 2;
    }
    j["particles"] = f.particles, j["time_limit_s"] = f.time_limit_s, j["seeds"] = f.seeds;
    j["first_seed"] = f.first_seed, j["threshold_m2"] = f.threshold_m2;
    std::ofstream((fs::path(f.out) / (f.experiment + ".json")).string()) << j.dump(2) << "\n";
    nlohmann::json line = j;
    line.erase("runs");
    std::cout << line.dump() << std::endl;
  } catch (const std::exception& e) {
    std::cerr << "explore_bench: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
