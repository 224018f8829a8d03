# Code shared by the tests and the benchmarks (never by the product): whole pipelines in one
# process, so that a test and a benchmark measure the same thing.
#   adit_slam_pipeline: the front-end (RunLocalSlam) into a MapBuilderSink, no gRPC
#                       (slam_bench, sim_bench, place_recognition_bench, slam_pipeline_test).
#   adit_multi_robot:   several robots streaming through one embedded server, or interleaved
#                       into one map builder (deterministic; join_bench)
#                       (multi_robot_bench, multi_robot_test).
# adit_source_dir: the source root for tests and benchmarks (testing/source_dir.h).
add_library(adit_source_dir source_dir.cc)
target_compile_definitions(adit_source_dir PRIVATE ADIT_SOURCE_DIR_PATH="${PROJECT_SOURCE_DIR}")
target_include_directories(adit_source_dir PUBLIC ${PROJECT_SOURCE_DIR})
add_library(adit_slam_pipeline slam_pipeline.cc)
target_link_libraries(adit_slam_pipeline PUBLIC adit_frontend adit_backend absl::statusor)
add_library(adit_multi_robot multi_robot.cc)
target_link_libraries(adit_multi_robot PUBLIC adit_client adit_server adit_frontend adit_backend
                      absl::statusor)
#   adit_join_score:    whether joined robots are joined in the right place (join_bench, its test).
add_library(adit_join_score join_score.cc)
target_link_libraries(adit_join_score PUBLIC adit_core)
#   adit_revisit_score: whether the revisits after long traversals were closed (revisit_bench, its test).
add_library(adit_revisit_score revisit_score.cc)
target_link_libraries(adit_revisit_score PUBLIC adit_backend adit_core)
#   adit_postgres_fixture: a real PostgreSQL server in a temporary directory for the PostgreSQL
#                       store's tests and server_upload_bench --postgres (postgresql package).
add_library(adit_postgres_fixture postgres_fixture.cc)
target_link_libraries(adit_postgres_fixture PUBLIC absl::status absl::statusor
                      PRIVATE PkgConfig::LIBPQ GTest::gtest absl::strings)
target_include_directories(adit_postgres_fixture PUBLIC ${PROJECT_SOURCE_DIR})
