// `adit eval relations --trajectory FILE --relations FILE [--baseline FILE]`: the Kümmerle et al.
// 2009 relations metric (core/relations.h) of a per-scan trajectory (`timestamp x y theta`, or
// TUM) against a benchmark's .relations file, overall and per time-gap bin (`by_gap`). With
// `--baseline` (e.g. the raw odometry of `adit log odometry`) that trajectory is evaluated the
// same way (`baseline`) and `worse_than_baseline_bins` lists the gap bins where the trajectory's
// mean translational or rotational error exceeds the baseline's. Prints one JSON object.
// `--trajectory` given more than once (several robots, each trajectory in the map frame of one
// merged map, e.g. the parts of `adit log split`): the trajectories are merged by timestamp into
// one before scoring, so relations between the poses of different robots count too; a timestamp
// already in an earlier-listed trajectory is dropped from later ones (`duplicate_times`), and
// `trajectory` is then the array of paths, with `poses_per_trajectory`.
// `adit eval ate --trajectory FILE --truth LOG.truth`: absolute trajectory error after a rigid
// alignment and the relative pose error (core/ate.h) against a simulator's ground truth, matched
// by timestamp. Prints one JSON object: rmse_m, mean_m, median_m, max_m, rpe_trans_m,
// rpe_rot_deg, matched, unmatched, rpe_pairs, alignment.
#include <algorithm>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "client/cli/cli.h"
#include "core/ate.h"
#include "core/relations.h"
#include "core/relations_json.h"
#include "core/trajectory_io.h"

