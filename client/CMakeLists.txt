# Client library (adit_client, gRPC stubs) and the `adit` command-line tool.
# Commands: one file per command in cli/cmd_*.cc, each registering itself (cli/cli.h).
include(${CMAKE_CURRENT_SOURCE_DIR}/client.cmake)   # the adit_client library

file(GLOB ADIT_CLI_COMMANDS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cli/cmd_*.cc)
add_executable(adit cli/main.cc cli/run_pipeline.cc cli/run_steps.cc ${ADIT_CLI_COMMANDS})
# Only the demo looks for data/ in the source tree; one file, so the other objects hash alike
# in ccache across checkouts.
set_source_files_properties(cli/cmd_demo.cc PROPERTIES COMPILE_DEFINITIONS
                            ADIT_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_link_libraries(adit PRIVATE adit_client adit_server adit_backend adit_planning adit_explore adit_frontend
                      adit_rbpf adit_sim adit_core CLI11::CLI11 nlohmann_json::nlohmann_json
                      absl::status)
