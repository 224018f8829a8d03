// `adit log odometry LOG --out FILE`: reads a CARMEN log (core/carmen_reader.h) and writes the
// raw-odometry per-scan trajectory (the logged laser pose of every front-laser scan, with the
// scan's own timestamp), the baseline for `adit eval relations`. Prints one JSON object with
// what the reader found (scans, odometry readings, warnings, max range, beams, field of view).
// `adit log perturb LOG --out OUT`: the same log with its odometry re-integrated with a heading
// bias, a translation scale and heading noise (core/odometry_perturb.h for the exact model);
// prints one JSON object with the parameters and the last scan's pose change.
// `adit log split LOG --parts N --out PREFIX [--overlap-scans K]`: the log cut into N consecutive
// parts, each re-based to start its own odometry at (0, 0, 0) (core/log_split.h), written as
// PREFIX0.clf.gz, PREFIX1.clf.gz, ...; prints one JSON object with each part's file, scans, first
// and last scan timestamps and the re-basing transform.
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <iostream>
#include <numbers>
#include <string>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "client/cli/cli.h"
#include "core/carmen_reader.h"
#include "core/log_split.h"
#include "core/odometry_perturb.h"
#include "core/trajectory_io.h"

namespace adit::cli {
namespace {

constexpr double kRadToDeg = 180.0 / std::numbers::pi;

struct LogOdometryFlags {
  std::string log;
  std::string out;
  bool strict = false;
  double max_range_m = 0;
};

absl::Status RunLogOdometry(const LogOdometryFlags& flags) {
  core::CarmenReaderOptions options;
  options.strict = flags.strict;
  options.max_range_m = flags.max_range_m;
  absl::StatusOr<core::CarmenLog> log = core::ReadCarmenLog(flags.log, options);
  if (!log.ok()) return log.status();
  for (const std::string& w : log->stats.warnings) std::cerr << "warning: " << w << "\n";
  if (log->stats.malformed > int64_t(log->stats.warnings.size())) {
    std::cerr << "warning: " << log->stats.malformed - int64_t(log->stats.warnings.size())
              << " more malformed lines\n";
  }
  if (log->scans.empty()) {
    return absl::InvalidArgumentError(absl::StrCat(flags.log, ": no front-laser scans (FLASER/ROBOTLASER1)"));
  }
  std::vector<core::TimedPose2> trajectory;
  trajectory.reserve(log->scans.size());
  for (const core::LaserScan& s : log->scans) trajectory.push_back({s.time_s, s.laser_pose});
  if (!flags.out.empty()) {
    const bool tum = absl::EndsWith(flags.out, ".tum") || absl::EndsWith(flags.out, ".tum.gz");
    absl::Status written = tum ? core::WriteTrajectoryTum(flags.out, trajectory)
                               : core::WriteTrajectoryText(flags.out, trajectory);
    if (!written.ok()) return written;
  }
  const core::LaserScan& first = log->scans.front();
  const size_t n = first.ranges_m.size();
  const size_t steps = n % 2 == 0 ? n : (n > 1 ? n - 1 : 1);
  int64_t backwards = 0;
  for (size_t i = 1; i < log->scans.size(); ++i) backwards += log->scans[i].time_s < log->scans[i - 1].time_s;

  nlohmann::json out;
  out["log"] = flags.log;
  if (!flags.out.empty()) out["out"] = flags.out;
  out["scans"] = log->scans.size();
  out["rear_scans"] = log->rear_scans.size();
  out["odometry"] = log->odometry.size();
  out["params"] = log->params.size();
  out["warnings"] = log->stats.malformed;
  out["warning_messages"] = log->stats.warnings;
  out["unknown_messages"] = log->stats.unknown_types;
  out["max_range_m"] = first.max_range_m;
  out["max_range_inferred"] = log->inferred_max_range_m > 0;
  out["beams"] = n;
  out["angle_min_deg"] = first.angle_min_rad * kRadToDeg;
  out["angle_increment_deg"] = first.angle_increment_rad * kRadToDeg;
  out["fov_deg"] = first.angle_increment_rad * double(steps) * kRadToDeg;
  out["timestamps_backwards"] = backwards;
  out["base_from_laser"] = {first.base_from_laser.x(), first.base_from_laser.y(),
                            first.base_from_laser.theta()};
  out["first_time_s"] = log->scans.front().time_s;
  out["last_time_s"] = log->scans.back().time_s;
  PrintJsonResult(out);
  return absl::OkStatus();
}

struct LogPerturbFlags {
  std::string log;
  std::string out;
  core::OdometryPerturbation perturbation;
};

absl::Status RunLogPerturb(const LogPerturbFlags& flags) {
  if (absl::Status s = flags.perturbation.Validate(); !s.ok()) return s;
  std::error_code ec;
  if (flags.out == flags.log || std::filesystem::equivalent(flags.log, flags.out, ec)) {
    return absl::InvalidArgumentError(absl::StrCat(flags.out, ": --out must not be the input log"));
  }
  absl::StatusOr<core::PerturbedCarmenLog> perturbed =
      core::PerturbCarmenLog(flags.log, flags.perturbation);
  if (!perturbed.ok()) return perturbed.status();
  if (absl::Status s = core::WritePerturbedCarmenLog(*perturbed, flags.out); !s.ok()) return s;
  const core::Pose2& before = perturbed->original.scans.back().laser_pose;
  const core::Pose2& after = perturbed->perturbed.scans.back().laser_pose;

  nlohmann::json out;
  out["log"] = flags.log;
  out["out"] = flags.out;
  out["scans"] = perturbed->perturbed.scans.size();
  out["rear_scans"] = perturbed->perturbed.rear_scans.size();
  out["odometry"] = perturbed->perturbed.odometry.size();
  out["rot_bias_deg_per_m"] = flags.perturbation.rot_bias_deg_per_m;
  out["trans_scale"] = flags.perturbation.trans_scale;
  out["rot_noise_deg_per_m"] = flags.perturbation.rot_noise_deg_per_m;
  out["seed"] = flags.perturbation.seed;
  out["distance_m"] = perturbed->distance_m;
  out["final_diff_m"] = (after.translation() - before.translation()).norm();
  out["final_diff_deg"] = std::abs(core::NormalizeAngle(after.theta() - before.theta())) * kRadToDeg;
  PrintJsonResult(out);
  return absl::OkStatus();
}

struct LogSplitFlags {
  std::string log;
  std::string out;
  core::LogSplitOptions options;
};

// [x, y, theta]; + 0.0 prints -0 as 0.
nlohmann::json PoseJson(const core::Pose2& pose) {
  return {pose.x() + 0.0, pose.y() + 0.0, pose.theta() + 0.0};
}

absl::Status RunLogSplit(const LogSplitFlags& flags) {
  absl::StatusOr<std::vector<core::SplitLogFile>> files =
      core::WriteSplitCarmenLog(flags.log, flags.options, flags.out);
  if (!files.ok()) return files.status();
  nlohmann::json parts = nlohmann::json::array();
  int64_t scans = 0;
  for (const core::SplitLogFile& f : *files) {
    nlohmann::json part;
    part["file"] = f.path;
    part["first_scan"] = f.range.first_scan;
    part["scans"] = f.range.scans;
    part["rear_scans"] = f.rear_scans;
    part["odometry"] = f.odometry;
    part["first_time_s"] = f.first_time_s;
    part["last_time_s"] = f.last_time_s;
    part["odom_from_part"] = PoseJson(f.odom_from_part);
    part["part_from_odom"] = PoseJson(f.odom_from_part.inverse());
    parts.push_back(std::move(part));
    scans = std::max(scans, f.range.first_scan + f.range.scans);
  }
  nlohmann::json out;
  out["log"] = flags.log;
  out["out"] = flags.out;
  out["scans"] = scans;
  out["overlap_scans"] = flags.options.overlap_scans;
  out["parts"] = std::move(parts);
  PrintJsonResult(out);
  return absl::OkStatus();
}

ADIT_CLI_COMMAND([](CLI::App& root) {
  CLI::App* log = Subcommand(root, "log", "Inspect and convert robot logs");
  CLI::App* cmd = log->add_subcommand(
      "odometry",
      "Write the raw-odometry per-scan trajectory of a CARMEN log (laser pose of each scan)");
  auto flags = std::make_shared<LogOdometryFlags>();
  cmd->add_option("log", flags->log, "CARMEN log (.clf/.log, plain or .gz)")->required();
  cmd->add_option("--out", flags->out,
                  "trajectory file: 'timestamp x y theta' per scan (TUM when it ends in .tum)");
  cmd->add_flag("--strict", flags->strict, "fail on the first malformed line instead of skipping it");
  cmd->add_option("--max-range", flags->max_range_m,
                  "laser max range in m (readings at/above are no-returns); default: message, "
                  "PARAM, or inferred from the log");
  SetRunner(cmd, [flags]() { return RunLogOdometry(*flags); });
});

ADIT_CLI_COMMAND([](CLI::App& root) {
  CLI::App* log = Subcommand(root, "log", "Inspect and convert robot logs");
  CLI::App* cmd = log->add_subcommand(
      "perturb",
      "Write a CARMEN log with perturbed odometry: each front-scan increment's translation scaled, "
      "its heading biased and noised per metre travelled (other records follow; only pose fields "
      "change)");
  auto flags = std::make_shared<LogPerturbFlags>();
  cmd->add_option("log", flags->log, "CARMEN log (.clf/.log, plain or .gz; read strictly)")->required();
  cmd->add_option("--out", flags->out, "perturbed CARMEN log (gzip when it ends in .gz)")->required();
  cmd->add_option("--rot-bias", flags->perturbation.rot_bias_deg_per_m,
                  "heading bias in deg per metre of each increment, counter-clockwise positive")
      ->default_val(0.0);
  cmd->add_option("--trans-scale", flags->perturbation.trans_scale,
                  "factor on each increment's translation (> 0)")
      ->default_val(1.0);
  cmd->add_option("--rot-noise", flags->perturbation.rot_noise_deg_per_m,
                  "zero-mean Gaussian heading noise: std of an increment = this (deg/m) x its "
                  "length in m")
      ->default_val(0.0);
  cmd->add_option("--seed", flags->perturbation.seed, "seed of the noise (std::mt19937_64)")
      ->default_val(0);
  SetRunner(cmd, [flags]() { return RunLogPerturb(*flags); });
});

ADIT_CLI_COMMAND([](CLI::App& root) {
  CLI::App* log = Subcommand(root, "log", "Inspect and convert robot logs");
  CLI::App* cmd = log->add_subcommand(
      "split",
      "Cut a CARMEN log into N consecutive parts of near-equal front-scan count, each re-based so "
      "its own odometry starts at (0, 0, 0) (robots with unknown relative starts); only pose "
      "fields change, timestamps are kept. Prints each part's file, scans, first/last scan time "
      "and odom_from_part (its first odometry pose in the log's frame; poses P became "
      "part_from_odom * P)");
  auto flags = std::make_shared<LogSplitFlags>();
  cmd->add_option("log", flags->log, "CARMEN log (.clf/.log, plain or .gz; read strictly)")->required();
  cmd->add_option("--parts", flags->options.parts, "number of parts (1 .. number of front scans)")
      ->required();
  cmd->add_option("--out", flags->out,
                  "prefix of the part files: part i is PREFIX<i> plus PREFIX's extension (.clf, "
                  ".log, .clf.gz, .log.gz, .gz), or plus .clf.gz when it has none; gzip when the "
                  "name ends in .gz (out/robot -> out/robot0.clf.gz, out/robot1.clf.gz, ...)")
      ->required();
  cmd->add_option("--overlap-scans", flags->options.overlap_scans,
                  "scans shared at each boundary: every part but the last also takes the next "
                  "part's first K scans (0 <= K < the shortest part)")
      ->default_val(0);
  SetRunner(cmd, [flags]() { return RunLogSplit(*flags); });
});

}  // namespace
}  // namespace adit::cli
