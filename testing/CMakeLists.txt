# Code shared by the tests and the benchmarks (never by the product): whole pipelines in one
# process, so that a test and a benchmark measure the same thing.
#   adit_slam_pipeline: the front-end (RunLocalSlam) into a MapBuilderSink, no gRPC
#                       (slam_bench, sim_bench, place_recognition_bench, slam_pipeline_test).
#   adit_multi_robot:   several robots streaming through one embedded server
#                       (multi_robot_bench, multi_robot_test).
add_library(adit_slam_pipeline slam_pipeline.cc)
target_link_libraries(adit_slam_pipeline PUBLIC adit_frontend adit_backend absl::statusor)
add_library(adit_multi_robot multi_robot.cc)
target_link_libraries(adit_multi_robot PUBLIC adit_client adit_server adit_frontend adit_backend
                      absl::statusor)