namespace adit::cli {
namespace {

struct EvalRelationsFlags {
  std::vector<std::string> trajectories;
  std::string relations;
  std::string baseline;
  double tolerance_s = 1e-3;
};

struct Evaluated {
  core::RelationsResult result;
  nlohmann::json json;
};

// One trajectory file, or several merged by timestamp.
struct LoadedTrajectory {
  std::vector<core::TimedPose2> poses;
  std::vector<size_t> poses_per_file;
  int64_t duplicate_times = 0;  // poses dropped: their timestamp is in an earlier-listed file
};

absl::StatusOr<LoadedTrajectory> LoadTrajectories(const std::vector<std::string>& paths) {
  LoadedTrajectory loaded;
  std::vector<double> earlier_times;  // sorted: the timestamps of the files read so far
  for (const std::string& path : paths) {
    absl::StatusOr<std::vector<core::TimedPose2>> trajectory = core::ReadTrajectory(path);
    if (!trajectory.ok()) return trajectory.status();
    if (trajectory->empty()) return absl::InvalidArgumentError(absl::StrCat(path, ": no poses"));
    loaded.poses_per_file.push_back(trajectory->size());
    const size_t kept_before = loaded.poses.size();
    for (const core::TimedPose2& p : *trajectory) {
      if (std::binary_search(earlier_times.begin(), earlier_times.end(), p.time_s)) {
        ++loaded.duplicate_times;
        continue;
      }
      loaded.poses.push_back(p);
    }
    for (size_t i = kept_before; i < loaded.poses.size(); ++i) {
      earlier_times.push_back(loaded.poses[i].time_s);
    }
    std::sort(earlier_times.begin(), earlier_times.end());
  }
  // Merged by timestamp (stable: equal times within one file keep their order). One file is
  // left as it is (EvaluateRelations sorts its own index the same way).
  if (paths.size() > 1) {
    std::stable_sort(loaded.poses.begin(), loaded.poses.end(),
                     [](const core::TimedPose2& a, const core::TimedPose2& b) {
                       return a.time_s < b.time_s;
                     });
  }
  return loaded;
}

// Reads and evaluates one trajectory (several files: merged); the JSON holds every metric key of
// the output.
absl::StatusOr<Evaluated> EvaluateTrajectoryFiles(const std::vector<std::string>& paths,
                                                  const std::string& relations_path,
                                                  const std::vector<core::Relation>& relations,
                                                  double tolerance_s) {
  absl::StatusOr<LoadedTrajectory> trajectory = LoadTrajectories(paths);
  if (!trajectory.ok()) return trajectory.status();
  Evaluated e;
  e.result = core::EvaluateRelations(trajectory->poses, relations, {.time_tolerance_s = tolerance_s});
  const core::RelationsResult& r = e.result;
  if (r.pairs == 0) {
    return absl::FailedPreconditionError(absl::StrCat(
        absl::StrJoin(paths, ", "), ": no relation matched the trajectory (", r.missing,
        " relations, ", trajectory->poses.size(),
        " poses): are the timestamps the log's ipc_timestamps?"));
  }
  nlohmann::json& out = e.json;
  if (paths.size() == 1) {
    out["trajectory"] = paths.front();
  } else {
    out["trajectory"] = paths;
  }
  out["relations"] = relations_path;
  out["poses"] = trajectory->poses.size();
  if (paths.size() > 1) {
    out["poses_per_trajectory"] = trajectory->poses_per_file;
    out["duplicate_times"] = trajectory->duplicate_times;
  }
  out.update(core::RelationsResultToJson(r));
  return e;
}

absl::Status RunEvalRelations(const EvalRelationsFlags& flags) {
  if (!(flags.tolerance_s >= 0)) return absl::InvalidArgumentError("--tolerance must be >= 0");
  absl::StatusOr<std::vector<core::Relation>> relations = core::ReadRelations(flags.relations);
  if (!relations.ok()) return relations.status();
  absl::StatusOr<Evaluated> main =
      EvaluateTrajectoryFiles(flags.trajectories, flags.relations, *relations, flags.tolerance_s);
  if (!main.ok()) return main.status();
  nlohmann::json out = std::move(main->json);
  if (!flags.baseline.empty()) {
    absl::StatusOr<Evaluated> baseline =
        EvaluateTrajectoryFiles({flags.baseline}, flags.relations, *relations, flags.tolerance_s);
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
  cmd->add_option("--trajectory", flags->trajectories,
                  "per-scan trajectory: 'timestamp x y theta' lines (or TUM, 8 columns). Give it "
                  "more than once for several robots whose trajectories are in one map frame "
                  "(e.g. the parts of 'adit log split' in one merged map): they are merged by "
                  "timestamp and scored as one, pairs across robots included; a timestamp already "
                  "in an earlier-listed trajectory is dropped ('duplicate_times'), and the output's "
                  "'trajectory' is then the list of paths, with 'poses_per_trajectory'")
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

struct EvalAteFlags {
  std::string trajectory;
  std::string truth;
  core::AteOptions options;
};

absl::Status RunEvalAte(const EvalAteFlags& flags) {
  absl::StatusOr<std::vector<core::TimedPose2>> trajectory = core::ReadTrajectory(flags.trajectory);
  if (!trajectory.ok()) return trajectory.status();
  absl::StatusOr<std::vector<core::TimedPose2>> truth = core::ReadTrajectory(flags.truth);
  if (!truth.ok()) return truth.status();
  absl::StatusOr<core::AteResult> r = core::EvaluateAte(*trajectory, *truth, flags.options);
  if (!r.ok()) {
    return absl::Status(r.status().code(), absl::StrCat(flags.trajectory, " vs ", flags.truth, ": ",
                                                        r.status().message()));
  }
  nlohmann::json out;
  out["trajectory"] = flags.trajectory;
  out["truth"] = flags.truth;
  out["poses"] = trajectory->size();
  out["matched"] = r->matched;
  out["unmatched"] = r->unmatched;
  out["rmse_m"] = r->rmse_m;
  out["mean_m"] = r->mean_m;
  out["median_m"] = r->median_m;
  out["max_m"] = r->max_m;
  out["rpe_delta_s"] = flags.options.rpe_delta_s;
  out["rpe_pairs"] = r->rpe_pairs;
  out["rpe_trans_m"] = r->rpe_trans_m;
  out["rpe_rot_deg"] = r->rpe_rot_deg;
  const core::Pose2& a = r->truth_from_estimate;
  out["alignment"] = {a.x() + 0.0, a.y() + 0.0, a.theta() + 0.0};
  PrintJsonResult(out);
  return absl::OkStatus();
}

ADIT_CLI_COMMAND([](CLI::App& root) {
  CLI::App* eval = Subcommand(root, "eval", "Evaluate results against benchmark ground truth");
  CLI::App* cmd = eval->add_subcommand(
      "ate",
      "Absolute trajectory error (rmse_m, mean_m after a rigid SE(2) alignment) and relative pose "
      "error (rpe_trans_m, rpe_rot_deg) against ground truth, poses matched by timestamp");
  auto flags = std::make_shared<EvalAteFlags>();
  cmd->add_option("--trajectory", flags->trajectory,
                  "estimated per-scan trajectory: 'timestamp x y theta' lines (or TUM)")
      ->required();
  cmd->add_option("--truth", flags->truth, "ground truth, same format (e.g. LOG.truth of 'adit sim run')")
      ->required();
  cmd->add_option("--tolerance", flags->options.time_tolerance_s,
                  "timestamp matching tolerance in seconds (nearest truth time)")
      ->capture_default_str();
  cmd->add_option("--rpe-delta", flags->options.rpe_delta_s,
                  "RPE pose pairs at least this many seconds apart (0: consecutive poses)")
      ->capture_default_str();
  SetRunner(cmd, [flags]() { return RunEvalAte(*flags); });
});

}  // namespace
}  // namespace adit::cli
