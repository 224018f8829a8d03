# Client library and client CLI tests (in-process fake services on 127.0.0.1 port 0).
adit_add_test(submap_uploader_test SOURCES submap_uploader_test.cc LIBS adit_client adit_proto)
adit_add_test(map_client_test SOURCES map_client_test.cc LIBS adit_client adit_proto adit_core)
adit_add_test(client_cli_test SOURCES client_cli_test.cc
  LIBS adit_client adit_proto adit_core nlohmann_json::nlohmann_json)
target_compile_definitions(client_cli_test PRIVATE ADIT_CLI_PATH="$<TARGET_FILE:adit>")
add_dependencies(client_cli_test adit)
