// Whitespace-separated fields of a text line, strict number parsing and the physical range of a
// number field, shared by the readers of CARMEN logs, pose graphs (g2o / TORO / iSAM), relations
// files, trajectories and ROS map YAML. Header-only: the readers call them per field.
//
// Ranges. Finite is not enough: 1e308 is finite, but its square is not, and a pose 1e308 m away
// makes every grid, interpolation and χ² built from it overflow. Each number a reader takes from
// a file has a FieldRange; values outside it are refused by CheckFieldRange with the field named
// ("odom_x '1e308' is outside [-1000000, 1000000] m"), to which the reader's LineReader::Error
// adds "PATH:LINE: ". The shared ranges (kPositionRange, kHeadingRange, kTimeRange) are below; a
// reader's own (mount offsets, beam ranges, information entries) are beside it.
// Thread-safety: pure functions and constants.
#pragma once

#include <charconv>
#include <cmath>
#include <cstdio>
#include <string>
#include <string_view>
#include <system_error>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"

namespace adit::core {

// The fields of `line` (separated by spaces, tabs or "\r") into `fields`, cleared first; its
// capacity is kept for the next line.
inline void SplitFields(std::string_view line, std::vector<std::string_view>* fields) {
  fields->clear();
  size_t i = 0;
  while (i < line.size()) {
    while (i < line.size() && (line[i] == ' ' || line[i] == '\t' || line[i] == '\r')) ++i;
    if (i >= line.size()) break;
    size_t j = i;
    while (j < line.size() && line[j] != ' ' && line[j] != '\t' && line[j] != '\r') ++j;
    fields->push_back(line.substr(i, j - i));
    i = j;
  }
}

inline std::vector<std::string_view> SplitFields(std::string_view line) {
  std::vector<std::string_view> fields;
  SplitFields(line, &fields);
  return fields;
}

// A finite double (an optional leading '+'); false for anything else, nan / inf / trailing junk
// included.
inline bool ParseFiniteDouble(std::string_view s, double* out) {
  if (!s.empty() && s.front() == '+') s.remove_prefix(1);
  const char* end = s.data() + s.size();
  auto [ptr, ec] = std::from_chars(s.data(), end, *out);
  return ec == std::errc() && ptr == end && std::isfinite(*out);
}

// The values a number field may take: [lo, hi], in `unit` ("m", "rad", "s", "" for none).
struct FieldRange {
  double lo = 0;
  double hi = 0;
  const char* unit = "";
};

// A position in metres (x, y of a pose, a measurement or a relation): within the server's
// SubmapLimits::max_abs_position_m (proto/convert.h), so that whatever a file holds the server
// would also take; squares (1e12 m²) and products with an information entry stay finite.
inline constexpr FieldRange kPositionRange{-1e6, 1e6, "m"};
// A heading in radians, the bound PlanRoute takes for a goal heading: wrapped to [-π, π), 1e6 rad
// keeps the angle to 1e-10 rad, while of 1e300 rad nothing is left.
inline constexpr FieldRange kHeadingRange{-1e6, 1e6, "rad"};
// A timestamp in seconds: Unix times until the year 2286 (CARMEN, TUM and relations files use
// seconds since 1970 or since the start of a log), with microseconds still exact in a double.
inline constexpr FieldRange kTimeRange{-1e10, 1e10, "s"};

// `v` with 17 significant digits: "1000000", "1e+308", "12.566370614359172".
inline std::string FieldNumberText(double v) {
  char buf[32];
  const int n = std::snprintf(buf, sizeof(buf), "%.17g", v);
  return std::string(buf, size_t(n));
}

inline bool InFieldRange(double v, const FieldRange& range) {
  return v >= range.lo && v <= range.hi;  // false for NaN
}

// `v` (read from `text`, quoted in the message as written) within `range`; else InvalidArgument
// "FIELD 'TEXT' is outside [LO, HI] UNIT" (no file or line: the caller's LineReader adds them).
inline absl::Status CheckFieldRange(double v, std::string_view text, std::string_view field,
                                    const FieldRange& range) {
  if (InFieldRange(v, range)) return absl::OkStatus();
  const std::string unit = range.unit[0] != '\0' ? absl::StrCat(" ", range.unit) : std::string();
  return absl::InvalidArgumentError(absl::StrCat(std::string(field), " '", std::string(text),
                                                 "' is outside [",
                                                 FieldNumberText(range.lo), ", ",
                                                 FieldNumberText(range.hi), "]", unit));
}

// The same for a value computed rather than read (quoted with 17 significant digits).
inline absl::Status CheckFieldRange(double v, std::string_view field, const FieldRange& range) {
  if (InFieldRange(v, range)) return absl::OkStatus();
  return CheckFieldRange(v, FieldNumberText(v), field, range);
}

// Field `text` as a finite number within `range` into *out; else InvalidArgument
// "FIELD 'TEXT' is not a finite number" or CheckFieldRange's message.
inline absl::Status ParseFieldInRange(std::string_view text, std::string_view field,
                                      const FieldRange& range, double* out) {
  if (!ParseFiniteDouble(text, out)) {
    return absl::InvalidArgumentError(
        absl::StrCat(std::string(field), " '", std::string(text), "' is not a finite number"));
  }
  return CheckFieldRange(*out, text, field, range);
}

}  // namespace adit::core
