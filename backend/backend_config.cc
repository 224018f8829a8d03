#include "backend/backend_config.h"

#include "core/options_table.h"

namespace adit::backend {

const core::OptionTable<BackendConfig>& BackendConfigTable() {
  using O = BackendConfig;
  static const core::OptionTable<O> table = {
      core::Nested("map_builder", &O::map_builder, &MapBuilderOptionsTable),
      core::Nested("loop_closure", &O::loop_closure, &LoopClosureOptionsTable),
  };
  return table;
}

absl::Status BackendConfig::Validate() const { return core::ValidateOptions(*this, BackendConfigTable()); }

absl::StatusOr<BackendConfig> BackendConfigFromJson(const std::string& json_text,
                                                    const std::string& source) {
  return core::OptionsFromJson(json_text, source, BackendConfigTable());
}

absl::StatusOr<BackendConfig> LoadBackendConfig(const std::string& path) {
  return core::LoadOptions(path, BackendConfigTable());
}

std::string BackendConfigToJson(const BackendConfig& config) {
  return core::OptionsToJson(config, BackendConfigTable());
}

}  // namespace adit::backend
