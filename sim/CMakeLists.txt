# sim module: 2-D worlds and a laser model with seeded noise, for tests and the simulator.
add_library(adit_sim world.cc laser_model.cc)
target_link_libraries(adit_sim PUBLIC adit_core absl::status absl::statusor absl::strings)
