# Front-end tests.
adit_add_test(frontend_options_test SOURCES frontend_options_test.cc LIBS adit_frontend)
adit_add_test(local_slam_test SOURCES local_slam_test.cc LIBS adit_frontend adit_sim)
adit_add_test(local_slam_driver_test SOURCES local_slam_driver_test.cc LIBS adit_frontend)
adit_add_test(key_frame_log_test SOURCES key_frame_log_test.cc LIBS adit_frontend adit_source_dir)
add_subdirectory(rbpf)
add_subdirectory(exploration)
