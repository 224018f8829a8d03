# The gRPC map server: library adit_server (used by `adit run` in-process and by tests) and the
# adit-server executable.

# The live view's page (server/web/) embedded into the binary: a generated header of byte arrays.
set(ADIT_WEB_ASSETS ${CMAKE_CURRENT_SOURCE_DIR}/web/index.html ${CMAKE_CURRENT_SOURCE_DIR}/web/app.js
    ${CMAKE_CURRENT_SOURCE_DIR}/web/style.css)
add_custom_command(
  OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/generated/adit_web_assets.h
  COMMAND ${CMAKE_COMMAND} -DOUT=${CMAKE_CURRENT_BINARY_DIR}/generated/adit_web_assets.h
          "-DINPUTS=kIndexHtml=${CMAKE_CURRENT_SOURCE_DIR}/web/index.html;kAppJs=${CMAKE_CURRENT_SOURCE_DIR}/web/app.js;kStyleCss=${CMAKE_CURRENT_SOURCE_DIR}/web/style.css"
          -P ${PROJECT_SOURCE_DIR}/cmake/embed_files.cmake
  DEPENDS ${ADIT_WEB_ASSETS} ${PROJECT_SOURCE_DIR}/cmake/embed_files.cmake
  COMMENT "Embedding the live view's page (server/web/)"
  VERBATIM)

add_library(adit_server
  auth.cc
  call_leases.cc
  graph_worker.cc
  grpc_util.cc
  health_probe.cc
  live_map.cc
  map_publisher.cc
  map_server.cc
  map_service.cc
  memory_budget.cc
  exploration_service.cc
  exploration_service_goals.cc
  plan_route.cc
  proto_json.cc
  pg_store.cc
  robot_service.cc
  sqlite_store.cc
  submap_store.cc
  watch_slots.cc
  watch_body.cc
  web_server.cc
  ${CMAKE_CURRENT_BINARY_DIR}/generated/adit_web_assets.h
)
target_include_directories(adit_server PRIVATE ${CMAKE_CURRENT_BINARY_DIR}/generated)
target_include_directories(adit_server PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(adit_server
  PUBLIC adit_proto adit_proto_convert adit_backend adit_planning adit_exploration adit_core
         gRPC::grpc++ absl::status
         absl::statusor Threads::Threads
  PRIVATE SQLite::SQLite3 PkgConfig::LIBPQ ZLIB::ZLIB absl::strings Boost::headers OpenSSL::SSL)

add_executable(adit-server main.cc)
target_link_libraries(adit-server PRIVATE adit_server CLI11::CLI11)
