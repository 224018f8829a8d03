include(GoogleTest)

# adit_add_test(NAME SOURCES... LIBS ...): one GoogleTest executable registered with ctest.
function(adit_add_test name)
  cmake_parse_arguments(T "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${T_SOURCES})
  target_link_libraries(${name} PRIVATE ${T_LIBS} adit_source_dir GTest::gmock GTest::gtest_main)
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300)
endfunction()

add_subdirectory(core)
add_subdirectory(sim)
add_subdirectory(frontend)
add_subdirectory(backend)
add_subdirectory(server)
add_subdirectory(client)
add_subdirectory(fuzz)
