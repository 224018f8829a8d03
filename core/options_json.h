// Option structs <-> JSON objects through one table of (key, member pointer) per struct: the
// front-end's FrontendOptions (frontend/frontend_options.cc) and the server's back-end
// configuration (backend/backend_config.cc) share it. Reading rejects unknown keys and wrong
// types with an error naming the source and the key; values keep their defaults when absent.
// Include from the loaders' .cc files only (it pulls in nlohmann/json).
// Thread-safety: stateless functions.
#pragma once

#include <cmath>
#include <cstdint>
#include <fstream>
#include <limits>
#include <sstream>
#include <string>
#include <variant>
#include <vector>

#include <nlohmann/json.hpp>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/str_cat.h"

namespace adit::core {

// The JSON text of a configuration; errors name `source`.
inline absl::StatusOr<nlohmann::json> ParseJsonConfig(const std::string& text, const std::string& source) {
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

template <typename T>
struct OptionField {
  const char* name;
  std::variant<double T::*, int T::*, int64_t T::*, bool T::*, std::string T::*> member;
};

// Applies the keys of the JSON object `j` to `options`. `where` prefixes every error
// ("config/server.json: loop_closure").
template <typename T>
absl::Status ApplyJsonOptions(const nlohmann::json& j, const std::vector<OptionField<T>>& fields,
                              const std::string& where, T* options) {
  if (!j.is_object()) return absl::InvalidArgumentError(absl::StrCat(where, ": not a JSON object"));
  for (auto it = j.begin(); it != j.end(); ++it) {
    const std::string& key = it.key();
    const OptionField<T>* field = nullptr;
    for (const OptionField<T>& f : fields) {
      if (key == f.name) field = &f;
    }
    if (field == nullptr) {
      return absl::InvalidArgumentError(absl::StrCat(where, ": unknown key \"", key, "\""));
    }
    const nlohmann::json& v = it.value();
    auto bad = [&](const char* what) {
      return absl::InvalidArgumentError(absl::StrCat(where, ": \"", key, "\" must be ", what));
    };
    if (const auto* d = std::get_if<double T::*>(&field->member)) {
      if (!v.is_number()) return bad("a number");
      options->*(*d) = v.get<double>();
    } else if (const auto* i = std::get_if<int T::*>(&field->member)) {
      if (!v.is_number_integer()) return bad("an integer");
      const int64_t value = v.get<int64_t>();
      if (value < std::numeric_limits<int>::min() || value > std::numeric_limits<int>::max()) {
        return bad("an integer within 32 bits");
      }
      options->*(*i) = int(value);
    } else if (const auto* l = std::get_if<int64_t T::*>(&field->member)) {
      if (!v.is_number_integer()) return bad("an integer");
      options->*(*l) = v.get<int64_t>();
    } else if (const auto* str = std::get_if<std::string T::*>(&field->member)) {
      if (!v.is_string()) return bad("a string");
      options->*(*str) = v.get<std::string>();
    } else {
      if (!v.is_boolean()) return bad("true or false");
      options->*std::get<bool T::*>(field->member) = v.get<bool>();
    }
  }
  return absl::OkStatus();
}

// A flat options struct from JSON text: parsed, the keys applied to the defaults, then
// T::Validate(); every error names `source`.
template <typename T>
absl::StatusOr<T> FlatOptionsFromJson(const std::string& text, const std::string& source,
                                      const std::vector<OptionField<T>>& fields) {
  absl::StatusOr<nlohmann::json> j = ParseJsonConfig(text, source);
  if (!j.ok()) return j.status();
  T options;
  if (absl::Status s = ApplyJsonOptions(*j, fields, source, &options); !s.ok()) return s;
  if (absl::Status s = options.Validate(); !s.ok()) {
    return absl::InvalidArgumentError(absl::StrCat(source, ": ", s.message()));
  }
  return options;
}

template <typename T>
nlohmann::ordered_json OptionsToJson(const T& options, const std::vector<OptionField<T>>& fields) {
  nlohmann::ordered_json j = nlohmann::ordered_json::object();
  for (const OptionField<T>& f : fields) {
    std::visit([&](auto member) { j[f.name] = options.*member; }, f.member);
  }
  return j;
}

// Every number field finite and >= 0 (the option structs hold no signed quantities); the error
// names the key.
template <typename T>
absl::Status CheckNonNegative(const T& options, const std::vector<OptionField<T>>& fields,
                              const std::string& where) {
  for (const OptionField<T>& f : fields) {
    bool ok = true;
    if (const auto* d = std::get_if<double T::*>(&f.member)) {
      const double v = options.*(*d);
      ok = std::isfinite(v) && v >= 0;
    } else if (const auto* i = std::get_if<int T::*>(&f.member)) {
      ok = options.*(*i) >= 0;
    } else if (const auto* l = std::get_if<int64_t T::*>(&f.member)) {
      ok = options.*(*l) >= 0;
    }
    if (!ok) return absl::InvalidArgumentError(absl::StrCat(where, f.name, ": must be finite and >= 0"));
  }
  return absl::OkStatus();
}

}  // namespace adit::core
