# Simulator tests: worlds, sensor and odometry models, the waypoint follower, the simulated log
# through core::CarmenReader, and the `adit sim` / `adit eval ate` commands with the real binary.
adit_add_test(sim_world_test SOURCES world_test.cc LIBS adit_sim)
adit_add_test(sim_laser_model_test SOURCES laser_model_test.cc LIBS adit_sim)
adit_add_test(sim_odometry_model_test SOURCES odometry_model_test.cc LIBS adit_sim)
adit_add_test(sim_waypoint_follower_test SOURCES waypoint_follower_test.cc LIBS adit_sim)
adit_add_test(sim_robot_simulator_test SOURCES robot_simulator_test.cc LIBS adit_sim)
adit_add_test(sim_cli_test SOURCES sim_cli_test.cc LIBS adit_core nlohmann_json::nlohmann_json)
target_compile_definitions(sim_cli_test PRIVATE ADIT_CLI_PATH="$<TARGET_FILE:adit>")
add_dependencies(sim_cli_test adit)
adit_add_test(sim_world_from_log_test SOURCES world_from_log_test.cc LIBS adit_sim)
adit_add_test(sim_explore_run_test SOURCES explore_run_test.cc LIBS adit_explore)
adit_add_test(sim_world3d_test SOURCES world3d_test.cc LIBS adit_sim)
adit_add_test(sim_blocked_corridor_test SOURCES blocked_corridor_test.cc LIBS adit_sim adit_planning)
