# Exploration (robot side): the explorer's grid, frontiers with their utility, and the frontier
# explorer's decisions over time (docs/design.md "Exploration").
add_library(adit_exploration exploration_grid.cc frontiers.cc frontier_explorer.cc)
target_link_libraries(adit_exploration PUBLIC adit_core absl::status PRIVATE absl::strings
                      absl::str_format)
