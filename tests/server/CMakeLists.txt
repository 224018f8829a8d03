# Tests of the proto conversion/validation and the gRPC server.
adit_add_test(proto_convert_test SOURCES convert_test.cc LIBS adit_proto_convert)
# A test binary with PostgreSQL tests (suites named *Postgres*, testing/postgres_fixture.h): its
# other tests are ctest entries of their own; the PostgreSQL ones run as one entry, NAME_postgres,
# so that the binary's one PostgreSQL server (initdb + pg_ctl, about a second) starts once.
function(adit_add_postgres_test name)
  cmake_parse_arguments(T "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${T_SOURCES})
  target_link_libraries(${name} PRIVATE ${T_LIBS} adit_postgres_fixture adit_source_dir
                        GTest::gmock GTest::gtest_main)
  gtest_discover_tests(${name} TEST_FILTER "-*Postgres*" DISCOVERY_TIMEOUT 60
                       PROPERTIES TIMEOUT 300)
  add_test(NAME ${name}_postgres COMMAND ${name} --gtest_filter=*Postgres*)
  set_tests_properties(${name}_postgres PROPERTIES TIMEOUT 300)
endfunction()

adit_add_postgres_test(server_submap_store_test SOURCES submap_store_test.cc LIBS adit_server)
adit_add_test(server_auth_test SOURCES auth_test.cc LIBS adit_server)
adit_add_test(server_memory_budget_test SOURCES memory_budget_test.cc LIBS adit_server)
adit_add_test(server_proto_json_test SOURCES proto_json_test.cc
              LIBS adit_server nlohmann_json::nlohmann_json)
adit_add_postgres_test(map_server_test SOURCES map_server_test.cc LIBS adit_server)
adit_add_test(server_process_test SOURCES server_process_test.cc LIBS adit_server)
target_compile_definitions(server_process_test PRIVATE ADIT_SERVER_BINARY="$<TARGET_FILE:adit-server>")
add_dependencies(server_process_test adit-server)
adit_add_test(multi_robot_test SOURCES multi_robot_test.cc LIBS adit_multi_robot adit_core)
adit_add_test(plan_route_test SOURCES plan_route_test.cc LIBS adit_server)
adit_add_test(exploration_goals_test SOURCES exploration_goals_test.cc LIBS adit_server)
adit_add_test(exploration_service_test SOURCES exploration_service_test.cc LIBS adit_server)
adit_add_test(server_read_budget_test SOURCES read_budget_test.cc
              LIBS adit_server PkgConfig::HTTPLIB)
adit_add_test(watch_map_test SOURCES watch_map_test.cc LIBS adit_server adit_client)
adit_add_test(web_server_test SOURCES web_server_test.cc
              LIBS adit_server PkgConfig::HTTPLIB nlohmann_json::nlohmann_json)
# The page in a real browser: Debian's chromium-headless-shell (scripts/install-deps.sh); the
# test fails naming the package when it is missing.
find_program(ADIT_CHROMIUM NAMES chromium-headless-shell chromium
             DOC "headless Chromium for tests/server/web_page_test")
adit_add_test(web_page_test SOURCES web_page_test.cc headless_browser.cc
              LIBS adit_server adit_frontend adit_core nlohmann_json::nlohmann_json)
target_compile_definitions(web_page_test PRIVATE ADIT_CHROMIUM="${ADIT_CHROMIUM}")
# Not a test: the screenshot of docs/live-view.md (tests/server/web_screenshot.cc).
add_executable(web_screenshot web_screenshot.cc headless_browser.cc)
target_link_libraries(web_screenshot PRIVATE adit_core nlohmann_json::nlohmann_json absl::strings absl::status absl::statusor)
target_include_directories(web_screenshot PRIVATE ${PROJECT_SOURCE_DIR})
target_compile_definitions(web_screenshot PRIVATE ADIT_CHROMIUM="${ADIT_CHROMIUM}")
