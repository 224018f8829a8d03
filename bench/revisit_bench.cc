// revisit_bench: are the revisits after long traversals closed (issue 28, item 3)? Each log runs
// through the in-process pipeline (testing/slam_pipeline.h: front-end, map builder with the
// loop-closure search, final optimisation), and testing/revisit_score.h scores the final graph:
// the revisits (a submap within --near-m of an earlier one, at least --min-path-m of travel
// after it), how many the graph closed (an active loop closure between them or near
// neighbours), as single submaps and as events (runs of consecutive revisits), and the loop
// closures that are off the truth or rejected. Truth: the corrected logs of --data (default
// ../shared/data/carmen-corrected; --logs names them; each FLASER pose is the corrected pose,
// scans re-timed to their index as in join_bench) give per-scan truth, which also gives the
// ATE (core/ate.h); a raw log given with --log LOG --relations REL (e.g. intel, aces, fr079)
// gives its revisits through the relations, whose path is measured along the estimate, and
// the relations error (no per-scan truth: wrong closures are not judged). One JSON object per
// log on stdout (and --out), a summary at the end; stderr: progress.
// Usage: revisit_bench [--data DIR] [--logs aces,seattle] [--log L --relations R]...
//                      [--config FILE] [--server-config FILE] [--near-m 3] [--min-path-m 100]
//                      [--list] [--out FILE]
#include <algorithm>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "backend/backend_config.h"
#include "backend/stats_json.h"
#include "core/ate.h"
#include "core/carmen_reader.h"
#include "core/process_memory.h"
#include "core/relations.h"
#include "frontend/frontend_options.h"
#include "testing/revisit_score.h"
#include "testing/slam_pipeline.h"
#include "testing/source_dir.h"

namespace {

namespace fs = std::filesystem;
using adit::core::TimedPose2;

struct Input {
  std::string name, log, relations;  // relations empty: per-scan truth from the log
};

nlohmann::json RevisitList(const adit::bench::RevisitScore& s) {
  nlohmann::json list = nlohmann::json::array();
  for (const auto& r : s.revisits) {
    nlohmann::json earlier = nlohmann::json::array();
    for (const auto& e : r.earlier) earlier.push_back(e.index);
    list.push_back({{"later", r.later.index}, {"earlier", earlier}, {"closed", r.closed}});
  }
  return list;
}

absl::StatusOr<nlohmann::json> RunOne(const Input& in, const adit::bench::PipelineOptions& pipeline,
                                      const adit::bench::RevisitOptions& options, bool list) {
  const auto t0 = std::chrono::steady_clock::now();
  auto log = adit::core::ReadCarmenLog(in.log);
  if (!log.ok()) return log.status();
  std::vector<TimedPose2> truth;
  std::vector<adit::core::Relation> relations;
  if (in.relations.empty()) {
    for (size_t i = 0; i < log->scans.size(); ++i) {
      log->scans[i].time_s = double(i);  // some corrected logs' times are relative or rounded
      truth.push_back({double(i), log->scans[i].laser_pose});
    }
  } else {
    auto r = adit::core::ReadRelations(in.relations);
    if (!r.ok()) return r.status();
    relations = std::move(*r);
  }
  auto result = adit::bench::RunPipeline(log->scans, pipeline);
  if (!result.ok()) return result.status();
  const auto& snapshot = *result->snapshot;
  const std::vector<adit::bench::RevisitPair> pairs =
      in.relations.empty() ? adit::bench::RevisitsFromTruth(snapshot, truth, options)
                           : adit::bench::RevisitsFromRelations(snapshot, relations, result->trajectory, options);
  const adit::bench::RevisitScore s = adit::bench::ScoreRevisits(snapshot, pairs, truth, options);
  nlohmann::json j{{"dataset", in.name},
                   {"truth", in.relations.empty() ? "corrected poses" : "relations"},
                   {"scans", log->scans.size()},
                   {"submaps", result->submaps},
                   {"revisits", s.revisits.size()},
                   {"revisits_closed", s.closed},
                   {"revisits_closed_fraction", s.closed_fraction()},
                   {"events", s.events},
                   {"events_closed", s.events_closed},
                   {"loop_closures", s.loop_closures},
                   {"rejected_loop_closures", s.rejected_loop_closures},
                   {"loop_closure_search", adit::backend::LoopClosureStatsToJson(result->loop_closure_stats)}};
  if (s.wrong_loop_closures >= 0) j["wrong_loop_closures"] = s.wrong_loop_closures;
  if (in.relations.empty()) {
    auto ate = adit::core::EvaluateAte(result->trajectory, truth);
    auto local = adit::core::EvaluateAte(result->local_trajectory, truth);
    if (ate.ok()) j["ate_m"] = ate->rmse_m;
    if (local.ok()) j["frontend_ate_m"] = local->rmse_m;
  } else {
    const auto eval = adit::core::EvaluateRelations(result->trajectory, relations);
    j["relations_trans_m"] = eval.trans_mean_m;
    j["relations_rot_deg"] = eval.rot_mean_deg;
  }
  j["seconds"] = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (list) j["list"] = RevisitList(s);
  return j;
}

template <typename T>
bool Load(const std::string& path, T* out, absl::StatusOr<T> (*loader)(const std::string&)) {
  if (path.empty()) return true;
  auto loaded = loader(path);
  if (!loaded.ok()) {
    std::cerr << "error: " << loaded.status().message() << "\n";
    return false;
  }
  *out = *loaded;
  return true;
}

}  // namespace

