// Server throughput: durable submap acknowledgements per second through a real in-process
// adit-server on 127.0.0.1 (SQLite WAL + synchronous=FULL, so one fsync per submap; or with
// --postgres the PostgreSQL store on a server of its own, testing/postgres_fixture.h: one WAL
// flush per submap), the ack latency of one-at-a-time uploads, the graph worker's time to
// absorb them, and GetMap latency. Synthetic submaps of a straight corridor (sizes set by
// flags). Prints one JSON object.
//   server_upload_bench [--submaps N] [--cells-per-side C] [--points P] [--data DIR | --postgres]
#include <algorithm>
#include <chrono>
#include <filesystem>
#include <iostream>
#include <random>
#include <thread>

#include <unistd.h>

#include <CLI/CLI.hpp>
#include <grpcpp/create_channel.h>
#include <nlohmann/json.hpp>

#include "adit/v1/map_service.grpc.pb.h"
#include "adit/v1/robot_service.grpc.pb.h"
#include "bench/stats.h"
#include "bench/synthetic_submap.h"
#include "server/map_server.h"
#include "server/submap_store.h"
#include "testing/postgres_fixture.h"

namespace {

using adit::bench::Percentile;
using Clock = std::chrono::steady_clock;
double Seconds(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double>(b - a).count();
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"adit-server upload and query throughput (JSON on the last line)"};
  int submaps = 200, side = 300, points = 4000;
  std::string data_dir;
  app.add_option("--submaps", submaps, "submaps per phase")->capture_default_str();
  app.add_option("--cells-per-side", side, "submap grid side (cells, 0.05 m)")->capture_default_str();
  app.add_option("--points", points, "points per submap")->capture_default_str();
  app.add_option("--data", data_dir, "data directory (default: a fresh temp dir, removed)");
  bool postgres = false;
  app.add_flag("--postgres", postgres,
               "the PostgreSQL store, on a PostgreSQL server started for the run (initdb in a "
               "temp dir; Debian's postgresql package)");
  CLI11_PARSE(app, argc, argv);
  std::unique_ptr<adit::bench::PostgresServer> pg;
  adit::server::ServerOptions options;
  if (postgres) {
    auto started = adit::bench::PostgresServer::Start();
    auto uri = started.ok() ? (*started)->CreateDatabase() : started.status();
    if (!uri.ok()) {
      std::cerr << "server_upload_bench: " << uri.status() << "\n";
      return 1;
    }
    pg = std::move(*started);
    options.store = *uri;
  }
  const bool temp = data_dir.empty();
  if (temp) {
    data_dir = (std::filesystem::temp_directory_path() /
                ("adit_server_bench_" + std::to_string(getpid())))
                   .string();
  }
  std::filesystem::remove_all(data_dir);
  if (!postgres) options.data_dir = data_dir;
  options.listen_address = "127.0.0.1:0";
  options.announce = false;
  auto server = adit::server::MapServer::Start(options);
  if (!server.ok()) {
    std::cerr << "server_upload_bench: " << server.status() << "\n";
    return 1;
  }
  grpc::ChannelArguments channel_args;
  channel_args.SetMaxReceiveMessageSize(options.max_send_message_bytes);  // whole maps come back
  auto channel = grpc::CreateCustomChannel((*server)->address(), grpc::InsecureChannelCredentials(),
                                           channel_args);
  auto robot = adit::v1::RobotService::NewStub(channel);
  auto map = adit::v1::MapService::NewStub(channel);
  std::mt19937 rng(7);
  std::vector<adit::v1::Submap> a, b;
  for (int i = 0; i < submaps; ++i) a.push_back(adit::bench::MakeSubmap("alpha", i, side, points, rng));
  for (int i = 0; i < submaps; ++i) b.push_back(adit::bench::MakeSubmap("beta", i, side, points, rng));
  const size_t bytes = a[0].ByteSizeLong();

