# The graph's types (Constraint, MapSnapshot and its statistics): below every other back-end
# library and shared with the proto conversion and the client, so that none of them mirrors the
# constraint enums. Depends on core alone (no Ceres, no gRPC).
add_library(adit_graph_types constraint.cc map_snapshot.cc)
target_link_libraries(adit_graph_types PUBLIC adit_core Eigen3::Eigen)
