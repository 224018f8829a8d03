# bench module
add_executable(posegraph_bench posegraph_bench.cc)
target_link_libraries(posegraph_bench PRIVATE adit_backend CLI11::CLI11 nlohmann_json::nlohmann_json)
target_compile_definitions(posegraph_bench PRIVATE ADIT_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_executable(slam_bench slam_bench.cc slam_pipeline.cc)
target_link_libraries(slam_bench PRIVATE adit_frontend adit_backend CLI11::CLI11 nlohmann_json::nlohmann_json)
target_compile_definitions(slam_bench PRIVATE ADIT_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_executable(server_upload_bench server_upload_bench.cc)
target_link_libraries(server_upload_bench PRIVATE adit_server CLI11::CLI11 nlohmann_json::nlohmann_json)