int main(int argc, char** argv) {
  adit::core::ReturnLargeAllocationsToSystem();
  CLI::App app{"Are the revisits after long traversals closed?"};
  std::string data = (fs::path(ADIT_SOURCE_DIR) / ".." / "shared" / "data" / "carmen-corrected").string();
  std::vector<std::string> names, logs, relations;
  std::string config, server_config, out;
  adit::bench::RevisitOptions options;
  bool list = false;
  app.add_option("--data", data, "folder of NAME-corrected.log.gz");
  app.add_option("--logs", names, "corrected logs by name (aces,seattle,...)")->delimiter(',');
  app.add_option("--log", logs, "raw CARMEN log, with --relations");
  app.add_option("--relations", relations, "relations file per --log (same order)");
  app.add_option("--config", config, "front-end JSON config");
  app.add_option("--server-config", server_config, "back-end JSON config (map_builder + loop_closure)");
  app.add_option("--near-m", options.near_m, "a revisit: within this distance")->capture_default_str();
  app.add_option("--min-path-m", options.min_path_m, "... after this much travel")->capture_default_str();
  app.add_flag("--list", list, "list every revisit and whether it was closed");
  app.add_option("--out", out, "also write the JSON lines here");
  CLI11_PARSE(app, argc, argv);
  if (relations.size() != logs.size()) {
    std::cerr << "error: --relations: give one per --log\n";
    return 2;
  }
  adit::bench::PipelineOptions pipeline;
  adit::backend::BackendConfig backend;
  if (!Load(config, &pipeline.frontend, &adit::frontend::LoadFrontendOptions) ||
      !Load(server_config, &backend, &adit::backend::LoadBackendConfig)) {
    return 2;
  }
  pipeline.loop_closure_options = backend.loop_closure;
  pipeline.map_builder = backend.map_builder;
  std::vector<Input> inputs;
  for (const auto& n : names) inputs.push_back({n, (fs::path(data) / (n + "-corrected.log.gz")).string(), ""});
  for (size_t i = 0; i < logs.size(); ++i) {
    std::string n = fs::path(logs[i]).filename().string();
    inputs.push_back({n.substr(0, n.find('.')), logs[i], relations[i]});
  }
  std::ofstream file;
  if (!out.empty()) file.open(out);
  int64_t revisits = 0, closed = 0, events = 0, events_closed = 0, wrong = 0, rejected = 0;
  for (const Input& in : inputs) {
    std::cerr << in.name << "...\n";
    auto j = RunOne(in, pipeline, options, list);
    if (!j.ok()) {
      std::cerr << "error: " << in.name << ": " << j.status().message() << "\n";
      return 1;
    }
    revisits += (*j)["revisits"].get<int64_t>();
    closed += (*j)["revisits_closed"].get<int64_t>();
    events += (*j)["events"].get<int64_t>();
    events_closed += (*j)["events_closed"].get<int64_t>();
    rejected += (*j)["rejected_loop_closures"].get<int64_t>();
    if (j->contains("wrong_loop_closures")) wrong += (*j)["wrong_loop_closures"].get<int64_t>();
    std::cout << j->dump() << std::endl;
    if (file) file << j->dump() << "\n";
  }
  const nlohmann::json summary{{"summary", true},
                               {"logs", inputs.size()},
                               {"revisits", revisits},
                               {"revisits_closed", closed},
                               {"revisits_closed_fraction", revisits > 0 ? double(closed) / double(revisits) : 1.0},
                               {"events", events},
                               {"events_closed", events_closed},
                               {"wrong_loop_closures", wrong},
                               {"rejected_loop_closures", rejected}};
  std::cout << summary.dump() << std::endl;
  if (file) file << summary.dump() << "\n";
  return 0;
}
