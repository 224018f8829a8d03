// adit demo: the main job on the bundled data — `adit run` on the Intel Research Lab log
// (data/intel.clf.gz) through an embedded map server, then `adit eval relations` against its
// ground-truth relations; prints a short human-readable summary and writes out/demo/.
#include <cstdio>
#include <filesystem>

#include "absl/strings/str_cat.h"
#include "client/cli/cli.h"
#include "client/cli/run_pipeline.h"
#include "core/line_reader.h"
#include "core/relations.h"
#include "core/trajectory_io.h"

namespace adit::cli {
namespace {

// The bundled data: next to the working directory (a checkout) or the source tree it was built from.
std::string FindBundled(const std::string& relative) {
  for (const std::string& root : {std::string("."), std::string(ADIT_SOURCE_DIR)}) {
    const std::filesystem::path p = std::filesystem::path(root) / relative;
    if (std::filesystem::exists(p)) return p.string();
  }
  return relative;
}

struct DemoOptions {
  RunOptions run;
  std::string relations_path;
};

ADIT_CLI_COMMAND([](CLI::App& root) {
  auto options = std::make_shared<DemoOptions>();
  options->run.out_dir = "out/demo";
  options->run.robot = "intel";
  CLI::App* cmd = root.add_subcommand(
      "demo", "Map the bundled Intel Research Lab log through an embedded server, score it against "
              "the ground-truth relations and write out/demo/");
  cmd->add_option("--log", options->run.log_path, "log to map (default: bundled data/intel.clf.gz)");
  cmd->add_option("--relations", options->relations_path,
                  "ground-truth relations (default: bundled data/intel.relations)");
  cmd->add_option("--out", options->run.out_dir, "output folder")->capture_default_str();
  cmd->add_option("--config", options->run.config_path, "front-end JSON configuration");
  cmd->add_option("--server-config", options->run.server_config_path,
                  "back-end JSON configuration of the embedded server");
  SetRunner(cmd, [options]() -> absl::Status {
    DemoOptions o = *options;
    if (o.run.log_path.empty()) o.run.log_path = FindBundled("data/intel.clf.gz");
    if (o.relations_path.empty()) o.relations_path = FindBundled("data/intel.relations");
    std::fprintf(stderr, "adit demo: mapping %s (front-end scan matching -> gRPC -> embedded map server)\n",
                 o.run.log_path.c_str());
    auto report = RunLog(o.run);
    if (!report.ok()) return report.status();
    const std::string trajectory_path = (std::filesystem::path(o.run.out_dir) / "trajectory.txt").string();
    auto trajectory = core::ReadTrajectoryText(trajectory_path);
    if (!trajectory.ok()) return trajectory.status();
    auto relations = core::ReadRelations(o.relations_path);
    if (!relations.ok()) return relations.status();
    const core::RelationsResult r = core::EvaluateRelations(*trajectory, *relations);
    nlohmann::json result = *report;
    result["relations"] = {{"pairs", r.pairs}, {"missing", r.missing},
                           {"trans_mean_m", r.trans_mean_m}, {"trans_std_m", r.trans_std_m},
                           {"rot_mean_deg", r.rot_mean_deg}, {"rot_std_deg", r.rot_std_deg}};
    if (absl::Status s = core::WriteFileAtomically(
            (std::filesystem::path(o.run.out_dir) / "report.json").string(), DumpJson(result, 2) + "\n");
        !s.ok()) {
      return s;
    }
    const double secs = result["seconds_total"].get<double>();
    std::printf("adit demo: %lld scans -> %lld submaps, %lld loop closures, in %.1f s (%.0fx real time, peak %.0f MB)\n",
                (long long)result["scans"].get<int64_t>(), (long long)result["submaps"].get<int64_t>(),
                (long long)result["loop_closures"].get<int64_t>(), secs,
                result["realtime_factor"].get<double>(), result["peak_rss_mb"].get<double>());
    std::printf("accuracy (Kümmerle et al. 2009 relations, %lld pairs, %lld missing): "
                "translation %.4f ± %.4f m, rotation %.3f ± %.3f deg\n",
                (long long)r.pairs, (long long)r.missing, r.trans_mean_m, r.trans_std_m,
                r.rot_mean_deg, r.rot_std_deg);
    std::printf("  (Cartographer, ICRA 2016 Table II, intel: 0.0229 m, 0.453 deg)\n");
    std::printf("wrote %s/: map.png, map.pgm + map.yaml, trajectory.txt, trajectory.tum, graph.g2o, report.json\n",
                o.run.out_dir.c_str());
    PrintJsonResult(result);
    return absl::OkStatus();
  });
});

}  // namespace
}  // namespace adit::cli
