# Back-end tests (pose graph, optimiser, initialisation, map builder).
adit_add_test(ceres_optimizer_test SOURCES ceres_optimizer_test.cc LIBS adit_backend)
adit_add_test(map_builder_test SOURCES map_builder_test.cc LIBS adit_backend)
adit_add_test(graph_optimize_test SOURCES graph_optimize_test.cc LIBS adit_backend)
adit_add_test(loop_closure_finder_test SOURCES loop_closure_finder_test.cc LIBS adit_backend adit_frontend adit_sim)
adit_add_test(slam_pipeline_test SOURCES slam_pipeline_test.cc ${PROJECT_SOURCE_DIR}/bench/slam_pipeline.cc LIBS adit_backend adit_frontend)
adit_add_test(backend_config_test SOURCES backend_config_test.cc LIBS adit_backend)
adit_add_test(graph_corrupt_test SOURCES graph_corrupt_test.cc LIBS adit_backend)
adit_add_test(data_association_test SOURCES data_association_test.cc LIBS adit_backend)
