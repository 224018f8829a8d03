#include "core/map_io.h"

#include <png.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "absl/strings/str_cat.h"
#include "core/line_reader.h"
#include "core/text_fields.h"

namespace adit::core {
namespace {

constexpr uint8_t kOccupied = 0;
constexpr uint8_t kFree = 254;
constexpr uint8_t kUnknown = 205;

std::string FormatDouble(double v) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.17g", v);
  std::string s(buf);
  // Keep YAML floats recognisable as floats.
  if (s.find_first_of(".eEn") == std::string::npos) s += ".0";
  return s;
}

absl::StatusOr<std::string> ReadWholeFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::NotFoundError(absl::StrCat(path, ": cannot open: ", std::strerror(errno)));
  std::ostringstream ss;
  ss << in.rdbuf();
  if (in.bad()) return absl::DataLossError(absl::StrCat(path, ": read error"));
  return ss.str();
}

std::string Trim(std::string_view s) {
  size_t a = 0, b = s.size();
  while (a < b && std::isspace(static_cast<unsigned char>(s[a]))) ++a;
  while (b > a && std::isspace(static_cast<unsigned char>(s[b - 1]))) --b;
  return std::string(s.substr(a, b - a));
}

// A map's cell size: 1 mm to 1 km (the server draws between SubmapLimits' 0.001 and 10 m).
constexpr FieldRange kResolutionRange{1e-3, 1e3, "m"};
// Its lower-left corner: ten times the submap position bound (core/text_fields.h), so a map the
// server draws (a component spans at most 80 km from a first submap within ±1e6 m) reads back.
constexpr FieldRange kOriginRange{-1e7, 1e7, "m"};

bool ParseDouble(std::string_view s, double* out) {
  std::string t = Trim(s);
  if (!t.empty() && t.front() == '+') t.erase(0, 1);
  const char* end = t.data() + t.size();
  auto [ptr, ec] = std::from_chars(t.data(), end, *out);
  return !t.empty() && ec == std::errc() && ptr == end && std::isfinite(*out);
}

}  // namespace

MapImage RenderMap(const OccupancyGrid& grid, const MapRenderOptions& options) {
  MapImage image;
  image.width = grid.width();
  image.height = grid.height();
  image.resolution_m = grid.resolution_m();
  image.origin_m = grid.geometry().origin_m;
  image.pixels.assign(size_t(image.width) * size_t(image.height), kUnknown);
  for (int iy = 0; iy < image.height; ++iy) {
    const size_t row = size_t(image.height - 1 - iy) * size_t(image.width);
    for (int ix = 0; ix < image.width; ++ix) {
      if (!grid.IsKnown(ix, iy)) continue;
      const double p = grid.Probability(ix, iy);
      uint8_t v = kUnknown;
      if (options.trinary) {
        if (p > options.occupied_thresh) v = kOccupied;
        else if (p < options.free_thresh) v = kFree;
      } else {
        v = uint8_t(std::clamp<long>(std::lround(255.0 * (1.0 - p)), 0, 254));
        if (v == kUnknown) v = kUnknown - 1;
      }
      image.pixels[row + size_t(ix)] = v;
    }
  }
  return image;
}

std::string EncodePgm(const MapImage& image) {
  std::string out = absl::StrCat("P5\n# adit map, resolution ", FormatDouble(image.resolution_m),
                                 " m\n", image.width, " ", image.height, "\n255\n");
  out.append(reinterpret_cast<const char*>(image.pixels.data()), image.pixels.size());
  return out;
}

