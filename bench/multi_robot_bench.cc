// multi_robot_bench: one log cut into N parts (core/log_split.h: each re-based to its own
// odometry frame, so the robots' relative starts are unknown), the parts streamed concurrently
// by N robots (front-end + gRPC sink each) into one embedded map server (testing/multi_robot.h),
// against the same log as one robot through the same path. Per run: the merged trajectory's
// relations error (pairs across robots included), components at the end, time to join, wall
// time, the graph worker's queue and the process's resident memory over the run (sampled).
// Prints one JSON object per run and a summary line; --out also writes all of it.
// Usage: multi_robot_bench [--log LOG --relations REL]... [--parts 1,2,4] [--config FILE]
// Default: ../shared/data/carmen/{intel,aces,fr079} with parts 1,2 (intel also 4).
#include <filesystem>
#include <fstream>
#include <iostream>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "backend/backend_config.h"
#include "backend/stats_json.h"
#include "testing/multi_robot.h"
#include "core/process_memory.h"
#include "core/carmen_reader.h"
#include "core/log_split.h"
#include "core/relations.h"
#include "core/relations_json.h"
#include "testing/source_dir.h"

namespace {

namespace fs = std::filesystem;
using adit::bench::MultiRobotResult;

nlohmann::json ToJson(const MultiRobotResult& r, const adit::core::RelationsResult* rel) {
  nlohmann::json j;
  j["robots"] = r.robots;
  j["components"] = r.components;
  j["seconds_total"] = r.seconds_total;
  j["seconds_frontends"] = r.seconds_frontends;
  j["seconds_to_join"] = r.seconds_to_join;
  j["submaps"] = r.submaps;
  j["inter_robot_constraints"] = r.inter_robot_constraints;
  j["loop_closures"] = r.loop_closures;
  j["max_queue"] = r.max_queue;
  j["max_rss_mb"] = r.max_rss_mb;
  j["trajectory_poses"] = r.trajectory.size();
  j["inter_robot_waiting"] = r.inter_robot_waiting;
  j["loop_closure_search"] = adit::backend::LoopClosureStatsToJson(r.loop_closure);
  j["data_association"] = adit::backend::AssociationStatsToJson(r.association);
  if (rel != nullptr) {
    j["trans_mean_m"] = rel->trans_mean_m;
    j["rot_mean_deg"] = rel->rot_mean_deg;
    j["pairs"] = rel->pairs;
    j["missing"] = rel->missing;
    j["by_gap"] = adit::core::RelationsByGapToJson(*rel);
  }
  nlohmann::json samples = nlohmann::json::array();
  for (const auto& s : r.samples) samples.push_back({s.t_s, s.queue, s.rss_mb, s.components});
  j["samples_t_queue_rss_components"] = samples;
  return j;
}

}  // namespace

int main(int argc, char** argv) {
  adit::core::ReturnLargeAllocationsToSystem();  // as the server and `adit run` do
  CLI::App app{"Several robots with unknown relative starts through one map server"};
  std::vector<std::string> logs, relations;
  std::vector<int> parts_list;
  std::string config, out, work = (fs::temp_directory_path() / "adit_multi_robot_bench").string();
  double sample_s = 0.25;
  int overlap_scans = 0;
  app.add_option("--log", logs, "CARMEN log(s); default ../shared/data/carmen/{intel,aces,fr079}.clf.gz");
  app.add_option("--relations", relations, "relations file per log (same order)");
  app.add_option("--parts", parts_list, "robot counts to run (1 = the single-robot reference)")
      ->delimiter(',');
  app.add_option("--config", config, "server back-end JSON configuration (default: built-in)");
  app.add_option("--work", work, "scratch folder for the server's store")->capture_default_str();
  app.add_option("--sample-s", sample_s, "sampling period of queue and memory")->capture_default_str();
  app.add_option("--overlap-scans", overlap_scans, "scans shared by consecutive parts")
      ->capture_default_str();
  app.add_option("--out", out, "also write the JSON array of all runs here");
  CLI11_PARSE(app, argc, argv);

  const fs::path shared = fs::path(ADIT_SOURCE_DIR) / ".." / "shared" / "data" / "carmen";
  std::vector<std::vector<int>> parts_per_log;
  if (logs.empty()) {
    for (const char* name : {"intel", "aces", "fr079"}) {
      logs.push_back((shared / (std::string(name) + ".clf.gz")).string());
      relations.push_back((shared / (std::string(name) + ".relations")).string());
      parts_per_log.push_back(std::string(name) == "intel" ? std::vector<int>{1, 2, 4}
                                                           : std::vector<int>{1, 2});
    }
  }
  if (!parts_list.empty() || parts_per_log.empty()) {
    if (parts_list.empty()) parts_list = {1, 2};
    parts_per_log.assign(logs.size(), parts_list);
  }
  adit::bench::MultiRobotOptions options;
  options.sample_period_s = sample_s;
  if (!config.empty()) {
    auto loaded = adit::backend::LoadBackendConfig(config);
    if (!loaded.ok()) {
      std::cerr << loaded.status() << "\n";
      return 2;
    }
    options.backend = *loaded;
  }
  nlohmann::json all = nlohmann::json::array();
  for (size_t i = 0; i < logs.size(); ++i) {
    auto log = adit::core::ReadCarmenLog(logs[i]);
    if (!log.ok()) {
      std::cerr << log.status() << "\n";
      return 1;
    }
    std::vector<adit::core::Relation> rel;
    if (i < relations.size()) {
      auto read = adit::core::ReadRelations(relations[i]);
      if (!read.ok()) {
        std::cerr << read.status() << "\n";
        return 1;
      }
      rel = std::move(*read);
    }
    nlohmann::json single;
    for (int parts : parts_per_log[i]) {
      adit::core::LogSplitOptions split;
      split.parts = parts;
      split.overlap_scans = parts > 1 ? overlap_scans : 0;
      auto pieces = adit::core::SplitCarmenLog(*log, split);
      if (!pieces.ok()) {
        std::cerr << pieces.status() << "\n";
        return 1;
      }
      options.data_dir = (fs::path(work) / "store").string();
      std::cerr << logs[i] << ": " << parts << " robot(s)...\n";
      auto result = adit::bench::RunMultiRobot(*pieces, options);
      if (!result.ok()) {
        std::cerr << logs[i] << " in " << parts << ": " << result.status() << "\n";
        return 1;
      }
      adit::core::RelationsResult scored;
      if (!rel.empty()) scored = adit::core::EvaluateRelations(result->trajectory, rel);
      nlohmann::json j = ToJson(*result, rel.empty() ? nullptr : &scored);
      j["log"] = logs[i];
      j["parts"] = parts;
      j["overlap_scans"] = split.overlap_scans;
      if (parts == 1) single = j;
      if (parts > 1 && !single.is_null()) {
        if (!rel.empty()) {
          j["trans_error_vs_single"] = scored.trans_mean_m / single["trans_mean_m"].get<double>();
        }
        j["wall_vs_single"] = result->seconds_total / single["seconds_total"].get<double>();
      }
      nlohmann::json brief = j;
      brief.erase("samples_t_queue_rss_components");
      brief.erase("by_gap");
      std::cout << brief.dump() << std::endl;
      all.push_back(j);
    }
  }
  if (!out.empty()) {
    std::ofstream f(out);
    f << all.dump(1) << "\n";
  }
  return 0;
}
