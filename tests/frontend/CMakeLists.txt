# Front-end and scan matching tests (tests/core/matching_test.cc is registered here so that it
# does not clash with tests/core/CMakeLists.txt).
adit_add_test(matching_test SOURCES ${PROJECT_SOURCE_DIR}/tests/core/matching_test.cc
              LIBS adit_matching adit_sim)
adit_add_test(frontend_options_test SOURCES frontend_options_test.cc LIBS adit_frontend)
adit_add_test(local_slam_test SOURCES local_slam_test.cc LIBS adit_frontend adit_sim)
adit_add_test(local_slam_driver_test SOURCES local_slam_driver_test.cc LIBS adit_frontend)
add_subdirectory(rbpf)
