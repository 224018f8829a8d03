// watch_bench: the operator's live view under load (issue 12). The intel log's submaps (made
// first by the front-end, then streamed at --speed × real time by their last scan's time) go
// into an embedded map server on 127.0.0.1:0 while W WatchMap clients follow the map and a
// reader asks GetMap for a 20 m × 20 m region and for the whole map (PNG) once per second.
// For each W of --watchers (default 0,1,20; a fresh server each):
//   - ack → visible: from a submap's acknowledgement to the first update at a watcher that shows
//     it in the graph (p50/p95), and optimisation → watcher: from the publication of the version
//     an update shows to its arrival (the update's seconds_since_optimized + transit), p50/p95;
//   - bytes per update (mean/p95) and updates per watcher;
//   - GetMap region and whole-map PNG times while the map changes, cut from the tiles (0.05 m)
//     and drawn from the submaps (0.050001 m: the same work as before the tiles), in the runs
//     with watchers (with 0 watchers nothing reads: the baseline of the graph worker's cost);
//   - the graph worker's cost: its busy time per submap (MapSnapshot::stats.last_update_s of
//     every version, read by a sampler: wall time, so it grows when the thread is preempted),
//     its threads' CPU time (graph_cpu_s: the threads named "adit-graph", i.e. the worker and
//     the solver threads it starts) and the time to drain the log, so 0 and 20 watchers compare
//     in one run; the publisher's CPU time and the whole process's (clients included);
//   - the publisher's time per view, split into decoding, drawing and encoding, and its
//     decoded-cells cache (--decoded-cache-mb, --publisher-nice, --min-redraw-interval set its
//     MapPublisherOptions; --watcher-nice lowers the in-process watchers' priority).
// Prints one JSON object (and writes it to --out).
#include <algorithm>
#include <atomic>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <mutex>
#include <sstream>
#include <thread>
#include <vector>

#include <sys/resource.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <grpcpp/create_channel.h>
#include <nlohmann/json.hpp>

#include "adit/v1/robot_service.grpc.pb.h"
#include "backend/backend_config.h"
#include "bench/stats.h"
#include "client/map_client.h"
#include "client/map_watch.h"
#include "core/carmen_reader.h"
#include "core/process_memory.h"
#include "frontend/frontend_options.h"
#include "frontend/local_slam.h"
#include "proto/convert.h"
#include "server/graph_worker.h"
#include "server/map_publisher.h"
#include "server/map_server.h"
#include "testing/source_dir.h"

