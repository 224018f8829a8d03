// `adit eval relations --trajectory FILE --relations FILE [--baseline FILE]`: the Kümmerle et al.
// 2009 relations metric (core/relations.h) of a per-scan trajectory (`timestamp x y theta`, or
// TUM) against a benchmark's .relations file, overall and per time-gap bin (`by_gap`). With
// `--baseline` (e.g. the raw odometry of `adit log odometry`) that trajectory is evaluated the
// same way (`baseline`) and `worse_than_baseline_bins` lists the gap bins where the trajectory's
// mean translational or rotational error exceeds the baseline's. Prints one JSON object.
#include <string>

#include "absl/strings/str_cat.h"
#include "client/cli/cli.h"
#include "core/relations.h"
#include "core/relations_json.h"
#include "core/trajectory_io.h"

namespace adit::cli {
namespace {

struct EvalRelationsFlags {
  std::string trajectory;
  std::string relations;
  std::string baseline;
  double tolerance_s = 1e-3;
};

struct Evaluated {
  core::RelationsResult result;
  nlohmann::json json;
};

// Reads and evaluates one trajectory; the JSON holds every metric key of the output.
absl::StatusOr<Evaluated> EvaluateTrajectoryFile(const std::string& path,
                                                 const std::string& relations_path,
                                                 const std::vector<core::Relation>& relations,
                                                 double tolerance_s) {
  absl::StatusOr<std::vector<core::TimedPose2>> trajectory = core::ReadTrajectory(path);
  if (!trajectory.ok()) return trajectory.status();
  if (trajectory->empty()) return absl::InvalidArgumentError(absl::StrCat(path, ": no poses"));
  Evaluated e;
  e.result = core::EvaluateRelations(*trajectory, relations, {.time_tolerance_s = tolerance_s});
  const core::RelationsResult& r = e.result;
  if (r.pairs == 0) {
    return absl::FailedPreconditionError(absl::StrCat(
        path, ": no relation matched the trajectory (", r.missing, " relations, ",
        trajectory->size(), " poses): are the timestamps the log's ipc_timestamps?"));
  }
  nlohmann::json& out = e.json;
  out["trajectory"] = path;
  out["relations"] = relations_path;
  out["poses"] = trajectory->size();
  out.update(core::RelationsResultToJson(r));
  return e;
}

absl::Status RunEvalRelations(const EvalRelationsFlags& flags) {
  if (!(flags.tolerance_s >= 0)) return absl::InvalidArgumentError("--tolerance must be >= 0");
  absl::StatusOr<std::vector<core::Relation>> relations = core::ReadRelations(flags.relations);
  if (!relations.ok()) return relations.status();
  absl::StatusOr<Evaluated> main =
      EvaluateTrajectoryFile(flags.trajectory, flags.relations, *relations, flags.tolerance_s);
  if (!main.ok()) return main.status();
  nlohmann::json out = std::move(main->json);
  if (!flags.baseline.empty()) {
    absl::StatusOr<Evaluated> baseline =
        EvaluateTrajectoryFile(flags.baseline, flags.relations, *relations, flags.tolerance_s);
    if (!baseline.ok()) return baseline.status();
    // "No worse than the baseline in any time-gap bin".
    const std::vector<std::string> worse =
        core::WorseThanBaselineBins(main->result, baseline->result);
    out["baseline"] = std::move(baseline->json);
    out["worse_than_baseline_bins"] = worse;
  }
  PrintJsonResult(out);
  return absl::OkStatus();
}

ADIT_CLI_COMMAND([](CLI::App& root) {
  CLI::App* eval = Subcommand(root, "eval", "Evaluate results against benchmark ground truth");
  CLI::App* cmd = eval->add_subcommand(
      "relations",
      "Kümmerle et al. 2009 relations metric: mean/std of translational (m) and rotational (deg) "
      "errors of relative poses between scan timestamps, overall and per time gap (by_gap: "
      "lt_2s, lt_10s, lt_60s, ge_60s)");
  auto flags = std::make_shared<EvalRelationsFlags>();
  cmd->add_option("--trajectory", flags->trajectory,
                  "per-scan trajectory: 'timestamp x y theta' lines (or TUM, 8 columns)")
      ->required();
  cmd->add_option("--relations", flags->relations, "benchmark .relations file (t1 t2 x y z roll pitch yaw)")
      ->required();
  cmd->add_option("--tolerance", flags->tolerance_s,
                  "timestamp matching tolerance in seconds (nearest trajectory time)")
      ->capture_default_str();
  cmd->add_option("--baseline", flags->baseline,
                  "second trajectory evaluated the same way (e.g. the raw odometry of 'adit log "
                  "odometry'): adds 'baseline' and 'worse_than_baseline_bins' (time-gap bins where "
                  "the trajectory's mean error is above the baseline's)");
  SetRunner(cmd, [flags]() { return RunEvalRelations(*flags); });
});

}  // namespace
}  // namespace adit::cli
