# Client library and client CLI tests (in-process fake services, and the real MapServer, on
# 127.0.0.1 port 0).
adit_add_test(submap_uploader_test SOURCES submap_uploader_test.cc LIBS adit_client adit_proto)
adit_add_test(map_client_test SOURCES map_client_test.cc LIBS adit_client adit_proto adit_core)
# The gRPC SubmapSink against the real server, and two robots streaming into it at once.
adit_add_test(uploader_sink_test SOURCES uploader_sink_test.cc
  LIBS adit_client adit_server adit_frontend)

# The CLI tests run the real `adit` binary.
adit_add_test(client_cli_test SOURCES client_cli_test.cc
  LIBS adit_client adit_proto adit_core nlohmann_json::nlohmann_json)
target_compile_definitions(client_cli_test PRIVATE
  ADIT_CLI_PATH="$<TARGET_FILE:adit>")
add_dependencies(client_cli_test adit)

adit_add_test(client_server_e2e_test SOURCES client_server_e2e_test.cc
  LIBS adit_client adit_server nlohmann_json::nlohmann_json)
target_compile_definitions(client_server_e2e_test PRIVATE ADIT_CLI_PATH="$<TARGET_FILE:adit>")
add_dependencies(client_server_e2e_test adit)

# `adit run` / `eval relations` / `graph optimize` end to end on a slice of a real log.
adit_add_test(adit_cli_test SOURCES adit_cli_test.cc LIBS adit_core nlohmann_json::nlohmann_json)
target_compile_definitions(adit_cli_test PRIVATE ADIT_CLI_PATH="$<TARGET_FILE:adit>")
add_dependencies(adit_cli_test adit)

# `adit config`: docs/configuration.md and config/*.json are what the option tables generate.
adit_add_test(config_docs_test SOURCES config_docs_test.cc LIBS adit_core nlohmann_json::nlohmann_json)
target_compile_definitions(config_docs_test PRIVATE ADIT_CLI_PATH="$<TARGET_FILE:adit>")
add_dependencies(config_docs_test adit)

# `adit plan` offline on a committed map and against an in-process server.
adit_add_test(plan_cli_test SOURCES plan_cli_test.cc
  LIBS adit_server adit_core nlohmann_json::nlohmann_json)
target_compile_definitions(plan_cli_test PRIVATE ADIT_CLI_PATH="$<TARGET_FILE:adit>")
add_dependencies(plan_cli_test adit)
