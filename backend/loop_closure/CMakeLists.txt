# Loop-closure search (candidate selection + matching, global search by submap descriptors),
# compiled into adit_backend.
target_sources(adit_backend PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/loop_closure_finder.cc
                                    ${CMAKE_CURRENT_SOURCE_DIR}/loop_closure_options.cc
                                    ${CMAKE_CURRENT_SOURCE_DIR}/map_agreement.cc
                                    ${CMAKE_CURRENT_SOURCE_DIR}/submap_descriptor.cc)
target_link_libraries(adit_backend PUBLIC adit_matching)
