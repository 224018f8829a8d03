// The server's back-end configuration in one JSON file (config/server.json holds the defaults,
// which are the built-in ones): {"map_builder": {..., "association": {...}}, "loop_closure":
// {"candidates": {...}, ..., "global": {...}, "join": {...}, "descriptor": {...}}}, nested like
// MapBuilderOptions (with its DataAssociationOptions) and LoopClosureOptions; the reference is
// docs/configuration.md (`adit config docs`). Every key optional; unknown keys, wrong types and
// invalid values are errors naming the file and the full key ("config/server.json:
// loop_closure.join.min_score: must be in [0, 1]"). Loaded by `adit-server --config` and by the
// embedded server of `adit run --server-config`.
// Thread-safety: plain value type; the loaders are reentrant.
#pragma once

#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "backend/loop_closure/loop_closure_finder.h"
#include "backend/map_builder.h"

namespace adit::core {
template <typename T>
class OptionTable;
}  // namespace adit::core

namespace adit::backend {

struct BackendConfig {
  MapBuilderOptions map_builder;
  LoopClosureOptions loop_closure;

  // Every option's range and the cross-field checks (MapBuilderOptions::Validate,
  // LoopClosureOptions::Validate); the error names the full path ("loop_closure.min_score: ...").
  absl::Status Validate() const;
};

// The table of the sections (core/options_table.h).
const core::OptionTable<BackendConfig>& BackendConfigTable();

absl::StatusOr<BackendConfig> BackendConfigFromJson(const std::string& json_text,
                                                    const std::string& source = "config");
absl::StatusOr<BackendConfig> LoadBackendConfig(const std::string& path);
// All fields (2-space indented JSON); BackendConfigFromJson reads it back.
std::string BackendConfigToJson(const BackendConfig& config);

}  // namespace adit::backend
