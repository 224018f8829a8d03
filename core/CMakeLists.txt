add_library(adit_core
  ate.cc
  carmen_line.cc
  carmen_reader.cc
  covariance.cc
  g2o_io.cc
  grid_cells.cc
  grid_geometry.cc
  line_reader.cc
  log_split.cc
  laser_scan.cc
  map_io.cc
  occupancy_grid.cc
  odometry_perturb.cc
  pose2.cc
  process_memory.cc
  relations.cc
  thread_pool.cc
  tiled_occupancy_grid.cc
  trajectory_io.cc
)
target_include_directories(adit_core PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(adit_core PUBLIC Eigen3::Eigen absl::status absl::statusor absl::strings
                      absl::core_headers absl::synchronization Threads::Threads
                      PRIVATE ZLIB::ZLIB PNG::PNG)
add_subdirectory(matching)
