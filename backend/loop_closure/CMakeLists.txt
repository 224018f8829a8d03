# Loop-closure search: the LoopClosureFinder facade (loop_closure_finder.h) over the grid cache,
# the match runner, the local, global and join searches, the submap descriptors and the map
# agreement of joins, and its options (loop_closure_options.h). Below adit_backend: it implements
# backend/constraint_finder.h (header-only) over the graph types (adit_graph_types) and links no
# other back-end code; adit_backend (backend_config, stats_json) links it for
# LoopClosureOptions / LoopClosureStats.
add_library(adit_loop_closure
  global_search.cc
  grid_cache.cc
  join_search.cc
  join_evidence.cc
  local_search.cc
  loop_closure_finder.cc
  loop_closure_options.cc
  map_agreement.cc
  match_runner.cc
  submap_descriptor.cc
)
target_link_libraries(adit_loop_closure PUBLIC adit_core adit_graph_types adit_matching absl::status
                      PRIVATE nlohmann_json::nlohmann_json absl::strings)
