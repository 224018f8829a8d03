// Restart time of adit-server against the size of its store: for each size N, a store of N
// synthetic corridor submaps (bench/synthetic_submap.h; one robot) with the constraints and
// decisions a finished run leaves (sequential constraints, a loop-closure hypothesis every 10th
// submap with its decision, every submap marked decided), then MapServer::Start timed until it
// listens: the submaps are read and parsed and restored with their stored decisions in one
// batch and one solve, without the loop-closure search. Prints one JSON object.
// With --behind B the store is that of a graph B submaps behind the uploads (the last B stored,
// not decided): the server serves once the decided ones are restored (seconds_to_listen, its
// health SERVING) while the B are searched behind it; --drain also times that backlog
// (seconds_backlog_drained, from the start).
//   restore_bench [--sizes 1000,2000,5000,10000] [--behind B] [--drain] [--cells-per-side C]
//                 [--points P] [--data DIR]
#include <chrono>
#include <filesystem>
#include <iostream>
#include <random>
#include <thread>

#include <unistd.h>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "bench/synthetic_submap.h"
#include "core/covariance.h"
#include "server/graph_worker.h"
#include "server/map_server.h"
#include "server/submap_store.h"

namespace {

using Clock = std::chrono::steady_clock;
double SecondsSince(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

// Writes the store a run of n submaps leaves behind, the graph `behind` submaps behind it.
absl::Status WriteStore(const std::string& dir, int n, int behind, int side, int points) {
  auto store = adit::server::SubmapStore::Open(dir);
  if (!store.ok()) return store.status();
  auto robot = (*store)->GetOrCreateRobot("alpha");
  if (!robot.ok()) return robot.status();
  std::mt19937 rng(1);
  std::vector<adit::backend::Constraint> constraints;
  int64_t next_id = 0;
  const int decided = std::max(0, n - behind);
  for (int i = 0; i < n; ++i) {
    const adit::v1::Submap s = adit::bench::MakeSubmap("alpha", i, side, points, rng);
    auto put = (*store)->PutSubmap(*robot, i, s.SerializeAsString());
    if (!put.ok()) return put.status();
    if (i >= decided) continue;  // stored, not yet in the graph
    if (i > 0) {
      adit::backend::Constraint c;
      c.id.value = next_id++;
      c.from = {*robot, i - 1};
      c.to = {*robot, i};
      c.from_to = adit::core::Pose2(5.0, 0, 0);
      c.information = adit::core::InverseSpd(adit::core::DiagonalCovariance(0.1, 0.1, 0.045));
      constraints.push_back(c);
    }
    if (i >= 20 && i % 10 == 0) {  // a decided hypothesis back to a submap 20 earlier
      adit::backend::Constraint c;
      c.id.value = next_id++;
      c.from = {*robot, i - 20};
      c.to = {*robot, i};
      c.from_to = adit::core::Pose2(100.0, 0, 0);
      c.information = adit::core::InverseSpd(adit::core::DiagonalCovariance(0.05, 0.05, 0.01));
      c.type = adit::backend::ConstraintType::kLoopClosure;
      c.status = (i / 10) % 7 == 0 ? adit::backend::ConstraintStatus::kRejected
                                   : adit::backend::ConstraintStatus::kActive;
      c.level = i / 10;
      c.accept_cost = 1.0;
      constraints.push_back(c);
    }
  }
  return (*store)->PutConstraints(constraints, std::make_pair(*robot, int64_t{decided}));
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"adit-server restart time against store size (JSON)"};
  std::vector<int> sizes = {1000, 2000, 5000, 10000};
  int side = 100, points = 1000, behind = 0;
  bool drain = false;
  std::string data;
  app.add_option("--sizes", sizes, "store sizes (submaps)")->delimiter(',');
  app.add_option("--behind", behind, "of each store, the last submaps not yet decided (a backlog)");
  app.add_flag("--drain", drain, "also time the backlog's search (WaitUntilIdle)");
  app.add_option("--cells-per-side", side, "submap grid side (cells, 0.05 m)");
  app.add_option("--points", points, "points per submap");
  app.add_option("--data", data, "scratch directory (default: a fresh temp dir, removed)");
  CLI11_PARSE(app, argc, argv);
  namespace fs = std::filesystem;
  const fs::path root = data.empty() ? fs::temp_directory_path() / ("adit_restore_bench_" + std::to_string(getpid()))
                                     : fs::path(data);
  nlohmann::json out;
  out["cells_per_side"] = side;
  out["points"] = points;
  out["machine_cores"] = std::thread::hardware_concurrency();
  for (int n : sizes) {
    const fs::path dir = root / std::to_string(n);
    fs::remove_all(dir);
    std::cerr << "restore_bench: writing " << n << " submaps..." << std::endl;
    auto t0 = Clock::now();
    if (absl::Status s = WriteStore(dir.string(), n, behind, side, points); !s.ok()) {
      std::cerr << "restore_bench: " << s << std::endl;
      return 1;
    }
    const double write_s = SecondsSince(t0);
    adit::server::ServerOptions options;
    options.listen_address = "127.0.0.1:0";
    options.data_dir = dir.string();
    options.announce = false;
    t0 = Clock::now();
    auto server = adit::server::MapServer::Start(options);
    if (!server.ok()) {
      std::cerr << "restore_bench: " << server.status() << std::endl;
      return 1;
    }
    const double start_s = SecondsSince(t0);
    const adit::server::GraphWorkerStats stats = (*server)->worker().stats();
    const auto snapshot = (*server)->snapshot();
    int64_t queued = 0;
    for (const auto& [robot, q] : (*server)->worker().QueuedByRobot()) queued += q;
    double drained_s = -1;
    if (drain) {
      (*server)->WaitUntilIdle();
      drained_s = SecondsSince(t0);
    }
    int64_t active = 0;
    for (const auto& c : snapshot->constraints) active += c.status == adit::backend::ConstraintStatus::kActive;
    const double mb = double(fs::file_size(dir / adit::server::SubmapStore::kFileName)) / 1e6;
    std::cerr << "restore_bench: " << n << " submaps (" << mb << " MB): listening after " << start_s
              << " s (restore batch " << stats.restore_seconds << " s)" << std::endl;
    out["runs"].push_back({{"submaps", n}, {"behind", behind}, {"queued_when_serving", queued},
                           {"seconds_backlog_drained", drained_s},
                           {"store_mb", mb}, {"seconds_write", write_s},
                           {"seconds_to_listen", start_s}, {"seconds_restore_batch", stats.restore_seconds},
                           {"restored", stats.restored}, {"searched", stats.processed - stats.restored},
                           {"failed", stats.failed}, {"nodes", snapshot->submap_poses.size()},
                           {"active_constraints", active}});
    (*server)->Shutdown();
    server->reset();
    fs::remove_all(dir);
  }
  if (data.empty()) fs::remove_all(root);
  std::cout << out.dump() << std::endl;
  return 0;
}
