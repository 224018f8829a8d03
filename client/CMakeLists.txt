# Client library (adit_client, gRPC stubs) and the `adit` command-line tool.
# Commands: one file per command in cli/cmd_*.cc, each registering itself (cli/cli.h).
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/client.cmake)
  include(${CMAKE_CURRENT_SOURCE_DIR}/client.cmake)   # adit_client library (owned by the API work)
endif()

file(GLOB ADIT_CLI_COMMANDS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cli/cmd_*.cc)
add_executable(adit cli/main.cc cli/run_pipeline.cc cli/run_steps.cc ${ADIT_CLI_COMMANDS})
target_compile_definitions(adit PRIVATE ADIT_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_link_libraries(adit PRIVATE adit_core adit_planning CLI11::CLI11 nlohmann_json::nlohmann_json absl::status)
foreach(lib adit_client adit_server adit_backend adit_frontend adit_rbpf adit_sim)
  if(TARGET ${lib})
    target_link_libraries(adit PRIVATE ${lib})
  endif()
endforeach()
