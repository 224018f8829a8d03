// Whitespace-separated fields of a text line and strict number parsing, shared by the readers of
// CARMEN logs, relations files and trajectories. Header-only: the readers call them per line.
// Thread-safety: pure functions.
#pragma once

#include <charconv>
#include <cmath>
#include <string_view>
#include <system_error>
#include <vector>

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

}  // namespace adit::core
