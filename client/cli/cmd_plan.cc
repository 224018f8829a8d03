// `adit plan`: a route for the robot (docs/design.md "The command-line contract").
//   adit plan --map MAP.yaml --from X,Y,TH --to X,Y[,TH] [--out PATH.png]   (offline, in process)
//   adit plan --server HOST:PORT --token T --robot NAME --to X,Y[,TH] | --ahead M [--from X,Y,TH]
//                                                                          (PlanRoute on a server)
// Prints one JSON object: found, length_m, cost, seconds, reason (when not found), path =
// [[x, y, theta], ...] (map frame), plus goal_radius_m, expansions, start_in_margin,
// goal_in_margin, escape_m and, offline, setup_seconds (map read, cost grid),
// cspace_build_seconds (the C-space tiles, built lazily where the search looks) and
// search_seconds (the search without those builds).
// --out draws the path (dark grey, start and end marked) on the map image as a PNG.
// Exit code 0 whether or not a route exists (the answer is the JSON); 1 on bad input.
#include <chrono>
#include <cmath>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "backend/planning/planner.h"
#include "client/cli/cli.h"
#include "client/cli/server_flags.h"
#include "client/map_client.h"
#include "core/map_io.h"

namespace adit::cli {
namespace {

namespace planning = backend::planning;

struct PlanFlags {
  std::string map;
  ServerFlags server;
  std::string robot;
  std::string from;
  std::string to;
  double ahead_m = 0;
  std::string out;
  int headings = 64;
  double length_m = planning::FootprintOptions{}.length_m;
  double width_m = planning::FootprintOptions{}.width_m;
  double clearance_m = planning::FootprintOptions{}.clearance_m;
};

// "X,Y" or "X,Y,TH" (metres, radians); `flag` names the flag in errors.
absl::StatusOr<std::vector<double>> ParseNumbers(const std::string& flag, const std::string& text,
                                                 bool theta_optional) {
  std::vector<std::string> parts = absl::StrSplit(text, ',');
  if (parts.size() != 3 && !(theta_optional && parts.size() == 2)) {
    return absl::InvalidArgumentError(absl::StrCat(
        flag, ": expected ", theta_optional ? "X,Y[,TH]" : "X,Y,TH", " (metres, radians), got '",
        text, "'"));
  }
  std::vector<double> values;
  for (const std::string& p : parts) {
    double v;
    if (!absl::SimpleAtod(p, &v) || !std::isfinite(v)) {
      return absl::InvalidArgumentError(absl::StrCat(flag, ": '", p, "' is not a finite number"));
    }
    values.push_back(v);
  }
  return values;
}

nlohmann::json PathJson(const std::vector<planning::PathPose>& path) {
  nlohmann::json out = nlohmann::json::array();
  for (const planning::PathPose& p : path) out.push_back({p.x_m, p.y_m, p.theta_rad});
  return out;
}

// Draws the path on `image` (value 96, 2 px wide; start and end as 5 px squares of 0 / 160).
void DrawPath(const std::vector<planning::PathPose>& path, core::MapImage* image) {
  auto plot = [&](double x, double y, int half, uint8_t value) {
    const int ix = int(std::floor((x - image->origin_m.x()) / image->resolution_m));
    const int iy = int(std::floor((y - image->origin_m.y()) / image->resolution_m));
    for (int dy = -half; dy <= half; ++dy) {
      for (int dx = -half; dx <= half; ++dx) {
        const int px = ix + dx, row = image->height - 1 - (iy + dy);
        if (px < 0 || row < 0 || px >= image->width || row >= image->height) continue;
        image->pixels[size_t(row) * image->width + px] = value;
      }
    }
  };
  for (size_t i = 1; i < path.size(); ++i) {
    const double len = std::hypot(path[i].x_m - path[i - 1].x_m, path[i].y_m - path[i - 1].y_m);
    const int n = std::max(1, int(std::ceil(len / (0.5 * image->resolution_m))));
    for (int j = 0; j <= n; ++j) {
      const double t = double(j) / n;
      plot(path[i - 1].x_m + t * (path[i].x_m - path[i - 1].x_m),
           path[i - 1].y_m + t * (path[i].y_m - path[i - 1].y_m), 1, 96);
    }
  }
  if (!path.empty()) {
    plot(path.front().x_m, path.front().y_m, 2, 0);
    plot(path.back().x_m, path.back().y_m, 2, 160);
  }
}

absl::Status RunOffline(const PlanFlags& flags, const std::vector<double>& from,
                        const std::vector<double>& to) {
  absl::StatusOr<core::MapImage> image = core::ReadRosMap(flags.map);
  if (!image.ok()) return image.status();
  if (flags.headings < 4 || flags.headings > 256) {
    return absl::InvalidArgumentError("--headings: must be in [4, 256]");
  }
  planning::FootprintOptions footprint;
  footprint.length_m = flags.length_m;
  footprint.width_m = flags.width_m;
  footprint.clearance_m = flags.clearance_m;
  if (absl::Status s = footprint.Validate(); !s.ok()) {
    return absl::InvalidArgumentError(absl::StrCat("footprint: ", std::string(s.message())));
  }
  const auto t0 = std::chrono::steady_clock::now();
  planning::CSpace cspace(footprint, flags.headings);
  cspace.Update(std::make_shared<planning::CostGrid>(planning::CostFromMapImage(*image)), 1);
  planning::Planner planner(&cspace, planning::PlannerOptions{});
  planning::PlanRequest request{core::Pose2(from[0], from[1], from[2]), {to[0], to[1]}, std::nullopt};
  if (to.size() == 3) request.goal_theta_rad = to[2];
  absl::StatusOr<planning::PlanResult> result = planner.Plan(request);
  if (!result.ok()) return result.status();
  const double total_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  nlohmann::json out;
  out["found"] = result->found;
  out["length_m"] = result->length_m;
  out["cost"] = result->cost;
  out["seconds"] = total_s;
  out["cspace_build_seconds"] = cspace.build_seconds();  // inside the plan, where it looked
  out["search_seconds"] = result->seconds - cspace.build_seconds();
  out["setup_seconds"] = total_s - result->seconds;  // map read, cost grid
  if (!result->found) out["reason"] = result->reason;
  out["start_in_margin"] = result->start_in_margin;
  out["goal_in_margin"] = result->goal_in_margin;
  out["escape_m"] = result->escape_m;
  out["goal_radius_m"] = result->goal_radius_m;
  out["expansions"] = result->expansions;
  out["tiles_built"] = cspace.tiles_built();
  out["path"] = PathJson(result->path);
  if (!flags.out.empty()) {
    core::MapImage drawn = *image;
    DrawPath(result->path, &drawn);
    if (absl::Status s = core::WritePng(drawn, flags.out); !s.ok()) return s;
    out["out"] = flags.out;
  }
  PrintJsonResult(out);
  return absl::OkStatus();
}

absl::Status RunRemote(const PlanFlags& flags, const std::optional<std::vector<double>>& from,
                       const std::vector<double>& to) {
  if (flags.robot.empty()) return absl::InvalidArgumentError("--robot: required with --server");
  absl::StatusOr<client::ClientOptions> options = ToClientOptions(flags.server);
  if (!options.ok()) return options.status();
  absl::StatusOr<std::unique_ptr<client::MapClient>> client = client::MapClient::Connect(*options);
  if (!client.ok()) return client.status();
  client::RouteQuery query;
  query.robot = flags.robot;
  if (from) query.start = core::Pose2((*from)[0], (*from)[1], (*from)[2]);
  if (flags.ahead_m > 0) {
    query.go_ahead_m = flags.ahead_m;
  } else {
    query.goal_x_m = to[0];
    query.goal_y_m = to[1];
    if (to.size() == 3) query.goal_theta_rad = to[2];
  }
  const auto t0 = std::chrono::steady_clock::now();
  absl::StatusOr<client::RouteResult> route = (*client)->PlanRoute(query);
  if (!route.ok()) {
    return absl::Status(route.status().code(), absl::StrCat("PlanRoute on ", flags.server.server, ": ",
                                                            std::string(route.status().message())));
  }
  nlohmann::json out;
  out["found"] = route->found;
  out["length_m"] = route->length_m;
  out["cost"] = route->cost;
  out["seconds"] = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  out["server_seconds"] = route->seconds;
  if (!route->found) out["reason"] = route->reason;
  out["goal_radius_m"] = route->goal_radius_m;
  out["version"] = route->version;
  out["start"] = {route->start.x(), route->start.y(), route->start.theta()};
  out["goal"] = {route->goal.x(), route->goal.y(), route->goal.theta()};
  nlohmann::json path = nlohmann::json::array();
  for (const core::Pose2& p : route->path) path.push_back({p.x(), p.y(), p.theta()});
  out["path"] = path;
  PrintJsonResult(out);
  return absl::OkStatus();
}

absl::Status RunPlan(const PlanFlags& flags) {
  if (flags.map.empty() == flags.server.server.empty()) {
    return absl::InvalidArgumentError("give exactly one of --map MAP.yaml or --server HOST:PORT");
  }
  if (!(flags.ahead_m >= 0) || !std::isfinite(flags.ahead_m)) {
    return absl::InvalidArgumentError("--ahead: must be a finite number >= 0");
  }
  if (flags.ahead_m > 0 && (!flags.to.empty() || !flags.map.empty())) {
    return absl::InvalidArgumentError("--ahead: only with --server, instead of --to");
  }
  if (flags.ahead_m == 0 && flags.to.empty()) return absl::InvalidArgumentError("--to: required");
  absl::StatusOr<std::vector<double>> to =
      flags.ahead_m > 0 ? std::vector<double>{0, 0} : ParseNumbers("--to", flags.to, true);
  if (!to.ok()) return to.status();
  std::optional<std::vector<double>> from;
  if (!flags.from.empty()) {
    absl::StatusOr<std::vector<double>> parsed = ParseNumbers("--from", flags.from, false);
    if (!parsed.ok()) return parsed.status();
    from = *parsed;
  }
  if (!flags.map.empty()) {
    if (!from) return absl::InvalidArgumentError("--from: required with --map");
    if (!flags.robot.empty()) return absl::InvalidArgumentError("--robot: only with --server");
    return RunOffline(flags, *from, *to);
  }
  if (!flags.out.empty()) return absl::InvalidArgumentError("--out: only with --map");
  return RunRemote(flags, from, *to);
}

ADIT_CLI_COMMAND([](CLI::App& root) {
  CLI::App* cmd = root.add_subcommand(
      "plan", "Plan a route: offline on a map_server map (--map), or PlanRoute on a server (--server)");
  auto flags = std::make_shared<PlanFlags>();
  cmd->add_option("--map", flags->map, "map_server YAML (as `adit run` writes) to plan on, offline");
  AddServerFlags(cmd, &flags->server, /*server_required=*/false);
  cmd->add_option("--robot", flags->robot, "with --server: the robot (start = its latest pose)");
  cmd->add_option("--from", flags->from,
                  "start X,Y,TH (metres, radians; write --from=-1,2,0 for negative values); "
                  "required with --map");
  cmd->add_option("--to", flags->to, "goal X,Y or X,Y,TH");
  cmd->add_option("--ahead", flags->ahead_m,
                  "with --server, instead of --to: go ahead this many metres along the line of the "
                  "robot's recent poses");
  cmd->add_option("--out", flags->out, "with --map: PNG of the map with the path drawn on it");
  cmd->add_option("--headings", flags->headings, "heading bins of the C-space (offline)")
      ->capture_default_str();
  cmd->add_option("--length", flags->length_m, "robot length, metres (offline)")->capture_default_str();
  cmd->add_option("--width", flags->width_m, "robot width, metres (offline)")->capture_default_str();
  cmd->add_option("--clearance", flags->clearance_m,
                  "kept free around the footprint, metres (offline)")
      ->capture_default_str();
  SetRunner(cmd, [flags]() { return RunPlan(*flags); });
});

}  // namespace
}  // namespace adit::cli
