// join_bench: are robots joined in the right place, on buildings the join rule was not tuned on?
// For each log of a folder of corrected CARMEN logs (default ../shared/data/carmen-corrected:
// each FLASER pose is the corrected pose, the ground truth) × odometry perturbation (the model of
// `adit log perturb`, core/odometry_perturb.h: σ deg/m of heading noise, with a heading bias of
// σ/2 deg/m and a translation scale of 1 + σ/100; σ = 0 is the logged odometry, i.e. the
// corrected poses themselves) × seed × start shift (the first shift·n scans dropped) × robot
// count K × overlap (scans shared at each cut, as a fraction of a part), the log is cut into K
// consecutive parts (core/log_split.h, each re-based to its own odometry frame) and run through
// testing/multi_robot.h's RunRobotsInterleaved: deterministic, the parts' submaps into one map
// builder round-robin (as K robots at the same pace into a worker that keeps up). The same scans
// through one robot are the reference. Scans are re-timed to their index in the log (some logs'
// timestamps are relative or rounded to 6 digits), which is also how they are matched to truth.
// Per run: components; for every pair of robots in one component the join's error
// (testing/join_score.h: the relative poses of the pairs of their poses within 10 m of each
// other in truth against the truth's, or the rigid fits when they never meet; wrong when
// > 0.5 m or > 2°); the round (the later robot's submaps) at
// which each robot joined robot 0; each robot's ATE and, when all are in one component, the
// merged ATE against the single robot's. One JSON object per run on stdout, a summary line at the
// end (stderr: progress); --out writes all runs and the summary.
// Usage: join_bench [--logs aces,intel] [--robots 2,3] [--noise 0,1] [--seeds 1] [--overlaps 0]
//                   [--shifts 0] [--config FILE] [--out FILE]
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <optional>
#include <algorithm>
#include <chrono>
#include <string>
#include <tuple>
#include <vector>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "backend/backend_config.h"
#include "backend/stats_json.h"
#include "core/ate.h"
#include "core/carmen_reader.h"
#include "core/log_split.h"
#include "core/odometry_perturb.h"
#include "core/process_memory.h"
#include "testing/join_score.h"
#include "testing/multi_robot.h"
#include "testing/source_dir.h"

