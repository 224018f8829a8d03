# Exploration (robot side): the explorer's grid, frontiers with their utility, and the frontier
# explorer's decisions over time, the topological maps and active loop closing (seed 001)
# (docs/design.md "Exploration").
add_library(adit_exploration exploration_grid.cc frontiers.cc frontier_explorer.cc
            topological_map.cc active_loop_closer.cc)
target_link_libraries(adit_exploration PUBLIC adit_core absl::status PRIVATE absl::strings
                      absl::str_format)