absl::StatusOr<MapImage> DecodePgm(const std::string& bytes) {
  size_t pos = 0;
  auto skip_space_and_comments = [&]() {
    while (pos < bytes.size()) {
      if (std::isspace(static_cast<unsigned char>(bytes[pos]))) {
        ++pos;
      } else if (bytes[pos] == '#') {
        while (pos < bytes.size() && bytes[pos] != '\n') ++pos;
      } else {
        break;
      }
    }
  };
  auto read_int = [&](long* out) -> bool {
    skip_space_and_comments();
    const size_t start = pos;
    while (pos < bytes.size() && std::isdigit(static_cast<unsigned char>(bytes[pos]))) ++pos;
    if (pos == start) return false;
    auto [p, ec] = std::from_chars(bytes.data() + start, bytes.data() + pos, *out);
    return ec == std::errc();
  };
  if (bytes.size() < 2 || bytes[0] != 'P' || bytes[1] != '5') {
    return absl::InvalidArgumentError("pgm: not a binary (P5) PGM");
  }
  pos = 2;
  long w = 0, h = 0, maxval = 0;
  if (!read_int(&w) || !read_int(&h) || !read_int(&maxval)) {
    return absl::InvalidArgumentError("pgm: bad header");
  }
  if (w <= 0 || h <= 0 || w > 100000 || h > 100000) {
    return absl::InvalidArgumentError(absl::StrCat("pgm: bad size ", w, "x", h));
  }
  if (maxval <= 0 || maxval > 255) {
    return absl::InvalidArgumentError(absl::StrCat("pgm: maxval ", maxval, " unsupported (1..255)"));
  }
  if (pos >= bytes.size() || !std::isspace(static_cast<unsigned char>(bytes[pos]))) {
    return absl::InvalidArgumentError("pgm: bad header");
  }
  ++pos;  // exactly one whitespace byte before the raster
  const size_t n = size_t(w) * size_t(h);
  if (bytes.size() - pos < n) {
    return absl::InvalidArgumentError(absl::StrCat("pgm: truncated raster: ", bytes.size() - pos,
                                                   " of ", n, " bytes"));
  }
  MapImage image;
  image.width = int(w);
  image.height = int(h);
  image.pixels.assign(bytes.begin() + long(pos), bytes.begin() + long(pos + n));
  if (maxval != 255) {
    for (uint8_t& v : image.pixels) v = uint8_t(std::lround(double(std::min<long>(v, maxval)) * 255.0 / double(maxval)));
  }
  return image;
}

absl::StatusOr<std::string> EncodePng(const MapImage& image) {
  if (image.width <= 0 || image.height <= 0 ||
      image.pixels.size() != size_t(image.width) * size_t(image.height)) {
    return absl::InvalidArgumentError("png: image size does not match its pixels");
  }
  png_image png;
  std::memset(&png, 0, sizeof(png));
  png.version = PNG_IMAGE_VERSION;
  png.width = png_uint_32(image.width);
  png.height = png_uint_32(image.height);
  png.format = PNG_FORMAT_GRAY;
  png_alloc_size_t size = 0;
  if (!png_image_write_to_memory(&png, nullptr, &size, 0, image.pixels.data(), 0, nullptr)) {
    const std::string message = png.message;
    png_image_free(&png);
    return absl::InternalError(absl::StrCat("png: ", message));
  }
  std::string out(size, '\0');
  if (!png_image_write_to_memory(&png, out.data(), &size, 0, image.pixels.data(), 0, nullptr)) {
    const std::string message = png.message;
    png_image_free(&png);
    return absl::InternalError(absl::StrCat("png: ", message));
  }
  out.resize(size);
  return out;
}

absl::StatusOr<MapImage> DecodePng(const std::string& bytes) {
  png_image png;
  std::memset(&png, 0, sizeof(png));
  png.version = PNG_IMAGE_VERSION;
  if (!png_image_begin_read_from_memory(&png, bytes.data(), bytes.size())) {
    const std::string message = png.message;
    png_image_free(&png);
    return absl::InvalidArgumentError(absl::StrCat("png: ", message));
  }
  if (png.width == 0 || png.height == 0 || png.width > 100000 || png.height > 100000) {
    png_image_free(&png);
    return absl::InvalidArgumentError("png: bad size");
  }
  png.format = PNG_FORMAT_GRAY;
  MapImage image;
  image.width = int(png.width);
  image.height = int(png.height);
  image.pixels.assign(PNG_IMAGE_SIZE(png), kUnknown);  // background for transparent pixels
  if (!png_image_finish_read(&png, nullptr, image.pixels.data(), 0, nullptr)) {
    const std::string message = png.message;
    png_image_free(&png);
    return absl::InvalidArgumentError(absl::StrCat("png: ", message));
  }
  return image;
}

std::string MapYaml(const MapImage& image, const std::string& image_file,
                    const MapRenderOptions& options) {
  return absl::StrCat("image: ", image_file, "\n", "resolution: ", FormatDouble(image.resolution_m),
                      "\n", "origin: [", FormatDouble(image.origin_m.x()), ", ",
                      FormatDouble(image.origin_m.y()), ", 0.0]\n", "negate: 0\n",
                      "occupied_thresh: ", FormatDouble(options.occupied_thresh), "\n",
                      "free_thresh: ", FormatDouble(options.free_thresh), "\n");
}

absl::Status WriteRosMap(const MapImage& image, const std::string& yaml_path,
                         const MapRenderOptions& options) {
  if (image.pixels.size() != size_t(image.width) * size_t(image.height)) {
    return absl::InvalidArgumentError("map: image size does not match its pixels");
  }
  std::filesystem::path pgm_path(yaml_path);
  pgm_path.replace_extension(".pgm");
  if (auto s = WriteFileAtomically(pgm_path.string(), EncodePgm(image)); !s.ok()) return s;
  return WriteFileAtomically(yaml_path, MapYaml(image, pgm_path.filename().string(), options));
}

