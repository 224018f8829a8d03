# frontend module: the robot-side local trajectory builder (scan-to-submap matching, submaps).
add_library(adit_frontend frontend_options.cc local_slam.cc)
target_link_libraries(adit_frontend PUBLIC adit_core adit_matching absl::status absl::statusor
                      nlohmann_json::nlohmann_json PRIVATE absl::strings)