  // Phase 1: pipelined (all sent, then acks read).
  const auto t0 = Clock::now();
  {
    grpc::ClientContext ctx;
    auto stream = robot->UploadSubmaps(&ctx);
    std::thread writer([&] {
      for (const auto& s : a) {
        adit::v1::UploadSubmapsRequest r;
        *r.mutable_submap() = s;
        stream->Write(r);
      }
      stream->WritesDone();
    });
    adit::v1::UploadSubmapsResponse resp;
    int ok = 0;
    while (stream->Read(&resp)) ok += resp.code() == 0;
    writer.join();
    stream->Finish();
    if (ok != submaps) {
      std::cerr << "server_upload_bench: only " << ok << " acks\n";
      return 1;
    }
  }
  const auto t1 = Clock::now();
  // Phase 2: one at a time (ack latency).
  std::vector<double> latency_ms;
  {
    grpc::ClientContext ctx;
    auto stream = robot->UploadSubmaps(&ctx);
    for (const auto& s : b) {
      adit::v1::UploadSubmapsRequest r;
      *r.mutable_submap() = s;
      const auto s0 = Clock::now();
      stream->Write(r);
      adit::v1::UploadSubmapsResponse resp;
      stream->Read(&resp);
      latency_ms.push_back(1e3 * Seconds(s0, Clock::now()));
    }
    stream->WritesDone();
    stream->Finish();
  }
  const auto t2 = Clock::now();
  (*server)->WaitUntilIdle();
  const auto t3 = Clock::now();

  auto get_map = [&](adit::v1::MapFormat format) {
    adit::v1::GetMapRequest req;
    req.set_format(format);
    adit::v1::GetMapResponse resp;
    grpc::ClientContext ctx;
    const auto s0 = Clock::now();
    const auto status = map->GetMap(&ctx, req, &resp);
    const double ms = 1e3 * Seconds(s0, Clock::now());
    if (!status.ok()) std::cerr << "server_upload_bench: GetMap: " << status.error_message() << "\n";
    return std::pair{status.ok() ? ms : -1.0,
                     int64_t(resp.geometry().width()) * resp.geometry().height()};
  };
  const auto [grid_cold_ms, map_cells] = get_map(adit::v1::MAP_FORMAT_GRID);
  const auto [grid_cached_ms, unused] = get_map(adit::v1::MAP_FORMAT_GRID);
  const auto [png_ms, unused2] = get_map(adit::v1::MAP_FORMAT_PNG);
  std::error_code ec;
  const double db_mb = postgres ? -1.0
                                : double(std::filesystem::file_size(
                                      std::filesystem::path(data_dir) / "adit.sqlite3", ec)) /
                                      1e6;
  (*server)->Shutdown();
  server->reset();
  if (temp) std::filesystem::remove_all(data_dir);

  char host[256] = {};
  gethostname(host, sizeof(host) - 1);
  nlohmann::json out = {
      {"machine", host},
      {"cpus", std::thread::hardware_concurrency()},
      {"store", postgres ? "postgresql" : "sqlite"},
      {"submaps_per_phase", submaps},
      {"submap_bytes", bytes},
      {"grid_cells_per_submap", side * side},
      {"points_per_submap", points},
      {"pipelined_acks_per_s", submaps / Seconds(t0, t1)},
      {"lockstep_acks_per_s", submaps / Seconds(t1, t2)},
      {"ack_latency_p50_ms", Percentile(latency_ms, 0.5)},
      {"ack_latency_p99_ms", Percentile(latency_ms, 0.99)},
      {"graph_worker_catch_up_s", Seconds(t2, t3)},
      {"getmap_grid_cold_ms", grid_cold_ms},
      {"getmap_grid_cached_ms", grid_cached_ms},
      {"getmap_png_ms", png_ms},
      {"map_cells", map_cells},
      {"db_mb", db_mb},
  };
  std::cout << out.dump() << std::endl;
  return 0;
}
