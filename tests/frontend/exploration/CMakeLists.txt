# Exploration: frontiers and the frontier explorer's decisions on drawn grids.
adit_add_test(exploration_frontiers_test SOURCES frontiers_test.cc LIBS adit_exploration)
adit_add_test(exploration_frontier_explorer_test SOURCES frontier_explorer_test.cc LIBS adit_exploration)
adit_add_test(exploration_active_loop_closer_test SOURCES active_loop_closer_test.cc
              LIBS adit_exploration)
