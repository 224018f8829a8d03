# Terrain, C-space and route planning (backend/planning).
adit_add_test(planning_terrain_test SOURCES terrain_test.cc LIBS adit_planning)
adit_add_test(planning_cspace_test SOURCES cspace_test.cc LIBS adit_planning)
adit_add_test(planning_planner_test SOURCES planner_test.cc LIBS adit_planning)
adit_add_test(planning_tiled_costs_test SOURCES tiled_costs_test.cc LIBS adit_planning adit_backend)
