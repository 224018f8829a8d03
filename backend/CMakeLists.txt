# Server-side SLAM back-end: no gRPC or protobuf here.
add_library(adit_backend
  backend_config.cc
  ceres_optimizer.cc
  chordal_initializer.cc
  data_association/backtracking.cc
  data_association/bounds.cc
  data_association/clusters.cc
  data_association/components.cc
  data_association/data_association.cc
  data_association/data_association_options.cc
  data_association/estimate.cc
  data_association/hypothesis_graph.cc
  data_association/joins.cc
  data_association/support.cc
  data_association/tree_search.cc
  global_map.cc
  tiled_map.cc
  graph_corrupt.cc
  graph_optimize.cc
  map_builder.cc
  map_builder_options.cc
  map_builder_sink.cc
  pose_graph.cc
  robust_baselines.cc
)
# adit_loop_closure is a layer below (it only uses the header-only graph types and
# constraint_finder.h); the back-end's config and stats carry its options and counters.
target_link_libraries(adit_backend PUBLIC adit_core adit_graph_types adit_loop_closure Ceres::ceres absl::status
                      absl::strings PRIVATE nlohmann_json::nlohmann_json)
add_subdirectory(types)
add_subdirectory(loop_closure)

# Terrain, C-space and route planning (Groundhog §5-6).
add_library(adit_planning
  planning/cspace.cc
  planning/planner.cc
  planning/terrain.cc
  planning/tiled_costs.cc
)
target_link_libraries(adit_planning PUBLIC adit_core adit_backend absl::status absl::statusor
                      PRIVATE absl::flat_hash_map absl::strings absl::str_format)
