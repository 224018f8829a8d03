// `adit map get --server HOST:PORT --token T --out FILE.png|FILE.pgm [--resolution M]
// [--robot NAME] [--region X0,Y0,X1,Y1]`: fetches the server's current global map as an image
// (ROS map_server values: 0 occupied, 254 free, 205 unknown) and writes it; for .pgm also the
// map_server YAML beside it (same stem). The map is one component of the graph (robots sharing
// a map frame): --robot's, else the one with the most submaps; the JSON object it prints names
// the component and the robots drawn.
#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <memory>
#include <string>
#include <vector>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "client/cli/cli.h"
#include "client/cli/server_flags.h"
#include "client/map_client.h"
#include "core/map_io.h"

namespace adit::cli {
namespace {

struct MapGetFlags {
  ServerFlags server;
  std::string out;
  double resolution_m = 0;
  std::string robot;
  std::string region;
};

bool EndsWith(const std::string& s, const std::string& suffix) {
  if (s.size() < suffix.size()) return false;
  std::string tail = s.substr(s.size() - suffix.size());
  std::transform(tail.begin(), tail.end(), tail.begin(), [](unsigned char c) { return std::tolower(c); });
  return tail == suffix;
}

absl::StatusOr<client::Region> ParseRegion(const std::string& text) {
  std::vector<std::string> parts = absl::StrSplit(text, ',');
  double v[4];
  if (parts.size() != 4) {
    return absl::InvalidArgumentError(
        absl::StrCat("--region: expected X0,Y0,X1,Y1 (metres), got '", text, "'"));
  }
  for (int i = 0; i < 4; ++i) {
    if (!absl::SimpleAtod(parts[i], &v[i]) || !std::isfinite(v[i])) {
      return absl::InvalidArgumentError(
          absl::StrCat("--region: '", parts[i], "' is not a finite number"));
    }
  }
  client::Region region{std::min(v[0], v[2]), std::min(v[1], v[3]), std::max(v[0], v[2]),
                        std::max(v[1], v[3])};
  if (region.min_x_m == region.max_x_m || region.min_y_m == region.max_y_m) {
    return absl::InvalidArgumentError("--region: the box has zero area");
  }
  return region;
}

absl::Status WriteBytesAtomically(const std::string& path, const std::string& bytes) {
  const std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) return absl::PermissionDeniedError(absl::StrCat("cannot write ", tmp));
    out.write(bytes.data(), std::streamsize(bytes.size()));
    out.close();
    if (!out) return absl::DataLossError(absl::StrCat("writing ", tmp, " failed"));
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    std::remove(tmp.c_str());
    return absl::PermissionDeniedError(absl::StrCat("cannot rename ", tmp, " to ", path));
  }
  return absl::OkStatus();
}

absl::Status RunMapGet(const MapGetFlags& flags) {
  client::MapQuery query;
  if (EndsWith(flags.out, ".png")) {
    query.format = client::MapFormat::kPng;
  } else if (EndsWith(flags.out, ".pgm")) {
    query.format = client::MapFormat::kPgm;
  } else {
    return absl::InvalidArgumentError(
        absl::StrCat("--out: '", flags.out, "' must end in .png or .pgm"));
  }
  if (!(flags.resolution_m >= 0) || !std::isfinite(flags.resolution_m)) {
    return absl::InvalidArgumentError("--resolution: must be a finite number >= 0 (0 = server default)");
  }
  query.resolution_m = flags.resolution_m;
  query.robot = flags.robot;
  if (!flags.region.empty()) {
    absl::StatusOr<client::Region> region = ParseRegion(flags.region);
    if (!region.ok()) return region.status();
    query.region = *region;
  }
  absl::StatusOr<client::ClientOptions> options = ToClientOptions(flags.server);
  if (!options.ok()) return options.status();
  absl::StatusOr<std::unique_ptr<client::MapClient>> client = client::MapClient::Connect(*options);
  if (!client.ok()) return client.status();
  absl::StatusOr<client::MapResult> map = (*client)->GetMap(query);
  if (!map.ok()) {
    return absl::Status(map.status().code(), absl::StrCat("GetMap from ", flags.server.server, ": ",
                                                          std::string(map.status().message())));
  }
  if (map->geometry.width == 0 || map->geometry.height == 0) {
    return absl::FailedPreconditionError(
        absl::StrCat("the server's map is empty (version ", map->version, "): no submaps yet?"));
  }
  absl::StatusOr<core::MapImage> image = query.format == client::MapFormat::kPng
                                             ? core::DecodePng(map->image)
                                             : core::DecodePgm(map->image);
  if (!image.ok()) {
    return absl::DataLossError(absl::StrCat("the server's image does not decode: ",
                                            std::string(image.status().message())));
  }
  if (image->width != map->geometry.width || image->height != map->geometry.height) {
    return absl::DataLossError(absl::StrCat("the server's image is ", image->width, "x",
                                            image->height, " but its geometry says ",
                                            map->geometry.width, "x", map->geometry.height));
  }
  image->resolution_m = map->geometry.resolution_m;
  image->origin_m = map->geometry.origin_m;
  nlohmann::json out;
  out["out"] = flags.out;
  if (query.format == client::MapFormat::kPng) {
    if (absl::Status s = WriteBytesAtomically(flags.out, map->image); !s.ok()) return s;
  } else {
    // WriteRosMap writes STEM.yaml and STEM.pgm.
    const std::string yaml = flags.out.substr(0, flags.out.size() - 4) + ".yaml";
    if (absl::Status s = core::WriteRosMap(*image, yaml); !s.ok()) return s;
    out["yaml"] = yaml;
  }
  out["width"] = map->geometry.width;
  out["height"] = map->geometry.height;
  out["resolution_m"] = map->geometry.resolution_m;
  out["origin"] = {map->geometry.origin_m.x(), map->geometry.origin_m.y()};
  out["version"] = map->version;
  out["bytes"] = map->image.size();
  if (!flags.robot.empty()) out["robot"] = flags.robot;
  out["component"] = map->component;
  out["robots"] = map->robots;
  PrintJsonResult(out);
  return absl::OkStatus();
}

ADIT_CLI_COMMAND([](CLI::App& root) {
  CLI::App* map = Subcommand(root, "map", "Global map of a running server");
  CLI::App* cmd = map->add_subcommand(
      "get", "Fetch the server's current global map: FILE.png, or FILE.pgm + FILE.yaml (ROS map_server)");
  auto flags = std::make_shared<MapGetFlags>();
  AddServerFlags(cmd, &flags->server);
  cmd->add_option("--out", flags->out, "output image, .png or .pgm (.pgm also writes the .yaml)")
      ->required();
  cmd->add_option("--resolution", flags->resolution_m, "metres per pixel (0 = server default)")
      ->capture_default_str();
  cmd->add_option("--robot", flags->robot,
                  "draw this robot's component: its submaps and those of the robots joined with "
                  "it (default: the component with the most submaps)");
  cmd->add_option("--region", flags->region,
                  "only this box of the map frame, X0,Y0,X1,Y1 in metres (write --region=-5,-5,5,5 "
                  "for negative values)");
  SetRunner(cmd, [flags]() { return RunMapGet(*flags); });
});

}  // namespace
}  // namespace adit::cli
