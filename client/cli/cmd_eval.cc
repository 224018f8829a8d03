// `adit eval relations --trajectory FILE --relations FILE`: the Kümmerle et al. 2009 relations
// metric (core/relations.h) of a per-scan trajectory (`timestamp x y theta`, or TUM) against a
// benchmark's .relations file. Prints one JSON object.
#include <string>

#include "absl/strings/str_cat.h"
#include "client/cli/cli.h"
#include "core/relations.h"
#include "core/trajectory_io.h"

namespace adit::cli {
namespace {

struct EvalRelationsFlags {
  std::string trajectory;
  std::string relations;
  double tolerance_s = 1e-3;
};

absl::Status RunEvalRelations(const EvalRelationsFlags& flags) {
  absl::StatusOr<std::vector<core::TimedPose2>> trajectory = core::ReadTrajectory(flags.trajectory);
  if (!trajectory.ok()) return trajectory.status();
  absl::StatusOr<std::vector<core::Relation>> relations = core::ReadRelations(flags.relations);
  if (!relations.ok()) return relations.status();
  if (trajectory->empty()) {
    return absl::InvalidArgumentError(absl::StrCat(flags.trajectory, ": no poses"));
  }
  if (!(flags.tolerance_s >= 0)) return absl::InvalidArgumentError("--tolerance must be >= 0");
  const core::RelationsResult r =
      core::EvaluateRelations(*trajectory, *relations, {.time_tolerance_s = flags.tolerance_s});
  if (r.pairs == 0) {
    return absl::FailedPreconditionError(absl::StrCat(
        "no relation matched the trajectory (", r.missing, " relations, ", trajectory->size(),
        " poses): are the timestamps the log's ipc_timestamps?"));
  }
  nlohmann::json out;
  out["trajectory"] = flags.trajectory;
  out["relations"] = flags.relations;
  out["poses"] = trajectory->size();
  out["pairs"] = r.pairs;
  out["missing"] = r.missing;
  out["trans_mean_m"] = r.trans_mean_m;
  out["trans_std_m"] = r.trans_std_m;
  out["rot_mean_deg"] = r.rot_mean_deg;
  out["rot_std_deg"] = r.rot_std_deg;
  out["trans2_mean_m2"] = r.trans2_mean_m2;
  out["trans2_std_m2"] = r.trans2_std_m2;
  out["rot2_mean_deg2"] = r.rot2_mean_deg2;
  out["rot2_std_deg2"] = r.rot2_std_deg2;
  out["trans_max_m"] = r.trans_max_m;
  out["rot_max_deg"] = r.rot_max_deg;
  PrintJsonResult(out);
  return absl::OkStatus();
}

ADIT_CLI_COMMAND([](CLI::App& root) {
  CLI::App* eval = Subcommand(root, "eval", "Evaluate results against benchmark ground truth");
  CLI::App* cmd = eval->add_subcommand(
      "relations",
      "Kümmerle et al. 2009 relations metric: mean/std of translational (m) and rotational (deg) "
      "errors of relative poses between scan timestamps");
  auto flags = std::make_shared<EvalRelationsFlags>();
  cmd->add_option("--trajectory", flags->trajectory,
                  "per-scan trajectory: 'timestamp x y theta' lines (or TUM, 8 columns)")
      ->required();
  cmd->add_option("--relations", flags->relations, "benchmark .relations file (t1 t2 x y z roll pitch yaw)")
      ->required();
  cmd->add_option("--tolerance", flags->tolerance_s,
                  "timestamp matching tolerance in seconds (nearest trajectory time)")
      ->capture_default_str();
  SetRunner(cmd, [flags]() { return RunEvalRelations(*flags); });
});

}  // namespace
}  // namespace adit::cli
