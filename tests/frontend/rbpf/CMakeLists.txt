# The RBPF mapper (frontend/rbpf) and `adit rbpf` end to end on committed log slices.
adit_add_test(rbpf_mapper_test SOURCES rbpf_mapper_test.cc LIBS adit_rbpf)
adit_add_test(adit_rbpf_cli_test SOURCES adit_rbpf_cli_test.cc LIBS adit_core nlohmann_json::nlohmann_json)
target_compile_definitions(adit_rbpf_cli_test PRIVATE ADIT_CLI_PATH="$<TARGET_FILE:adit>")
target_include_directories(adit_rbpf_cli_test PRIVATE ${PROJECT_SOURCE_DIR})
add_dependencies(adit_rbpf_cli_test adit)
adit_add_test(rbpf_odometry_check_test SOURCES rbpf_odometry_check_test.cc LIBS adit_rbpf adit_sim)
# The best particle's submaps into a recording sink, and `adit rbpf --server` into the real
# in-process MapServer on port 0.
adit_add_test(rbpf_submap_streamer_test SOURCES rbpf_submap_streamer_test.cc
  LIBS adit_rbpf adit_server adit_client nlohmann_json::nlohmann_json)
target_compile_definitions(rbpf_submap_streamer_test PRIVATE ADIT_CLI_PATH="$<TARGET_FILE:adit>")
target_include_directories(rbpf_submap_streamer_test PRIVATE ${PROJECT_SOURCE_DIR})
add_dependencies(rbpf_submap_streamer_test adit)