namespace {

using adit::bench::Percentile;
using Clock = std::chrono::steady_clock;

double Seconds(Clock::duration d) { return std::chrono::duration<double>(d).count(); }

// CPU seconds (user + system) of this process's threads named `name` (/proc/self/task/*/comm;
// the graph worker names its thread "adit-graph", the publisher "adit-publisher"), or of the
// whole process for an empty name. Linux only; -1 when /proc cannot be read.
double ThreadCpuSeconds(const std::string& name) {
  const double tick = double(sysconf(_SC_CLK_TCK));
  const auto cpu_of = [&](const std::filesystem::path& stat_path) {
    std::ifstream in(stat_path);
    std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    const size_t close = text.rfind(')');  // comm may hold spaces
    if (close == std::string::npos) return -1.0;
    std::istringstream fields(text.substr(close + 2));
    std::string f;
    double utime = 0, stime = 0;
    for (int i = 3; i <= 15 && fields >> f; ++i) {  // field 3 = state; 14 utime, 15 stime
      if (i == 14) utime = std::stod(f);
      if (i == 15) stime = std::stod(f);
    }
    return (utime + stime) / tick;
  };
  if (name.empty()) return cpu_of("/proc/self/stat");
  double total = 0;
  bool found = false;
  std::error_code error;
  for (const auto& task : std::filesystem::directory_iterator("/proc/self/task", error)) {
    std::ifstream comm(task.path() / "comm");
    std::string line;
    std::getline(comm, line);
    if (line != name) continue;
    const double s = cpu_of(task.path() / "stat");
    if (s >= 0) {
      total += s;
      found = true;
    }
  }
  return found ? total : -1.0;
}

nlohmann::json Summary(const std::vector<double>& v, double scale = 1.0) {
  double sum = 0;
  for (double x : v) sum += x;
  return {{"n", v.size()},
          {"mean", v.empty() ? -1 : scale * sum / double(v.size())},
          {"p50", v.empty() ? -1 : scale * Percentile(v, 0.5)},
          {"p95", v.empty() ? -1 : scale * Percentile(v, 0.95)},
          {"max", v.empty() ? -1 : scale * *std::max_element(v.begin(), v.end())}};
}

struct WatcherLog {
  std::vector<std::pair<Clock::time_point, int64_t>> seen;  // arrival, submaps in graph
  std::vector<double> bytes, latency_s;
  int64_t updates = 0;
};

nlohmann::json RunOnce(const std::vector<adit::v1::Submap>& submaps, int watchers, double speed,
                       const std::string& data_dir, double interval_s,
                       const adit::server::MapPublisherOptions& publisher_options,
                       int watcher_nice, bool read_maps) {
  std::filesystem::remove_all(data_dir);
  adit::server::ServerOptions options;
  options.data_dir = data_dir;
  options.listen_address = "127.0.0.1:0";
  options.announce = false;
  options.map_publisher = publisher_options;
  const adit::backend::BackendConfig backend;
  options.map_builder = backend.map_builder;
  options.loop_closure = backend.loop_closure;
  auto server = adit::server::MapServer::Start(options);
  if (!server.ok()) throw std::runtime_error(std::string(server.status().message()));
  adit::client::ClientOptions client_options;
  client_options.server = (*server)->address();
  auto client = adit::client::MapClient::Connect(client_options);
  if (!client.ok()) throw std::runtime_error(std::string(client.status().message()));

  const double process_cpu_before_s = ThreadCpuSeconds("");
  std::atomic<bool> stop{false};
  // Watchers.
  std::vector<WatcherLog> logs(static_cast<size_t>(watchers));
  std::vector<std::unique_ptr<adit::client::MapWatch>> streams;
  std::vector<std::thread> threads;
  for (int w = 0; w < watchers; ++w) {
    adit::client::WatchQuery query;
    query.min_interval_s = interval_s;
    auto watch = adit::client::MapWatch::Open(**client, query);
    if (!watch.ok()) throw std::runtime_error(std::string(watch.status().message()));
    streams.push_back(std::move(*watch));
  }
  for (int w = 0; w < watchers; ++w) {
    threads.emplace_back([&, w] {
      // The watchers stand in for clients on other machines: --watcher-nice keeps their
      // decoding off the server's share of the cores (this thread only).
      if (watcher_nice != 0) setpriority(PRIO_PROCESS, static_cast<id_t>(gettid()), watcher_nice);
      adit::client::LiveMap live;
      adit::v1::WatchMapUpdate update;
      while (streams[size_t(w)]->Next(&update)) {
        const Clock::time_point now = Clock::now();
        WatcherLog& log = logs[size_t(w)];
        ++log.updates;
        log.bytes.push_back(double(update.ByteSizeLong()));
        log.latency_s.push_back(update.seconds_since_optimized());
        log.seen.emplace_back(now, update.robots_size() > 0 ? update.robots(0).submaps_in_graph() : 0);
        live.Apply(update).IgnoreError();
      }
      streams[size_t(w)]->Finish().IgnoreError();
    });
  }
  // The graph worker's busy time: every version's last_update_s, sampled.
  std::vector<double> update_s;
  std::thread sampler([&] {
    uint64_t version = 0;
    while (!stop.load()) {
      auto snapshot = (*server)->worker().WaitForSnapshotAfter(
          version, Clock::now() + std::chrono::milliseconds(100));
      if (snapshot->version > version) {
        version = snapshot->version;
        update_s.push_back(snapshot->stats.last_update_s);
      }
    }
  });
  // A reader: region and whole map, once per second.
  std::vector<double> region_tiles_s, whole_tiles_s, whole_submaps_s, region_submaps_s;
  std::thread reader([&] {
    while (read_maps && watchers > 0 && !stop.load()) {  // 0 watchers: the baseline, nothing reads
      const auto snapshot = (*server)->snapshot();
      if (!snapshot->submaps.empty()) {
        for (double resolution : {0.05, 0.050001}) {
          adit::client::MapQuery query;
          query.format = adit::client::MapFormat::kPng;
          query.resolution_m = resolution;
          auto t0 = Clock::now();
          if ((*client)->GetMap(query).ok()) {
            (resolution == 0.05 ? whole_tiles_s : whole_submaps_s).push_back(Seconds(Clock::now() - t0));
          }
          const auto& pose = snapshot->submap_poses.rbegin()->second;  // around the newest
          query.region = adit::client::Region{pose.x() - 10, pose.y() - 10, pose.x() + 10, pose.y() + 10};
          t0 = Clock::now();
          if ((*client)->GetMap(query).ok()) {
            (resolution == 0.05 ? region_tiles_s : region_submaps_s).push_back(Seconds(Clock::now() - t0));
          }
        }
      }
      for (int i = 0; i < 10 && !stop.load(); ++i) std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
  });

  // Stream the submaps at `speed` × real time (0: as fast as acknowledged).
  auto channel = grpc::CreateChannel((*server)->address(), grpc::InsecureChannelCredentials());
  auto stub = adit::v1::RobotService::NewStub(channel);
  grpc::ClientContext context;
  auto stream = stub->UploadSubmaps(&context);
  std::vector<Clock::time_point> acked;
  const Clock::time_point start = Clock::now();
  const double t_first = submaps.front().last_scan_time_s();
  for (const adit::v1::Submap& submap : submaps) {
    if (speed > 0) {
      std::this_thread::sleep_until(
          start + std::chrono::duration_cast<Clock::duration>(
                      std::chrono::duration<double>((submap.last_scan_time_s() - t_first) / speed)));
    }
    adit::v1::UploadSubmapsRequest request;
    *request.mutable_submap() = submap;
    adit::v1::UploadSubmapsResponse response;
    if (!stream->Write(request) || !stream->Read(&response) || response.code() != 0) {
      throw std::runtime_error("upload failed: " + response.message());
    }
    acked.push_back(Clock::now());
  }
  stream->WritesDone();
  stream->Finish().ok();
  const double stream_s = Seconds(Clock::now() - start);
  (*server)->WaitUntilIdle();
  const double drained_s = Seconds(Clock::now() - start);
  // Let the watchers see the last version, then stop everything.
  if (watchers > 0) {
    const uint64_t last = (*server)->snapshot()->version;
    (*server)->publisher().WaitNewer(last - 1, Clock::now() + std::chrono::seconds(10));
    std::this_thread::sleep_for(std::chrono::duration<double>(2 * interval_s + 0.2));
  }
  stop.store(true);
  for (auto& s : streams) s->Cancel();
  for (auto& t : threads) t.join();
  sampler.join();
  reader.join();
  const adit::server::MapPublisherStats publisher = (*server)->publisher().stats();
  const double graph_cpu_s = ThreadCpuSeconds("adit-graph");
  const double publisher_cpu_s = ThreadCpuSeconds("adit-publisher");
  const double process_cpu_s = ThreadCpuSeconds("") - process_cpu_before_s;

  // ack → visible at watcher 0 (the others are alike).
  std::vector<double> visible_s;
  if (watchers > 0) {
    const auto& seen = logs[0].seen;
    size_t k = 0;
    for (size_t i = 0; i < acked.size(); ++i) {
      while (k < seen.size() && seen[k].second < int64_t(i + 1)) ++k;
      if (k == seen.size()) break;
      visible_s.push_back(std::max(0.0, Seconds(seen[k].first - acked[i])));
    }
  }
  std::vector<double> bytes, latency;
  int64_t updates = 0;
  for (const WatcherLog& log : logs) {
    bytes.insert(bytes.end(), log.bytes.begin() + std::min<size_t>(1, log.bytes.size()), log.bytes.end());
    latency.insert(latency.end(), log.latency_s.begin(), log.latency_s.end());
    updates += log.updates;
  }
  nlohmann::json out;
  out["watchers"] = watchers;
  out["submaps"] = submaps.size();
  out["speed"] = speed;
  out["min_interval_s"] = interval_s;
  out["stream_s"] = stream_s;
  out["drained_s"] = drained_s;
  out["graph_update_ms"] = Summary(update_s, 1e3);
  // CPU seconds over the run (threads of this run's server; the process: everything, the
  // watchers' and reader's clients included).
  out["graph_cpu_s"] = graph_cpu_s;
  out["publisher_cpu_s"] = publisher_cpu_s;
  out["process_cpu_s"] = process_cpu_s;
  out["graph_busy_s"] = [&] { double s = 0; for (double x : update_s) s += x; return s; }();
  out["ack_to_visible_ms"] = Summary(visible_s, 1e3);
  out["optimized_to_sent_ms"] = Summary(latency, 1e3);
  out["bytes_per_update_after_first"] = Summary(bytes);
  out["first_update_bytes"] = watchers > 0 && !logs[0].bytes.empty() ? logs[0].bytes[0] : 0.0;
  out["updates_per_watcher"] = watchers > 0 ? double(updates) / watchers : 0.0;
  out["getmap_region_20m_tiles_ms"] = Summary(region_tiles_s, 1e3);
  out["getmap_region_20m_submaps_ms"] = Summary(region_submaps_s, 1e3);
  out["getmap_whole_png_tiles_ms"] = Summary(whole_tiles_s, 1e3);
  out["getmap_whole_png_submaps_ms"] = Summary(whole_submaps_s, 1e3);
  out["publisher"] = {{"views", publisher.views},
                      {"tiles_redrawn", publisher.tiles_redrawn},
                      {"total_update_s", publisher.total_update_s},
                      {"total_decode_s", publisher.total_decode_s},
                      {"total_draw_s", publisher.total_draw_s},
                      {"total_encode_s", publisher.total_encode_s},
                      {"update_ms", Summary(publisher.update_s, 1e3)}};
  out["publisher"]["decoded_cache"] = {{"hits", publisher.decoded_cache.hits},
                                       {"misses", publisher.decoded_cache.misses},
                                       {"evictions", publisher.decoded_cache.evictions},
                                       {"not_kept", publisher.decoded_cache.not_kept},
                                       {"mb", double(publisher.decoded_cache.bytes) / (1 << 20)}};
  out["watcher_nice"] = watcher_nice;
  out["read_maps"] = read_maps;
  out["publisher_options"] = {{"decoded_cache_mb", double(publisher_options.decoded_cache_bytes) / (1 << 20)},
                              {"nice", publisher_options.nice},
                              {"min_redraw_interval_s", publisher_options.min_redraw_interval_s}};
  out["rss_mb"] = adit::core::CurrentRssMb();
  (*server)->Shutdown();
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  adit::core::ReturnLargeAllocationsToSystem();
  CLI::App app("watch_bench: the live view (WatchMap, tiles, GetMap) while the intel log is mapped");
  std::string log_path =
      (std::filesystem::path(ADIT_SOURCE_DIR) / ".." / "shared" / "data" / "carmen" / "intel.clf.gz").string();
  std::vector<int> watchers = {0, 1, 20};
  double speed = 10, interval_s = 0.1;
  std::string out_path, data_dir = "/tmp/adit_watch_bench";
  app.add_option("--log", log_path, "CARMEN log")->capture_default_str();
  app.add_option("--watchers", watchers, "watcher counts, one run each")->delimiter(',');
  app.add_option("--speed", speed, "× real time (0 = as fast as acknowledged)")->capture_default_str();
  app.add_option("--min-interval", interval_s, "watchers' min_interval_s")->capture_default_str();
  app.add_option("--data-dir", data_dir, "the server's store (emptied)")->capture_default_str();
  app.add_option("--out", out_path, "also write the JSON here");
  adit::server::MapPublisherOptions publisher_options;
  int watcher_nice = 0;
  bool read_maps = true;
  app.add_option("--read-maps", read_maps,
                 "with watchers, also ask GetMap (region, whole map; tiles and submaps) once a second")
      ->capture_default_str();
  app.add_option("--watcher-nice", watcher_nice,
                 "nice value of the watchers' client threads (19: as if on other machines)")
      ->capture_default_str();
  double cache_mb = double(publisher_options.decoded_cache_bytes) / (1 << 20);
  app.add_option("--decoded-cache-mb", cache_mb, "publisher's decoded-cells cache (0: none)")
      ->capture_default_str();
  app.add_option("--publisher-nice", publisher_options.nice, "publisher thread's nice value")
      ->capture_default_str();
  app.add_option("--min-redraw-interval", publisher_options.min_redraw_interval_s,
                 "publisher: at most one redraw per this many seconds")
      ->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  publisher_options.decoded_cache_bytes = size_t(std::max(0.0, cache_mb) * (1 << 20));

  auto log = adit::core::ReadCarmenLog(log_path);
  if (!log.ok()) {
    std::cerr << "error: " << log.status().message() << "\n";
    return 1;
  }
  std::vector<adit::v1::Submap> submaps;
  {
    adit::frontend::FrontendOptions frontend;
    auto slam = adit::frontend::LocalSlam::Create(
        frontend, 0, [&](std::shared_ptr<const adit::core::Submap> submap) {
          adit::v1::Submap proto;
          adit::proto_convert::ToProto(*submap, "intel", &proto);
          submaps.push_back(std::move(proto));
        });
    if (!slam.ok()) {
      std::cerr << "error: " << slam.status().message() << "\n";
      return 1;
    }
    for (const auto& scan : log->scans) (*slam)->AddScan(scan).IgnoreError();
    (*slam)->Finish();
  }
  std::cerr << "watch_bench: " << submaps.size() << " submaps from " << log_path << "\n";
  nlohmann::json result;
  result["log"] = log_path;
  result["runs"] = nlohmann::json::array();
  for (int w : watchers) {
    std::cerr << "watch_bench: " << w << " watchers ...\n";
    result["runs"].push_back(RunOnce(submaps, w, speed, data_dir, interval_s, publisher_options, watcher_nice, read_maps));
  }
  const std::string text = result.dump(2);
  std::cout << text << "\n";
  if (!out_path.empty()) std::ofstream(out_path) << text << "\n";
  return 0;
}
