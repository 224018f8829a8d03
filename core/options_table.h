// Option structs <-> JSON through one table per struct: each entry names a JSON key, the member
// it sets (a number, a flag, a string, an enum spelled as named strings, or a nested option
// struct with its own table), its unit, its range and one line of explanation. The same table
// loads, saves, checks the ranges in the struct's Validate() and writes the generated reference
// (docs/configuration.md), so they cannot drift apart. Defaults are those of a default-constructed
// struct (the table holds no second copy). Loading nests like the structs: an error names the
// source and the full path of the key ("config/server.json: loop_closure.join.min_score: must be
// in [0, 1]"); unknown keys and wrong types are errors; absent keys keep their defaults.
// Include from the option structs' .cc files only (it pulls in nlohmann/json); their headers
// declare `const core::OptionTable<X>& XTable();` with the forward declaration below.
// Thread-safety: tables are immutable after construction (function-local statics); the
// functions are reentrant.
#pragma once

#include <cmath>
#include <cstdint>
#include <fstream>
#include <functional>
#include <initializer_list>
#include <limits>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"

namespace adit::core {

// The values a number option accepts; every number must also be finite.
struct OptionRange {
  bool has_min = false, has_max = false;
  double min = 0, max = 0;
  bool min_open = false, max_open = false;  // exclusive bounds

  bool Contains(double v) const {
    if (!std::isfinite(v)) return false;
    if (has_min && (min_open ? !(v > min) : !(v >= min))) return false;
    if (has_max && (max_open ? !(v < max) : !(v <= max))) return false;
    return true;
  }
  // "[0, 1]", "(0.5, 1)", ">= 0", "> 0", "<= 1", "any".
  std::string Text() const {
    if (has_min && has_max) {
      return absl::StrCat(min_open ? "(" : "[", min, ", ", max, max_open ? ")" : "]");
    }
    if (has_min) return absl::StrCat(min_open ? "> " : ">= ", min);
    if (has_max) return absl::StrCat(max_open ? "< " : "<= ", max);
    return "any";
  }
};

inline OptionRange AnyValue() { return {}; }
inline OptionRange AtLeast(double v) { return {true, false, v, 0, false, false}; }
inline OptionRange Above(double v) { return {true, false, v, 0, true, false}; }
inline OptionRange Closed(double a, double b) {
  return {true, true, a, b, false, false};
}  // [a, b]
inline OptionRange Open(double a, double b) { return {true, true, a, b, true, true}; }  // (a, b)
inline OptionRange OpenClosed(double a, double b) {
  return {true, true, a, b, true, false};
}  // (a, b]
inline OptionRange ClosedOpen(double a, double b) {
  return {true, true, a, b, false, true};
}  // [a, b)

// One row of the generated reference.
struct OptionDoc {
  std::string name;           // full path: "loop_closure.join.min_score"
  std::string type;           // "number", "integer", "bool", "string" or "enum"
  std::string unit;           // "m", "rad", "s", "cells", ... ("" for none)
  std::string default_value;  // as JSON
  std::string range;          // OptionRange::Text(), or the enum's names
  std::string help;
};

// One entry of a table (made by the factories below).
template <typename T>
struct Option {
  std::string key;
  // Applies the JSON value to the struct; errors are "<path>: ..." (path = the full key).
  std::function<absl::Status(const nlohmann::json& value, const std::string& path, T* options)>
      read;
  std::function<nlohmann::ordered_json(const T& options)> write;
  // The range (numbers) or the nested struct's Validate(); errors are "<key>: ..." or
  // "<key>.<nested key>: ...".
  std::function<absl::Status(const T& options)> validate;
  // Appends the rows of this entry (several for a nested struct) with `defaults`' values.
  std::function<void(const T& defaults, const std::string& prefix, std::vector<OptionDoc>* out)>
      document;
};

template <typename T>
class OptionTable {
 public:
  OptionTable(std::initializer_list<Option<T>> options) : options_(options) {}
  typename std::vector<Option<T>>::const_iterator begin() const { return options_.begin(); }
  typename std::vector<Option<T>>::const_iterator end() const { return options_.end(); }
  size_t size() const { return options_.size(); }

