# Scan matching primitives shared by the robot-side front-end and the server-side loop-closure
# search: probability grids, grid insertion, correlative branch-and-bound search, Ceres refinement.
add_library(adit_matching
  ceres_scan_matcher.cc
  correlative_scan_matcher.cc
  probability_grid.cc
  probability_grid_inserter.cc
  point_cloud_filter.cc
)
target_link_libraries(adit_matching PUBLIC adit_core Ceres::ceres)
