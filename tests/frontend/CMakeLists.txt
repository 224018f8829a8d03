# Front-end and scan matching tests (tests/core/matching_test.cc is registered here so that it
# does not clash with tests/core/CMakeLists.txt).
adit_add_test(matching_test SOURCES ${PROJECT_SOURCE_DIR}/tests/core/matching_test.cc
              LIBS adit_matching adit_sim)
