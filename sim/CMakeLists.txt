# sim module: 2-D worlds (procedural and from map images), laser and odometry models, a robot
# following waypoints, and the CARMEN log + ground truth it writes (`adit sim`).
add_library(adit_sim
  builtin_worlds.cc
  carmen_log_writer.cc
  laser_model.cc
  loop_world_path.cc
  odometry_model.cc
  robot_simulator.cc
  waypoint_follower.cc
  world3d.cc
  world.cc
  world_from_log.cc
)
target_link_libraries(adit_sim PUBLIC adit_core absl::status absl::statusor absl::strings)
# The closed exploration loop (sim/explore_run.h): the simulated robot, the RBPF, the frontier
# explorer and the planner (`adit explore`, bench/explore_bench).
add_library(adit_explore explore_run.cc)
target_link_libraries(adit_explore PUBLIC adit_sim adit_rbpf adit_planning adit_exploration
                      absl::statusor PRIVATE absl::strings)
