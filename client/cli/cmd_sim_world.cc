// `adit sim world --from-log LOG --out W.yaml [--trajectory FILE] [--resolution-m R]`: a
// simulated world drawn from a laser log (sim/world_from_log.h): the scans at the log's own laser
// poses (a carmen-corrected log's poses are the corrected ones), or at the poses of FILE
// (`timestamp x y theta` or TUM, one laser pose per scan: `adit run`'s trajectory.txt, a
// simulator's LOG.truth), matched to the scans by timestamp in file order. Writes W.yaml and
// W.pgm (ROS map_server; 0 solid, 254 free) for `--world W.yaml`. Prints one JSON object: world,
// image, size_px, resolution_m, origin_m, scans, scans_without_pose, free_area_m2,
// poses_on_free, dropped_free_cells, start (the first laser pose, x y theta_deg).
#include <cmath>
#include <memory>
#include <numbers>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "client/cli/cli.h"
#include "core/carmen_reader.h"
#include "core/map_io.h"
#include "core/trajectory_io.h"
#include "sim/world_from_log.h"

namespace adit::cli {
namespace {

struct SimWorldFlags {
  std::string log;
  std::string trajectory;
  std::string out;
  sim::WorldFromScansOptions options;
};

// Pairs each trajectory entry with the scan of the same timestamp, both in file order (scans
// without an entry are left out: a mapper may skip some). An entry with no scan is an error.
absl::Status PosesFromTrajectory(const std::string& path, std::vector<core::LaserScan>* scans,
                                 std::vector<core::Pose2>* poses, int64_t* without_pose) {
  absl::StatusOr<std::vector<core::TimedPose2>> trajectory = core::ReadTrajectory(path);
  if (!trajectory.ok()) return trajectory.status();
  std::vector<core::LaserScan> kept;
  size_t i = 0;
  for (size_t j = 0; j < trajectory->size(); ++j) {
    const double t = (*trajectory)[j].time_s;
    const double tolerance = 1e-6 * std::max(1.0, std::abs(t));
    while (i < scans->size() && std::abs((*scans)[i].time_s - t) > tolerance) ++i;
    if (i == scans->size()) {
      return absl::InvalidArgumentError(absl::StrCat(
          path, ": pose ", j + 1, " (timestamp ", t,
          ") matches no later scan of the log: --trajectory must hold one laser pose per scan, "
          "in the log's order, with the scans' timestamps"));
    }
    kept.push_back(std::move((*scans)[i++]));
    poses->push_back((*trajectory)[j].pose);
  }
  *without_pose = int64_t(scans->size()) - int64_t(kept.size());
  *scans = std::move(kept);
  return absl::OkStatus();
}

absl::Status RunSimWorld(const SimWorldFlags& flags) {
  if (flags.out.size() < 6 || flags.out.substr(flags.out.size() - 5) != ".yaml") {
    return absl::InvalidArgumentError(absl::StrCat(
        "--out: expected a .yaml path (the image goes beside it), got '", flags.out, "'"));
  }
  absl::StatusOr<core::CarmenLog> log = core::ReadCarmenLog(flags.log);
  if (!log.ok()) return log.status();
  std::vector<core::LaserScan> scans = std::move(log->scans);
  std::vector<core::Pose2> poses;
  int64_t without_pose = 0;
  if (flags.trajectory.empty()) {
    for (const core::LaserScan& scan : scans) poses.push_back(scan.laser_pose);
  } else if (absl::Status s = PosesFromTrajectory(flags.trajectory, &scans, &poses, &without_pose);
             !s.ok()) {
    return s;
  }
  absl::StatusOr<sim::DrawnWorld> world = sim::DrawWorldFromScans(scans, poses, flags.options);
  if (!world.ok()) {
    return absl::Status(world.status().code(),
                        absl::StrCat(flags.log, ": ", world.status().message()));
  }
  if (absl::Status s = core::WriteRosMap(world->image, flags.out); !s.ok()) return s;
  nlohmann::json out;
  out["world"] = flags.out;
  out["image"] = flags.out.substr(0, flags.out.size() - 5) + ".pgm";
  out["size_px"] = {world->image.width, world->image.height};
  out["resolution_m"] = world->image.resolution_m;
  out["origin_m"] = {world->image.origin_m.x(), world->image.origin_m.y()};
  out["scans"] = world->scans;
  out["scans_without_pose"] = without_pose;
  out["free_area_m2"] = world->free_area_m2;
  out["poses_on_free"] = world->poses_on_free;
  out["dropped_free_cells"] = world->dropped_free_cells;
  const core::Pose2& start = poses.front();
  out["start"] = {start.x(), start.y(), start.theta() * 180.0 / std::numbers::pi};
  PrintJsonResult(out);
  return absl::OkStatus();
}

ADIT_CLI_COMMAND([](CLI::App& root) {
  CLI::App* sim = Subcommand(root, "sim", "Simulated worlds, robots and sensors");
  CLI::App* cmd = sim->add_subcommand(
      "world",
      "Draw a simulated world (ROS map YAML + PGM) from a laser log's scans at known poses: free "
      "where the log saw free space, solid elsewhere");
  auto f = std::make_shared<SimWorldFlags>();
  cmd->add_option("--from-log", f->log, "CARMEN log (plain or .gz)")->required();
  cmd->add_option("--trajectory", f->trajectory,
                  "laser poses per scan ('timestamp x y theta' or TUM; default: the log's own "
                  "poses, right for a corrected log)");
  cmd->add_option("--out", f->out, "world YAML to write (W.pgm beside it)")->required();
  cmd->add_option("--resolution-m", f->options.resolution_m, "cell size (m)")
      ->capture_default_str();
  cmd->add_option("--min-range-m", f->options.min_range_m, "readings shorter than this are dropped")
      ->capture_default_str();
  cmd->add_option("--opening-m", f->options.opening_m,
                  "free slivers narrower than about twice this are made solid (0: off)")
      ->capture_default_str();
  cmd->add_option("--path-clearance-m", f->options.path_clearance_m,
                  "the strip the robot drove along is free, this far each side (0: off)")
      ->capture_default_str();
  cmd->add_option("--free-below", f->options.free_below,
                  "a cell is free when its occupancy probability is below this")
      ->capture_default_str();
  SetRunner(cmd, [f]() { return RunSimWorld(*f); });
});

}  // namespace
}  // namespace adit::cli
