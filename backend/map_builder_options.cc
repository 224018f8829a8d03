// MapBuilderOptions' table (keys, units, ranges, explanations) and Validate().
// Thread-safety: the table is a function-local static, immutable once built.
#include "backend/map_builder.h"
#include "core/options_table.h"

namespace adit::backend {

const core::OptionTable<MapBuilderOptions>& MapBuilderOptionsTable() {
  using O = MapBuilderOptions;
  using core::AtLeast, core::Number, core::Value;
  static const core::OptionTable<O> table = {
      Value("optimize", &O::optimize, "false: submaps are chained by their relative poses only"),
      Value("search_loop_closures", &O::search_loop_closures,
            "run the loop-closure search after each added submap"),
      Number("update_max_iterations", &O::update_max_iterations, "", AtLeast(0),
             "LM steps per incremental update"),
      Number("full_max_iterations", &O::full_max_iterations, "", AtLeast(1),
             "LM steps of a full optimisation"),
      Number("rematch_per_update", &O::rematch_per_update, "", AtLeast(0),
             "older submaps searched again per update after robots join"),
      Number("max_deferred_solves", &O::max_deferred_solves, "", AtLeast(0),
             "bounded solves deferred in a row behind other robots' submaps (0 = never)"),
      Number("backlog_local_solve_nodes", &O::backlog_local_solve_nodes, "", AtLeast(0),
             "nodes of the local solve tried behind a backlog (0 = never)"),
      core::Nested("association", &O::association, &DataAssociationOptionsTable),
  };
  return table;
}

absl::Status MapBuilderOptions::Validate() const {
  return core::ValidateOptions(*this, MapBuilderOptionsTable());
}

}  // namespace adit::backend
