// Map export and import in the ROS map_server convention: an 8-bit greyscale image (PGM P5 or
// PNG) plus a YAML file (image, resolution, origin [x, y, yaw], negate, occupied_thresh,
// free_thresh). Pixel values (negate 0): 0 = occupied, 254 = free, 205 = unknown; map_server
// reads p = (255 - v) / 255 and calls a cell occupied when p > occupied_thresh, free when
// p < free_thresh. Rows are stored TOP row first: image row r holds grid row height - 1 - r, so
// high world y appears early in the file; origin is the world position of the bottom-left
// pixel's corner (the grid's origin).
// Thread-safety: pure functions.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "core/occupancy_grid.h"

namespace adit::core {

struct MapImage {
  int width = 0, height = 0;
  // Row-major, TOP row first, ROS map_server values: 0 = occupied, 254 = free, 205 = unknown,
  // greys between.
  std::vector<uint8_t> pixels;
  double resolution_m = 0.05;
  // World position of the bottom-left pixel's corner (ROS origin).
  Eigen::Vector2d origin_m = Eigen::Vector2d::Zero();
};

struct MapRenderOptions {
  double occupied_thresh = 0.65;
  double free_thresh = 0.196;
  // true: 0 / 205 / 254 only (p > occupied_thresh -> 0, p < free_thresh -> 254, else 205);
  // false: known cells as scaled greys round(255 (1 - p)) in [0, 254] (205 avoided: 204),
  // unknown cells 205.
  bool trinary = true;
};

MapImage RenderMap(const OccupancyGrid& grid, const MapRenderOptions& options = {});

// Binary P5 PGM, maxval 255.
std::string EncodePgm(const MapImage& image);
// 8-bit greyscale PNG via libpng, in memory.
absl::StatusOr<std::string> EncodePng(const MapImage& image);
// The map_server YAML text; `image_file` is written as given (relative to the YAML's folder).
std::string MapYaml(const MapImage& image, const std::string& image_file,
                    const MapRenderOptions& options = {});

// Writes yaml_path and the .pgm beside it with the same stem (map.yaml -> map.pgm), atomically.
absl::Status WriteRosMap(const MapImage& image, const std::string& yaml_path,
                         const MapRenderOptions& options = {});
absl::Status WritePng(const MapImage& image, const std::string& png_path);

// Reads a map_server YAML and its image (P5 PGM or PNG, path relative to the YAML's folder).
// Pixels are returned in the negate-0 convention above (a negate: 1 image is inverted); the
// origin yaw must be 0, the resolution within [0.001, 1000] m and the origin's x, y within ±1e7 m.
// Errors name the file (and line for YAML).
absl::StatusOr<MapImage> ReadRosMap(const std::string& yaml_path);
absl::StatusOr<MapImage> DecodePgm(const std::string& bytes);
// Any PNG, converted to 8-bit grey.
absl::StatusOr<MapImage> DecodePng(const std::string& bytes);

}  // namespace adit::core
