# Loop-closure search (candidate selection + matching), compiled into adit_backend.
target_sources(adit_backend PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/loop_closure_finder.cc)
target_link_libraries(adit_backend PUBLIC adit_matching)