namespace {

namespace fs = std::filesystem;
using adit::core::CarmenLog;
using adit::core::TimedPose2;

constexpr const char* kLogs[] = {"acapulco",     "aces",           "belgioioso",        "csail",
                                 "edmonton",     "fhw",            "freiburg-079",      "freiburg-101",
                                 "freiburg-campus", "infinite-corridor", "intel",    "orebro",
                                 "seattle"};

// The log's scans only (the front-end reads nothing else), re-timed to their index, from scan
// `first` on; the truth of every scan (its laser pose in `truth_log`) by the same times.
CarmenLog ScansFrom(const CarmenLog& log, int64_t first) {
  CarmenLog out;
  out.params = log.params;
  for (size_t i = size_t(first); i < log.scans.size(); ++i) {
    out.scans.push_back(log.scans[i]);
    out.scans.back().time_s = double(i);
    out.scan_lines.push_back(i < log.scan_lines.size() ? log.scan_lines[i] : int64_t(i + 1));
  }
  return out;
}

std::vector<TimedPose2> Truth(const CarmenLog& truth_log) {
  std::vector<TimedPose2> truth;
  for (size_t i = 0; i < truth_log.scans.size(); ++i) truth.push_back({double(i), truth_log.scans[i].laser_pose});
  return truth;
}

struct Run {
  adit::bench::InterleavedResult result;
  std::vector<adit::core::AteResult> ate;  // per robot (rmse 0 and matched 0 when it failed)
};

absl::StatusOr<Run> RunAndScore(const std::vector<CarmenLog>& parts, const std::vector<TimedPose2>& truth,
                                const adit::backend::BackendConfig& backend) {
  auto result = adit::bench::RunRobotsInterleaved(parts, adit::frontend::FrontendOptions{}, backend);
  if (!result.ok()) return result.status();
  Run run{std::move(*result), {}};
  for (const auto& t : run.result.trajectories) {
    auto ate = adit::core::EvaluateAte(t, truth);
    run.ate.push_back(ate.ok() ? *ate : adit::core::AteResult{});
  }
  return run;
}

// A robot's estimated poses with their truth (by time), at most max_poses of them (evenly).
adit::bench::ScoredTrajectory Scored(const std::vector<TimedPose2>& estimate, const std::vector<TimedPose2>& truth,
                                     size_t max_poses = 1500) {
  adit::bench::ScoredTrajectory s;
  const size_t stride = std::max<size_t>(1, (estimate.size() + max_poses - 1) / max_poses);
  for (size_t i = 0; i < estimate.size(); i += stride) {
    const auto index = size_t(std::lround(estimate[i].time_s));
    if (index >= truth.size()) continue;
    s.estimate.push_back(estimate[i].pose);
    s.truth.push_back(truth[index].pose);
  }
  return s;
}

struct Summary {
  int64_t runs = 0, pairs = 0, joined_pairs = 0, wrong_pairs = 0, runs_one_component = 0;
  int64_t runs_with_wrong = 0;
  double ratio_sum = 0;
  int64_t ratio_n = 0;
  double join_fraction_sum = 0;  // of the later robot's submaps, over joined robots
  int64_t join_fraction_n = 0;
  nlohmann::json ToJson() const {
    return {{"runs", runs},
            {"robot_pairs", pairs},
            {"joined_pairs", joined_pairs},
            {"wrong_joins", wrong_pairs},
            {"join_rate", pairs > 0 ? double(joined_pairs) / double(pairs) : 0.0},
            {"runs_one_component", runs_one_component},
            {"runs_with_wrong_join", runs_with_wrong},
            {"mean_merged_vs_single_ate", ratio_n > 0 ? ratio_sum / double(ratio_n) : 0.0},
            {"mean_join_fraction_of_later_robot", join_fraction_n > 0 ? join_fraction_sum / double(join_fraction_n) : 0.0}};
  }
};

// The pairs, joins and errors of one K-robot run into `j` and `summary`.
void ScorePairs(const Run& run, const std::vector<TimedPose2>& truth, double single_ate, nlohmann::json* j,
                Summary* summary) {
  const auto& r = run.result;
  const size_t k = r.trajectories.size();
  nlohmann::json pairs = nlohmann::json::array();
  bool wrong_in_run = false;
  for (size_t a = 0; a < k; ++a) {
    for (size_t b = a + 1; b < k; ++b) {
      nlohmann::json pair{{"a", a}, {"b", b}};
      const bool joined = r.snapshot->SameFrame(int32_t(a), int32_t(b)) && run.ate[a].matched > 1 &&
                          run.ate[b].matched > 1;
      pair["joined"] = joined;
      ++summary->pairs;
      if (joined) {
        const adit::bench::JoinError e =
            adit::bench::ScoreJoin(Scored(r.trajectories[a], truth), Scored(r.trajectories[b], truth));
        const bool wrong = adit::bench::IsWrongJoin(e);
        pair["trans_m"] = e.trans_m;
        pair["rot_deg"] = e.rot_deg;
        pair["near_pairs"] = e.pairs;
        pair["wrong"] = wrong;
        ++summary->joined_pairs;
        if (wrong) ++summary->wrong_pairs;
        wrong_in_run = wrong_in_run || wrong;
      }
      pairs.push_back(pair);
    }
  }
  (*j)["pairs"] = pairs;
  summary->runs_with_wrong += wrong_in_run ? 1 : 0;
  nlohmann::json fractions = nlohmann::json::array();
  for (size_t b = 1; b < k; ++b) {
    const double f = r.joined_round[b] < 0 || r.submaps[b] == 0
                         ? -1.0
                         : double(std::min(r.joined_round[b], r.submaps[b])) / double(r.submaps[b]);
    fractions.push_back(f);
    if (f >= 0) {
      summary->join_fraction_sum += f;
      ++summary->join_fraction_n;
    }
  }
  (*j)["join_fraction_of_later_robot"] = fractions;
  std::vector<TimedPose2> merged;
  for (const auto& t : r.trajectories) merged.insert(merged.end(), t.begin(), t.end());
  const bool one = r.snapshot->robot_component.size() == k &&
                   std::all_of(r.snapshot->robot_component.begin(), r.snapshot->robot_component.end(),
                               [&](const auto& e) { return e.second == r.snapshot->ComponentOf(0); });
  j->operator[]("one_component") = one;
  if (one) {
    ++summary->runs_one_component;
    std::stable_sort(merged.begin(), merged.end(),
                     [](const TimedPose2& x, const TimedPose2& y) { return x.time_s < y.time_s; });
    auto ate = adit::core::EvaluateAte(merged, truth, {.time_tolerance_s = 1e-3, .rpe_delta_s = 0});
    if (ate.ok()) {
      (*j)["merged_ate_m"] = ate->rmse_m;
      if (single_ate > 0) {
        (*j)["merged_vs_single_ate"] = ate->rmse_m / single_ate;
        summary->ratio_sum += ate->rmse_m / single_ate;
        ++summary->ratio_n;
      }
    }
  }
}

}  // namespace

