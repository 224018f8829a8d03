// `adit trajectory get --server HOST:PORT [--robot NAME] --out FILE [--token T]`: writes
// per-scan poses of the server's current solution in the map frame, one line per scan:
// `timestamp x y theta` (trajectory.txt, core/trajectory_io.h), or TUM when FILE ends in .tum.
// With --robot: that robot's trajectory, in the frame of its component. Without: every robot of
// ONE component merged by timestamp (lines carry no robot name), namely the component
// `adit map get` draws without --robot (the most submaps, ties to the smallest robot id), so the
// trajectory file overlays that map. Poses of different components are in unrelated frames and
// are never written together. Prints one JSON object (robots, component, joined_with, poses,
// version, out).
#include <memory>
#include <string>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "client/cli/cli.h"
#include "client/cli/server_flags.h"
#include "client/map_client.h"
#include "core/trajectory_io.h"

namespace adit::cli {
namespace {

struct TrajectoryGetFlags {
  ServerFlags server;
  std::string robot;
  std::string out;
};

absl::Status RunTrajectoryGet(const TrajectoryGetFlags& flags) {
  absl::StatusOr<client::ClientOptions> options = ToClientOptions(flags.server);
  if (!options.ok()) return options.status();
  absl::StatusOr<std::unique_ptr<client::MapClient>> client = client::MapClient::Connect(*options);
  if (!client.ok()) return client.status();
  std::vector<std::string> request;
  if (!flags.robot.empty()) request.push_back(flags.robot);
  absl::StatusOr<client::TrajectoriesResult> result = (*client)->GetTrajectories(request);
  if (!result.ok()) {
    if (absl::IsNotFound(result.status()) && !flags.robot.empty()) {
      return absl::NotFoundError(absl::StrCat("--robot: the server ", flags.server.server,
                                              " has no robot '", flags.robot, "'"));
    }
    return absl::Status(result.status().code(),
                        absl::StrCat("GetTrajectories from ", flags.server.server, ": ",
                                     std::string(result.status().message())));
  }

  std::vector<std::string> robots;
  std::string component;
  std::vector<std::string> joined_with;
  std::vector<core::TimedPose2> poses;
  if (!flags.robot.empty()) {
    if (result->trajectories.size() != 1 || result->trajectories[0].robot != flags.robot) {
      return absl::DataLossError(absl::StrCat("GetTrajectories from ", flags.server.server,
                                              ": no trajectory of robot '", flags.robot, "'"));
    }
    const client::RobotTrajectory& t = result->trajectories[0];
    robots = {t.robot};
    component = t.component;
    joined_with = t.joined_with;
    poses = t.scan_poses;
    if (poses.empty()) {
      return absl::FailedPreconditionError(absl::StrCat(
          "robot '", flags.robot, "' has no scan in the server's graph yet (version ",
          result->version, ")"));
    }
  } else {
    component = client::LargestComponent(*result);
    if (component.empty()) {
      return absl::FailedPreconditionError(absl::StrCat(
          "the server has no trajectory yet (version ", result->version, "): no submaps yet?"));
    }
    client::ComponentTrajectory merged = client::MergeComponent(*result, component);
    robots = std::move(merged.robots);
    poses = std::move(merged.scan_poses);
  }

  const bool tum = absl::EndsWith(flags.out, ".tum") || absl::EndsWith(flags.out, ".tum.gz");
  absl::Status written = tum ? core::WriteTrajectoryTum(flags.out, poses)
                             : core::WriteTrajectoryText(flags.out, poses);
  if (!written.ok()) return written;

  nlohmann::json out;
  out["out"] = flags.out;
  out["format"] = tum ? "tum" : "text";
  out["robots"] = robots;
  out["component"] = component;
  if (!flags.robot.empty()) out["joined_with"] = joined_with;
  out["poses"] = poses.size();
  out["version"] = result->version;
  PrintJsonResult(out);
  return absl::OkStatus();
}

ADIT_CLI_COMMAND([](CLI::App& root) {
  CLI::App* trajectory = Subcommand(root, "trajectory", "Optimised trajectories of a running server");
  CLI::App* cmd = trajectory->add_subcommand(
      "get",
      "Write per-scan poses in the map frame: one robot's (--robot), or every robot of the "
      "component `adit map get` draws, merged by timestamp");
  auto flags = std::make_shared<TrajectoryGetFlags>();
  AddServerFlags(cmd, &flags->server);
  cmd->add_option("--robot", flags->robot,
                  "only this robot (default: every robot of the component with the most submaps)");
  cmd->add_option("--out", flags->out,
                  "trajectory file: 'timestamp x y theta' per scan (TUM when it ends in .tum; "
                  ".gz = gzip)")
      ->required();
  SetRunner(cmd, [flags]() { return RunTrajectoryGet(*flags); });
});

}  // namespace
}  // namespace adit::cli