absl::Status WritePng(const MapImage& image, const std::string& png_path) {
  absl::StatusOr<std::string> png = EncodePng(image);
  if (!png.ok()) return png.status();
  return WriteFileAtomically(png_path, *png);
}

absl::StatusOr<MapImage> ReadRosMap(const std::string& yaml_path) {
  auto reader = LineReader::Open(yaml_path);
  if (!reader.ok()) return reader.status();
  std::string image_file;
  double resolution = 0;
  bool have_resolution = false, have_origin = false;
  Eigen::Vector2d origin = Eigen::Vector2d::Zero();
  int negate = 0;
  std::string_view line;
  while ((*reader)->Next(&line)) {
    std::string text(line);
    if (const size_t hash = text.find('#'); hash != std::string::npos) text.resize(hash);
    if (Trim(text).empty()) continue;
    const size_t colon = text.find(':');
    if (colon == std::string::npos) return (*reader)->Error("yaml: expected 'key: value'");
    const std::string key = Trim(std::string_view(text).substr(0, colon));
    std::string value = Trim(std::string_view(text).substr(colon + 1));
    if (key == "image") {
      if (value.size() >= 2 && (value.front() == '"' || value.front() == '\'') &&
          value.back() == value.front()) {
        value = value.substr(1, value.size() - 2);
      }
      image_file = value;
    } else if (key == "resolution") {
      if (!ParseDouble(value, &resolution) || resolution <= 0) {
        return (*reader)->Error("yaml: resolution must be a positive number");
      }
      if (absl::Status s = CheckFieldRange(resolution, value, "yaml: resolution", kResolutionRange);
          !s.ok()) {
        return (*reader)->Error(std::string(s.message()));
      }
      have_resolution = true;
    } else if (key == "origin") {
      if (value.size() < 2 || value.front() != '[' || value.back() != ']') {
        return (*reader)->Error("yaml: origin must be [x, y, yaw]");
      }
      std::vector<double> v;
      std::stringstream ss(value.substr(1, value.size() - 2));
      std::string item;
      while (std::getline(ss, item, ',')) {
        double d = 0;
        if (!ParseDouble(item, &d)) return (*reader)->Error("yaml: origin must be [x, y, yaw]");
        v.push_back(d);
      }
      if (v.size() != 3) return (*reader)->Error("yaml: origin must be [x, y, yaw]");
      for (int k = 0; k < 2; ++k) {
        if (absl::Status s = CheckFieldRange(v[k], k == 0 ? "yaml: origin x" : "yaml: origin y",
                                             kOriginRange);
            !s.ok()) {
          return (*reader)->Error(std::string(s.message()));
        }
      }
      if (std::abs(v[2]) > 1e-9) return (*reader)->Error("yaml: a rotated origin (yaw != 0) is not supported");
      origin = {v[0], v[1]};
      have_origin = true;
    } else if (key == "negate") {
      double d = 0;
      if (!ParseDouble(value, &d) || (d != 0 && d != 1)) return (*reader)->Error("yaml: negate must be 0 or 1");
      negate = int(d);
    }
    // occupied_thresh, free_thresh, mode: accepted; the pixels are returned as stored.
  }
  if (!(*reader)->status().ok()) return (*reader)->status();
  if (image_file.empty()) return absl::InvalidArgumentError(absl::StrCat(yaml_path, ": no 'image' key"));
  if (!have_resolution) return absl::InvalidArgumentError(absl::StrCat(yaml_path, ": no 'resolution' key"));
  if (!have_origin) return absl::InvalidArgumentError(absl::StrCat(yaml_path, ": no 'origin' key"));
  std::filesystem::path image_path(image_file);
  if (image_path.is_relative()) image_path = std::filesystem::path(yaml_path).parent_path() / image_path;
  absl::StatusOr<std::string> bytes = ReadWholeFile(image_path.string());
  if (!bytes.ok()) return bytes.status();
  const bool is_png = bytes->size() >= 8 && std::memcmp(bytes->data(), "\x89PNG", 4) == 0;
  absl::StatusOr<MapImage> image = is_png ? DecodePng(*bytes) : DecodePgm(*bytes);
  if (!image.ok()) {
    return absl::Status(image.status().code(),
                        absl::StrCat(image_path.string(), ": ", std::string(image.status().message())));
  }
  image->resolution_m = resolution;
  image->origin_m = origin;
  if (negate == 1) {
    for (uint8_t& v : image->pixels) v = uint8_t(255 - v);
  }
  return image;
}

}  // namespace adit::core
