# frontend module: the robot-side local trajectory builder (scan-to-submap matching, submaps)
# and the loop that drives scans through it into a core::SubmapSink.
add_library(adit_frontend frontend_options.cc local_slam.cc local_slam_driver.cc scan_return_filter.cc
            submap_builder.cc)
target_link_libraries(adit_frontend PUBLIC adit_core adit_matching absl::status absl::statusor
                      nlohmann_json::nlohmann_json PRIVATE absl::strings Threads::Threads)
add_subdirectory(rbpf)
add_subdirectory(exploration)
