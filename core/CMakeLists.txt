add_library(adit_core
  covariance.cc
  line_reader.cc
  laser_scan.cc
  occupancy_grid.cc
  pose2.cc
)
target_include_directories(adit_core PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(adit_core PUBLIC Eigen3::Eigen absl::status absl::statusor absl::strings PRIVATE ZLIB::ZLIB PNG::PNG)
add_subdirectory(matching)
