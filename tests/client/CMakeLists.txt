# Client library and client CLI tests (in-process fake services, and the real MapServer, on
# 127.0.0.1 port 0).
adit_add_test(submap_uploader_test SOURCES submap_uploader_test.cc LIBS adit_client adit_proto)
adit_add_test(map_client_test SOURCES map_client_test.cc LIBS adit_client adit_proto adit_core)

# The client commands (map get, graph get, robots list) in a small binary of their own, built from
# the same sources as `adit`: the CLI test does not depend on every other module's commands.
add_executable(adit_client_commands ${PROJECT_SOURCE_DIR}/client/cli/main.cc
  ${PROJECT_SOURCE_DIR}/client/cli/cmd_map_get.cc
  ${PROJECT_SOURCE_DIR}/client/cli/cmd_graph_get.cc
  ${PROJECT_SOURCE_DIR}/client/cli/cmd_robots.cc)
target_link_libraries(adit_client_commands PRIVATE adit_client adit_core CLI11::CLI11
  nlohmann_json::nlohmann_json absl::status absl::strings)
adit_add_test(client_cli_test SOURCES client_cli_test.cc
  LIBS adit_client adit_proto adit_core nlohmann_json::nlohmann_json)
target_compile_definitions(client_cli_test PRIVATE
  ADIT_CLI_PATH="$<TARGET_FILE:adit_client_commands>")
add_dependencies(client_cli_test adit_client_commands)

if(TARGET adit_server)
  adit_add_test(client_server_e2e_test SOURCES client_server_e2e_test.cc
    LIBS adit_client adit_server nlohmann_json::nlohmann_json)
  target_compile_definitions(client_server_e2e_test PRIVATE
    ADIT_CLI_PATH="$<TARGET_FILE:adit_client_commands>")
  add_dependencies(client_server_e2e_test adit_client_commands)
endif()
