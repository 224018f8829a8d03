# The gRPC map server: library adit_server (used by `adit run` in-process and by tests) and the
# adit-server executable.
add_library(adit_server
  auth.cc
  cell_budget.cc
  graph_worker.cc
  grpc_util.cc
  health_probe.cc
  live_map.cc
  map_publisher.cc
  map_server.cc
  map_service.cc
  robot_service.cc
  submap_store.cc
)
target_include_directories(adit_server PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(adit_server
  PUBLIC adit_proto adit_proto_convert adit_backend adit_planning adit_core gRPC::grpc++ absl::status
         absl::statusor Threads::Threads
  PRIVATE SQLite::SQLite3 ZLIB::ZLIB absl::strings)

add_executable(adit-server main.cc)
target_link_libraries(adit-server PRIVATE adit_server CLI11::CLI11)
