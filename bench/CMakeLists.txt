# Benchmarks: executables that print JSON; never part of the test suite. The code they share
# with the tests is in testing/.
add_executable(posegraph_bench posegraph_bench.cc)
target_link_libraries(posegraph_bench PRIVATE adit_backend CLI11::CLI11 nlohmann_json::nlohmann_json)
target_link_libraries(posegraph_bench PRIVATE adit_source_dir)
add_executable(slam_bench slam_bench.cc)
target_link_libraries(slam_bench PRIVATE adit_slam_pipeline adit_frontend adit_backend CLI11::CLI11
                      nlohmann_json::nlohmann_json)
target_link_libraries(slam_bench PRIVATE adit_source_dir)
add_executable(server_upload_bench server_upload_bench.cc)
target_link_libraries(server_upload_bench PRIVATE adit_server adit_postgres_fixture CLI11::CLI11
                      nlohmann_json::nlohmann_json)
add_executable(data_association_bench data_association_bench.cc)
target_link_libraries(data_association_bench PRIVATE adit_backend CLI11::CLI11 nlohmann_json::nlohmann_json)
target_link_libraries(data_association_bench PRIVATE adit_source_dir)
add_executable(restore_bench restore_bench.cc)
target_link_libraries(restore_bench PRIVATE adit_server CLI11::CLI11 nlohmann_json::nlohmann_json)
add_executable(multi_robot_bench multi_robot_bench.cc)
target_link_libraries(multi_robot_bench PRIVATE adit_multi_robot adit_core CLI11::CLI11 nlohmann_json::nlohmann_json)
target_link_libraries(multi_robot_bench PRIVATE adit_source_dir)
# The simulated worlds mapped by the in-process pipeline and scored against ground truth (ATE).
add_executable(sim_bench sim_bench.cc)
target_link_libraries(sim_bench PRIVATE adit_slam_pipeline adit_sim adit_core CLI11::CLI11
                      nlohmann_json::nlohmann_json)
add_executable(plan_bench plan_bench.cc)
target_link_libraries(plan_bench PRIVATE adit_planning adit_client adit_core CLI11::CLI11 nlohmann_json::nlohmann_json)
# The RBPF mapper on intel/aces/fr079 (seed 000 Fig. 6).
add_executable(rbpf_bench rbpf_bench.cc neff_plot.cc)
target_link_libraries(rbpf_bench PRIVATE adit_rbpf CLI11::CLI11 nlohmann_json::nlohmann_json)
target_link_libraries(rbpf_bench PRIVATE adit_source_dir)
# The live view (WatchMap, tiles, GetMap) while the intel log is mapped (issue 12).
add_executable(watch_bench watch_bench.cc)
target_link_libraries(watch_bench PRIVATE adit_client adit_server adit_frontend adit_backend adit_core
                      CLI11::CLI11 nlohmann_json::nlohmann_json)
target_link_libraries(watch_bench PRIVATE adit_source_dir)
# Soak: robots streaming at a multiple of real time, readers querying; queue, RSS, ack latency.
add_executable(soak_bench soak_bench.cc soak_plot.cc)
target_link_libraries(soak_bench PRIVATE adit_server adit_frontend adit_proto_convert adit_core
                      CLI11::CLI11 nlohmann_json::nlohmann_json)
target_link_libraries(soak_bench PRIVATE adit_source_dir)
# Place recognition of the join search against the truth of a single-robot run.
add_executable(place_recognition_bench place_recognition_bench.cc)
target_link_libraries(place_recognition_bench PRIVATE adit_slam_pipeline adit_backend adit_core CLI11::CLI11
                      nlohmann_json::nlohmann_json)
target_link_libraries(place_recognition_bench PRIVATE adit_source_dir)
# Issue 27's unauthenticated attacks on the web port (plain sockets): RSS and probe latencies.
add_executable(http_attack http_attack.cc)
target_link_libraries(http_attack PRIVATE CLI11::CLI11 nlohmann_json::nlohmann_json Threads::Threads)
# Issue 27's read-call cases (PlanRoute, /api/watch, GetTrajectories) against the read budget.
add_executable(read_budget_bench read_budget_bench.cc)
target_link_libraries(read_budget_bench PRIVATE adit_server PkgConfig::HTTPLIB CLI11::CLI11
                      nlohmann_json::nlohmann_json)
# Joins of robots cut from the corrected CARMEN logs, scored against their corrected poses.
add_executable(join_bench join_bench.cc)
target_link_libraries(join_bench PRIVATE adit_multi_robot adit_join_score adit_core CLI11::CLI11
                      nlohmann_json::nlohmann_json)
target_link_libraries(join_bench PRIVATE adit_source_dir)
# The server's goal decision for a fleet on a large map (issue 25).
add_executable(fleet_bench fleet_bench.cc)
target_link_libraries(fleet_bench PRIVATE adit_server CLI11::CLI11 nlohmann_json::nlohmann_json)
# Revisits after long traversals (issue 28 item 3): closed by the final graph, against the truth.
add_executable(revisit_bench revisit_bench.cc)
target_link_libraries(revisit_bench PRIVATE adit_slam_pipeline adit_revisit_score adit_backend adit_core
                      CLI11::CLI11 nlohmann_json::nlohmann_json)
target_link_libraries(revisit_bench PRIVATE adit_source_dir)
# Seed 001's exploration experiments: active loop closing against frontier-only (issue 24).
add_executable(explore_bench explore_bench.cc)
target_link_libraries(explore_bench PRIVATE adit_explore adit_core CLI11::CLI11
                      nlohmann_json::nlohmann_json)
