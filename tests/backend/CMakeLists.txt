# Back-end tests (pose graph, optimiser, initialisation, map builder).
adit_add_test(ceres_optimizer_test SOURCES ceres_optimizer_test.cc LIBS adit_backend)