int main(int argc, char** argv) {
  adit::core::ReturnLargeAllocationsToSystem();
  CLI::App app{"Are robots cut from one log joined in the right place?"};
  std::string data = (fs::path(ADIT_SOURCE_DIR) / ".." / "shared" / "data" / "carmen-corrected").string();
  std::vector<std::string> logs(std::begin(kLogs), std::end(kLogs));
  std::vector<int> robots{2, 3, 4};
  std::vector<double> noise{0, 1}, overlaps{0}, shifts{0};
  std::vector<uint64_t> seeds{1};
  std::string config, out;
  app.add_option("--data", data, "folder of <log>-corrected.log.gz")->capture_default_str();
  app.add_option("--logs", logs, "log names")->delimiter(',')->capture_default_str();
  app.add_option("--robots", robots, "robot counts K")->delimiter(',')->capture_default_str();
  app.add_option("--noise", noise, "perturbation strengths σ (deg/m; 0 = logged odometry)")
      ->delimiter(',')->capture_default_str();
  app.add_option("--seeds", seeds, "perturbation seeds (for σ > 0)")->delimiter(',')->capture_default_str();
  app.add_option("--overlaps", overlaps, "scans shared at each cut, fraction of a part")
      ->delimiter(',')->capture_default_str();
  app.add_option("--shifts", shifts, "scans dropped at the start, fraction of the log")
      ->delimiter(',')->capture_default_str();
  app.add_option("--config", config, "back-end JSON configuration (default: built-in)");
  app.add_option("--out", out, "also write {runs, summary} here");
  CLI11_PARSE(app, argc, argv);
  adit::backend::BackendConfig backend;
  if (!config.empty()) {
    auto loaded = adit::backend::LoadBackendConfig(config);
    if (!loaded.ok()) {
      std::cerr << loaded.status() << "\n";
      return 2;
    }
    backend = *loaded;
  }
  Summary summary;
  nlohmann::json all = nlohmann::json::array();
  for (const std::string& name : logs) {
    const std::string path = (fs::path(data) / (name + "-corrected.log.gz")).string();
    for (double sigma : noise) {
      for (uint64_t seed : seeds) {
        if (sigma == 0 && seed != seeds.front()) continue;  // no noise: the seed changes nothing
        adit::core::OdometryPerturbation perturbation{sigma / 2, 1 + sigma / 100, sigma, seed};
        auto perturbed = adit::core::PerturbCarmenLog(path, perturbation);
        if (!perturbed.ok()) {
          std::cerr << perturbed.status() << "\n";
          return 1;
        }
        const int64_t n = int64_t(perturbed->perturbed.scans.size());
        for (double shift : shifts) {
          std::optional<Run> single;
          for (int k : robots) {
            const int64_t first = int64_t(std::lround(shift * double(n)));
            const CarmenLog input = ScansFrom(perturbed->perturbed, first);
            const std::vector<TimedPose2> truth = Truth(perturbed->original);
            if (!single) {
              std::cerr << name << " σ=" << sigma << " seed " << seed << " shift " << shift << ": 1 robot\n";
              auto one = RunAndScore({input}, truth, backend);
              if (!one.ok()) {
                std::cerr << name << ": " << one.status() << "\n";
                return 1;
              }
              single = std::move(*one);
            }
            for (double overlap : overlaps) {
              adit::core::LogSplitOptions split{k, int(std::lround(overlap * double(n - first) / double(k)))};
              auto parts = adit::core::SplitCarmenLog(input, split);
              if (!parts.ok()) {
                std::cerr << name << ": " << parts.status() << "\n";
                return 1;
              }
              std::cerr << name << " σ=" << sigma << " seed " << seed << " shift " << shift << ": " << k
                        << " robots, overlap " << split.overlap_scans << "\n";
              const auto t0 = std::chrono::steady_clock::now();
              auto run = RunAndScore(*parts, truth, backend);
              if (!run.ok()) {
                std::cerr << name << ": " << run.status() << "\n";
                return 1;
              }
              nlohmann::json j{{"log", name},          {"noise_deg_per_m", sigma},
                               {"seed", seed},         {"shift", shift},
                               {"first_scan", first},  {"robots", k},
                               {"overlap_scans", split.overlap_scans},
                               {"submaps", run->result.submaps},
                               {"single_ate_m", single->ate[0].rmse_m}};
              nlohmann::json ates = nlohmann::json::array();
              for (const auto& a : run->ate) ates.push_back(a.rmse_m);
              j["robot_ate_m"] = ates;
              ++summary.runs;
              ScorePairs(*run, truth, single->ate[0].rmse_m, &j, &summary);
              j["seconds"] = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
              j["loop_closure_search"] = adit::backend::LoopClosureStatsToJson(run->result.loop_closure);
              j["data_association"] = adit::backend::AssociationStatsToJson(run->result.snapshot->stats.association);
              std::cout << j.dump() << std::endl;
              all.push_back(j);
            }
          }
        }
      }
    }
  }
  nlohmann::json s = summary.ToJson();
  std::cout << nlohmann::json{{"summary", s}}.dump() << std::endl;
  if (!out.empty()) {
    std::ofstream f(out);
    f << nlohmann::json{{"runs", all}, {"summary", s}}.dump(1) << "\n";
  }
  return 0;
}