 private:
  std::vector<Option<T>> options_;
};

namespace options_internal {

inline std::string Join(const std::string& prefix, const std::string& key) {
  return prefix.empty() ? key : absl::StrCat(prefix, ".", key);
}

inline absl::Status Invalid(const std::string& path, const std::string& why) {
  return absl::InvalidArgumentError(absl::StrCat(path, ": ", why));
}

template <typename V>
const char* TypeName() {
  if constexpr (std::is_same_v<V, double>) {
    return "number";
  } else if constexpr (std::is_same_v<V, bool>) {
    return "bool";
  } else if constexpr (std::is_same_v<V, std::string>) {
    return "string";
  } else {
    return "integer";
  }
}

// The JSON value as V, or an error naming `path`.
template <typename V>
absl::Status ReadValue(const nlohmann::json& v, const std::string& path, V* out) {
  if constexpr (std::is_same_v<V, double>) {
    if (!v.is_number()) return Invalid(path, "must be a number");
    *out = v.get<double>();
  } else if constexpr (std::is_same_v<V, bool>) {
    if (!v.is_boolean()) return Invalid(path, "must be true or false");
    *out = v.get<bool>();
  } else if constexpr (std::is_same_v<V, std::string>) {
    if (!v.is_string()) return Invalid(path, "must be a string");
    *out = v.get<std::string>();
  } else if constexpr (std::is_same_v<V, int>) {
    if (!v.is_number_integer()) return Invalid(path, "must be an integer");
    const int64_t value = v.get<int64_t>();
    if (value < std::numeric_limits<int>::min() || value > std::numeric_limits<int>::max()) {
      return Invalid(path, "must be an integer within 32 bits");
    }
    *out = int(value);
  } else {
    static_assert(std::is_same_v<V, int64_t>);
    if (!v.is_number_integer()) return Invalid(path, "must be an integer");
    *out = v.get<int64_t>();
  }
  return absl::OkStatus();
}

}  // namespace options_internal

// Applies the keys of the JSON object `j` to `options` (absent keys keep their values). `path`
// is the object's own path ("" at the top); errors are "<path>.<key>: ...".
template <typename T>
absl::Status ReadOptions(const nlohmann::json& j, const OptionTable<T>& table,
                         const std::string& path, T* options) {
  if (!j.is_object()) {
    return absl::InvalidArgumentError(path.empty() ? "not a JSON object"
                                                   : absl::StrCat(path, ": not a JSON object"));
  }
  for (auto it = j.begin(); it != j.end(); ++it) {
    const Option<T>* option = nullptr;
    for (const Option<T>& o : table) {
      if (o.key == it.key()) option = &o;
    }
    const std::string key_path = options_internal::Join(path, it.key());
    if (option == nullptr) {
      return absl::InvalidArgumentError(absl::StrCat(path.empty() ? "" : absl::StrCat(path, ": "),
                                                     "unknown key \"", it.key(), "\""));
    }
    if (absl::Status s = option->read(it.value(), key_path, options); !s.ok()) return s;
  }
  return absl::OkStatus();
}

template <typename T>
nlohmann::ordered_json WriteOptions(const T& options, const OptionTable<T>& table) {
  nlohmann::ordered_json j = nlohmann::ordered_json::object();
  for (const Option<T>& o : table) j[o.key] = o.write(options);
  return j;
}

// The ranges of the table's numbers and the Validate() of its nested structs, in table order;
// the error names the key ("join.min_score: must be in [0, 1]").
template <typename T>
absl::Status ValidateOptions(const T& options, const OptionTable<T>& table) {
  for (const Option<T>& o : table) {
    if (absl::Status s = o.validate(options); !s.ok()) return s;
  }
  return absl::OkStatus();
}

// The reference rows of every option, nested ones flattened to their full paths.
template <typename T>
std::vector<OptionDoc> DocumentOptions(const OptionTable<T>& table, const T& defaults = T{},
                                       const std::string& prefix = "") {
  std::vector<OptionDoc> rows;
  for (const Option<T>& o : table) o.document(defaults, prefix, &rows);
  return rows;
}

// --- Factories of table entries.

// A number (double, int or int64_t) in `range`, with its unit ("" for none).
template <typename T, typename V>
Option<T> Number(const char* key, V T::*member, const char* unit, OptionRange range,
                 const char* help) {
  static_assert(std::is_same_v<V, double> || std::is_same_v<V, int> || std::is_same_v<V, int64_t>);
  Option<T> o;
  o.key = key;
  o.read = [member](const nlohmann::json& v, const std::string& path, T* options) {
    return options_internal::ReadValue(v, path, &(options->*member));
  };
  o.write = [member](const T& options) { return nlohmann::ordered_json(options.*member); };
  o.validate = [member, range, key = o.key](const T& options) {
    if (range.Contains(double(options.*member))) return absl::OkStatus();
    return options_internal::Invalid(
        key,
        range.has_min || range.has_max
            ? absl::StrCat("must be ", range.has_min && range.has_max ? "in " : "", range.Text())
            : std::string("must be finite"));
  };
  o.document = [member, unit = std::string(unit), range, help = std::string(help), key = o.key](
                   const T& defaults, const std::string& prefix, std::vector<OptionDoc>* out) {
    out->push_back({options_internal::Join(prefix, key), options_internal::TypeName<V>(), unit,
                    nlohmann::ordered_json(defaults.*member).dump(), range.Text(), help});
  };
  return o;
}

// A flag or a free string (no range).
template <typename T, typename V>
Option<T> Value(const char* key, V T::*member, const char* help) {
  static_assert(std::is_same_v<V, bool> || std::is_same_v<V, std::string>);
  Option<T> o;
  o.key = key;
  o.read = [member](const nlohmann::json& v, const std::string& path, T* options) {
    return options_internal::ReadValue(v, path, &(options->*member));
  };
  o.write = [member](const T& options) { return nlohmann::ordered_json(options.*member); };
  o.validate = [](const T&) { return absl::OkStatus(); };
  o.document = [member, help = std::string(help), key = o.key](
                   const T& defaults, const std::string& prefix, std::vector<OptionDoc>* out) {
    out->push_back({options_internal::Join(prefix, key), options_internal::TypeName<V>(), "",
                    nlohmann::ordered_json(defaults.*member).dump(), "", help});
  };
  return o;
}

// An enum spelled in JSON as one of `names` (every value of the enum must have one).
template <typename T, typename E>
Option<T> Enum(const char* key, E T::*member, std::vector<std::pair<std::string, E>> names,
               const char* help) {
  std::vector<std::string> quoted;
  for (const auto& [name, value] : names) quoted.push_back(absl::StrCat("\"", name, "\""));
  Option<T> o;
  o.key = key;
  o.read = [member, names, quoted](const nlohmann::json& v, const std::string& path, T* options) {
    if (!v.is_string()) return options_internal::Invalid(path, "must be a string");
    for (const auto& [name, value] : names) {
      if (v.get<std::string>() == name) {
        options->*member = value;
        return absl::OkStatus();
      }
    }
    return options_internal::Invalid(
        path, absl::StrCat("must be one of ", absl::StrJoin(quoted, ", "), " (got \"",
                           v.get<std::string>(), "\")"));
  };
  o.write = [member, names](const T& options) {
    for (const auto& [name, value] : names) {
      if (options.*member == value) return nlohmann::ordered_json(name);
    }
    return nlohmann::ordered_json(int(options.*member));  // not reached: every value is named
  };
  o.validate = [](const T&) { return absl::OkStatus(); };
  o.document = [write = o.write, range = absl::StrJoin(quoted, " \\| "), help = std::string(help),
                key = o.key](const T& defaults, const std::string& prefix,
                             std::vector<OptionDoc>* out) {
    out->push_back(
        {options_internal::Join(prefix, key), "enum", "", write(defaults).dump(), range, help});
  };
  return o;
}

// A nested option struct S with its own table (a JSON object under `key`) and S::Validate().
template <typename T, typename S>
Option<T> Nested(const char* key, S T::*member, const OptionTable<S>& (*table)()) {
  Option<T> o;
  o.key = key;
  o.read = [member, table](const nlohmann::json& v, const std::string& path, T* options) {
    return ReadOptions(v, table(), path, &(options->*member));
  };
  o.write = [member, table](const T& options) { return WriteOptions(options.*member, table()); };
  o.validate = [member, key = o.key](const T& options) {
    absl::Status s = (options.*member).Validate();
    if (s.ok()) return s;
    return absl::InvalidArgumentError(absl::StrCat(key, ".", s.message()));
  };
  o.document = [member, table, key = o.key](const T& defaults, const std::string& prefix,
                                            std::vector<OptionDoc>* out) {
    for (OptionDoc& row :
         DocumentOptions(table(), defaults.*member, options_internal::Join(prefix, key))) {
      out->push_back(std::move(row));
    }
  };
  return o;
}

// --- Files.

// The JSON text of a configuration; errors name `source`.
inline absl::StatusOr<nlohmann::json> ParseJsonConfig(const std::string& text,
                                                      const std::string& source) {
  try {
    return nlohmann::json::parse(text);
  } catch (const nlohmann::json::exception& e) {
    return absl::InvalidArgumentError(absl::StrCat(source, ": invalid JSON: ", e.what()));
  }
}

inline absl::StatusOr<std::string> ReadConfigFile(const std::string& path) {
  std::ifstream in(path);
  if (!in) return absl::NotFoundError(absl::StrCat("cannot open config ", path));
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// An options struct from JSON text: parsed, the keys applied to the defaults, then
// T::Validate(); every error is "<source>: <path>: ...".
template <typename T>
absl::StatusOr<T> OptionsFromJson(const std::string& text, const std::string& source,
                                  const OptionTable<T>& table) {
  absl::StatusOr<nlohmann::json> j = ParseJsonConfig(text, source);
  if (!j.ok()) return j.status();
  T options;
  absl::Status s = ReadOptions(*j, table, "", &options);
  if (s.ok()) s = options.Validate();
  if (!s.ok()) return absl::InvalidArgumentError(absl::StrCat(source, ": ", s.message()));
  return options;
}

// The options struct read from the file at `path` (errors name it).
template <typename T>
absl::StatusOr<T> LoadOptions(const std::string& path, const OptionTable<T>& table) {
  absl::StatusOr<std::string> text = ReadConfigFile(path);
  if (!text.ok()) return text.status();
  return OptionsFromJson(*text, path, table);
}

// Every option as JSON, 2-space indented, with a final newline (OptionsFromJson reads it back).
template <typename T>
std::string OptionsToJson(const T& options, const OptionTable<T>& table) {
  return WriteOptions(options, table).dump(2) + "\n";
}

// The reference of one configuration file as a Markdown table.
inline std::string OptionDocsMarkdown(const std::vector<OptionDoc>& rows) {
  std::string out =
      "| Option | Type | Unit | Default | Range | Meaning |\n|---|---|---|---|---|---|\n";
  for (const OptionDoc& r : rows) {
    absl::StrAppend(&out, "| `", r.name, "` | ", r.type, " | ", r.unit, " | `", r.default_value,
                    "` | ", r.range, " | ", r.help, " |\n");
  }
  return out;
}

}  // namespace adit::core
