// Soak: several robots stream submaps into one in-process adit-server (127.0.0.1, port 0, its
// own store in a temp dir) at a multiple of real time for a fixed wall time, while readers
// query GetMap and GetTrajectories; every --sample_s seconds it records the graph worker's queue
// (acknowledged submaps not yet in the graph), this process's resident memory (server, robots
// and readers: core/process_memory.h), the submaps acknowledged and in the graph, and the ack
// latency (write of a request -> its ack, per submap) p50 / p95 over the interval. Prints one
// JSON object, writes the samples as a PNG (panels top to bottom: queue, RSS MB, ack p50 ms,
// ack p95 ms; bench/soak_plot.h).
//
// The robots' data: the log's scans go once through the front-end (frontend::RunLocalSlam, as
// `adit run`), giving N submaps; robot k streams them from submap k·N/R on, cyclically, with
// dense indices 0, 1, 2, ... and times shifted by one log duration per lap, so every robot starts
// somewhere else in the same building (unknown relative start) and keeps revisiting it. Across a
// lap boundary the sequential constraint is the front-end's local pose of the last submap to the
// first (its drift included); loop closures put it right. Each submap is sent when its last scan
// is due at `speed` × real time (the log's own timestamps), on the robot's own UploadSubmaps
// stream, and its ack awaited before the next (what client::SubmapUploader does when it keeps up).
//   soak_bench [--log L] [--robots 8] [--speed 10] [--duration_s 1800] [--sample_s 10]
//              [--readers 2] [--reader_period_s 2] [--png soak.png] [--json soak.json]
// Thread-safety: a program (one thread per robot and reader, one sampler).
#include <algorithm>
#include <atomic>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <mutex>
#include <thread>

#include <unistd.h>

#include <CLI/CLI.hpp>
#include <grpcpp/create_channel.h>
#include <nlohmann/json.hpp>

#include "adit/v1/map_service.grpc.pb.h"
#include "adit/v1/robot_service.grpc.pb.h"
#include "backend/backend_config.h"
#include "backend/stats_json.h"
#include "bench/soak_plot.h"
#include "bench/stats.h"
#include "core/carmen_reader.h"
#include "core/map_io.h"
#include "core/process_memory.h"
#include "core/submap_sink.h"
#include "frontend/local_slam_driver.h"
#include "proto/convert.h"
#include "server/graph_worker.h"
#include "server/map_publisher.h"
#include "server/map_server.h"
#include "testing/source_dir.h"

namespace {

using adit::bench::Percentile;
using Clock = std::chrono::steady_clock;
double SecondsSince(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

// Keeps the front-end's submaps.
class CollectingSink : public adit::core::SubmapSink {
 public:
  absl::Status Add(std::shared_ptr<const adit::core::Submap> submap) override {
    submaps.push_back(std::move(submap));
    return absl::OkStatus();
  }
  absl::Status Flush() override { return absl::OkStatus(); }
  const std::string& robot() const override { return name_; }
  std::vector<std::shared_ptr<const adit::core::Submap>> submaps;

 private:
  std::string name_ = "soak";
};

// Robot k's j-th submap (see the file comment), as the wire message.
adit::v1::Submap RobotSubmap(const std::vector<std::shared_ptr<const adit::core::Submap>>& base,
                             int64_t offset, int64_t j, double lap_s, const std::string& robot) {
  const int64_t n = int64_t(base.size());
  const int64_t b = (offset + j) % n;
  const int64_t lap = (offset + j) / n;
  adit::core::Submap s = *base[size_t(b)];
  s.id.index = j;
  const double shift = double(lap) * lap_s;
  s.first_scan_time_s += shift;
  s.last_scan_time_s += shift;
  for (adit::core::TimedPose2& p : s.scan_poses) p.time_s += shift;
  if (j == 0) {
    s.previous_from_this = s.local_pose;  // index 0: the pose in the robot's odometry frame
  } else if (b == 0) {
    s.previous_from_this = base[size_t(n - 1)]->local_pose.between(s.local_pose);
    s.covariance = base[std::min<size_t>(1, size_t(n - 1))]->covariance;
  }
  adit::v1::Submap out;
  adit::proto_convert::ToProto(s, robot, &out);
  return out;
}

struct Shared {
  std::mutex mu;
  std::vector<double> ack_latency_s;     // since the last sample
  std::vector<double> reader_latency_s;  // since the last sample
  int64_t acked = 0, refused = 0, stream_errors = 0, reader_errors = 0, reads = 0;
  std::string first_error;
  void Error(const std::string& what) {
    if (first_error.empty()) first_error = what;
  }
};

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"adit-server soak: robots streaming, readers querying (JSON on stdout)"};
  std::string log_path = std::string(ADIT_SOURCE_DIR) + "/../shared/data/carmen/intel.clf.gz";
  int robots = 8, readers = 2;
  double speed = 10, duration_s = 1800, sample_s = 10, reader_period_s = 2;
  std::string png_path, json_path, data_dir, config_path;
  app.add_option("--log", log_path, "CARMEN log the robots' submaps come from")->capture_default_str();
  app.add_option("--robots", robots, "robots streaming at once")->capture_default_str();
  app.add_option("--speed", speed, "multiple of real time")->capture_default_str();
  app.add_option("--duration_s", duration_s, "wall time of the soak")->capture_default_str();
  app.add_option("--sample_s", sample_s, "seconds between samples")->capture_default_str();
  app.add_option("--readers", readers, "reader threads (GetMap, GetTrajectories in turn)")->capture_default_str();
  app.add_option("--reader_period_s", reader_period_s, "pause between a reader's calls")->capture_default_str();
  app.add_option("--png", png_path, "write the samples as a PNG here");
  app.add_option("--json", json_path, "also write the JSON here");
  app.add_option("--config", config_path, "server back-end JSON configuration (default: built-in)");
  app.add_option("--data", data_dir, "server data directory (default: a temp dir, removed)");
  CLI11_PARSE(app, argc, argv);
  if (robots < 1 || speed <= 0 || duration_s <= 0 || sample_s <= 0) {
    std::cerr << "soak_bench: --robots >= 1, --speed, --duration_s, --sample_s > 0\n";
    return 2;
  }
  adit::core::ReturnLargeAllocationsToSystem();  // as adit-server's main does

  // 1. The submaps of the log, once.
  const auto t_prepare = Clock::now();
  absl::StatusOr<adit::core::CarmenLog> log = adit::core::ReadCarmenLog(log_path);
  if (!log.ok()) {
    std::cerr << "soak_bench: " << log.status() << "\n";
    return 1;
  }
  CollectingSink sink;
  absl::StatusOr<adit::frontend::LocalSlamRun> run =
      adit::frontend::RunLocalSlam(log->scans, adit::frontend::FrontendOptions{}, 0, sink);
  if (!run.ok() || sink.submaps.size() < 2) {
    std::cerr << "soak_bench: front-end: " << (run.ok() ? "fewer than 2 submaps" : run.status().ToString()) << "\n";
    return 1;
  }
  const auto& base = sink.submaps;
  const double lap_s = base.back()->last_scan_time_s - base.front()->first_scan_time_s + 1.0;
  const double prepare_s = SecondsSince(t_prepare);

  // 2. The server.
  const bool temp = data_dir.empty();
  if (temp) {
    data_dir = (std::filesystem::temp_directory_path() / ("adit_soak_" + std::to_string(getpid()))).string();
  }
  std::filesystem::remove_all(data_dir);
  adit::server::ServerOptions options;
  if (!config_path.empty()) {
    auto config = adit::backend::LoadBackendConfig(config_path);
    if (!config.ok()) {
      std::cerr << "soak_bench: " << config.status().message() << "\n";
      return 1;
    }
    options.map_builder = config->map_builder;
    options.loop_closure = config->loop_closure;
  }
  options.data_dir = data_dir;
  options.listen_address = "127.0.0.1:0";
  options.announce = false;
  auto server = adit::server::MapServer::Start(options);
  if (!server.ok()) {
    std::cerr << "soak_bench: " << server.status() << "\n";
    return 1;
  }
  grpc::ChannelArguments channel_args;
  channel_args.SetMaxReceiveMessageSize(options.max_send_message_bytes);
  channel_args.SetMaxSendMessageSize(64 << 20);

  Shared shared;
  std::atomic<bool> stop{false};
  const auto start = Clock::now();
  const auto deadline = start + std::chrono::duration<double>(duration_s);

  // 3. Robots: one channel and stream each.
  std::vector<std::thread> threads;
  for (int k = 0; k < robots; ++k) {
    threads.emplace_back([&, k] {
      const std::string name = "soak_r" + std::to_string(k);
      auto channel = grpc::CreateCustomChannel((*server)->address(), grpc::InsecureChannelCredentials(),
                                               channel_args);
      auto stub = adit::v1::RobotService::NewStub(channel);
      grpc::ClientContext context;
      auto stream = stub->UploadSubmaps(&context);
      const int64_t offset = int64_t(k) * int64_t(base.size()) / robots;
      double robot_t0 = 0;  // data time of the robot's first submap
      for (int64_t j = 0; !stop.load(); ++j) {
        adit::v1::UploadSubmapsRequest request;
        *request.mutable_submap() = RobotSubmap(base, offset, j, lap_s, name);
        const double data_t = request.submap().last_scan_time_s();
        if (j == 0) robot_t0 = data_t;
        const auto due = start + std::chrono::duration<double>(std::max(0.0, data_t - robot_t0) / speed);
        if (due >= deadline) break;
        while (!stop.load() && Clock::now() < due) {
          std::this_thread::sleep_for(
              std::min<std::chrono::duration<double>>(due - Clock::now(), std::chrono::duration<double>(0.2)));
        }
        if (stop.load()) break;
        const auto sent = Clock::now();
        adit::v1::UploadSubmapsResponse ack;
        if (!stream->Write(request) || !stream->Read(&ack)) {
          std::lock_guard lock(shared.mu);
          ++shared.stream_errors;
          shared.Error(name + ": the upload stream broke at submap " + std::to_string(j));
          break;
        }
        const double latency_s = SecondsSince(sent);
        std::lock_guard lock(shared.mu);
        if (ack.code() == 0) {
          ++shared.acked;
          shared.ack_latency_s.push_back(latency_s);
        } else {
          ++shared.refused;
          shared.Error(name + ": submap " + std::to_string(j) + " refused: " + ack.message());
        }
      }
      stream->WritesDone();
      const grpc::Status finished = stream->Finish();
      if (!finished.ok() && finished.error_code() != grpc::StatusCode::CANCELLED) {
        std::lock_guard lock(shared.mu);
        shared.Error(name + ": stream ended with " + finished.error_message());
      }
    });
  }
  // 4. Readers.
  for (int r = 0; r < readers; ++r) {
    threads.emplace_back([&, r] {
      auto channel = grpc::CreateCustomChannel((*server)->address(), grpc::InsecureChannelCredentials(),
                                               channel_args);
      auto stub = adit::v1::MapService::NewStub(channel);
      for (int64_t i = r; !stop.load() && Clock::now() < deadline; ++i) {
        grpc::ClientContext context;
        context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(60));
        const auto t = Clock::now();
        grpc::Status status;
        if (i % 2 == 0) {
          adit::v1::GetMapRequest request;
          request.set_format(adit::v1::MAP_FORMAT_PNG);
          request.set_resolution_m(0.1);
          adit::v1::GetMapResponse response;
          status = stub->GetMap(&context, request, &response);
        } else {
          adit::v1::GetTrajectoriesRequest request;
          adit::v1::GetTrajectoriesResponse response;
          status = stub->GetTrajectories(&context, request, &response);
        }
        const double latency_s = SecondsSince(t);
        {
          std::lock_guard lock(shared.mu);
          ++shared.reads;
          // An empty store has no map yet: NOT_FOUND / FAILED_PRECONDITION before the first submap.
          if (status.ok()) {
            shared.reader_latency_s.push_back(latency_s);
          } else if (shared.acked > 0) {
            ++shared.reader_errors;
            shared.Error("reader: " + status.error_message());
          }
        }
        const auto until = Clock::now() + std::chrono::duration<double>(reader_period_s);
        while (!stop.load() && Clock::now() < until) std::this_thread::sleep_for(std::chrono::milliseconds(100));
      }
    });
  }

  // 5. Samples (on this thread).
  nlohmann::json samples = nlohmann::json::array();
  std::vector<double> t_s, queue, rss, p50_ms, p95_ms;
  int64_t max_queue = 0;
  for (int k = 1;; ++k) {
    const auto at = start + std::chrono::duration<double>(std::min(duration_s, k * sample_s));
    std::this_thread::sleep_until(at);
    const adit::server::GraphWorkerStats stats = (*server)->worker().stats();
    std::vector<double> acks, reads;
    int64_t acked;
    {
      std::lock_guard lock(shared.mu);
      acks.swap(shared.ack_latency_s);
      reads.swap(shared.reader_latency_s);
      acked = shared.acked;
    }
    const double t = SecondsSince(start);
    nlohmann::json s;
    s["t_s"] = t;
    s["queue"] = stats.enqueued - stats.processed;
    s["rss_mb"] = adit::core::CurrentRssMb();
    s["acked"] = acked;
    s["in_graph"] = stats.processed;
    // Where the graph's time went (cumulative seconds): all of AddSubmap, the loop-closure
    // search, the data association (its solves included), the commit's bounded solve.
    const std::shared_ptr<const adit::backend::MapSnapshot> snapshot = (*server)->worker().snapshot();
    s["graph_add_s"] = stats.add_seconds;
    s["graph_search_s"] = stats.loop_closure.seconds;
    s["graph_association_s"] = snapshot->stats.association.seconds;
    s["graph_association_solves"] = snapshot->stats.association.solves;
    s["graph_commit_solve_s"] = stats.commit_solve_seconds;
    s["graph_constraints"] = snapshot->constraints.size();
    s["map_builds"] = (*server)->map_service().map_builds();
    s["maps_from_tiles"] = (*server)->map_service().maps_from_tiles();
    s["ack_p50_ms"] = 1e3 * Percentile(acks, 0.5);
    s["ack_p95_ms"] = 1e3 * Percentile(acks, 0.95);
    s["acks"] = acks.size();
    s["read_p50_ms"] = 1e3 * Percentile(reads, 0.5);
    s["read_max_ms"] = reads.empty() ? 0.0 : 1e3 * *std::max_element(reads.begin(), reads.end());
    samples.push_back(s);
    t_s.push_back(t);
    queue.push_back(double(stats.enqueued - stats.processed));
    rss.push_back(s["rss_mb"].get<double>());
    p50_ms.push_back(s["ack_p50_ms"].get<double>());
    p95_ms.push_back(s["ack_p95_ms"].get<double>());
    max_queue = std::max(max_queue, stats.enqueued - stats.processed);
    std::cerr << "soak_bench: t " << int(t) << " s, acked " << acked << ", in graph " << stats.processed
              << ", queue " << queue.back() << ", RSS " << int(rss.back()) << " MB, ack p95 "
              << p95_ms.back() << " ms" << std::endl;
    if (k * sample_s >= duration_s) break;
  }
  stop.store(true);
  for (std::thread& t : threads) t.join();
  const adit::server::GraphWorkerStats stats = (*server)->worker().stats();

  // Flatness: the last third against the middle third (the first is the map filling up).
  const auto third_mean = [](const std::vector<double>& v, int part) {
    const size_t n = v.size(), a = n * size_t(part) / 3, b = n * size_t(part + 1) / 3;
    double sum = 0;
    for (size_t i = a; i < b; ++i) sum += v[i];
    return b > a ? sum / double(b - a) : 0.0;
  };
  nlohmann::json out;
  out["log"] = log_path;
  out["robots"] = robots;
  out["readers"] = readers;
  out["speed"] = speed;
  out["duration_s"] = duration_s;
  out["sample_s"] = sample_s;
  out["deferred_solves"] = stats.deferred_solves;
  {
    const adit::server::MapPublisherStats publisher = (*server)->publisher().stats();
    out["publisher_views"] = publisher.views;
    out["publisher_update_s"] = publisher.total_update_s;
    out["maps_from_tiles"] = (*server)->map_service().maps_from_tiles();
    out["map_builds"] = (*server)->map_service().map_builds();
    out["data_association"] =
        adit::backend::AssociationStatsToJson((*server)->worker().snapshot()->stats.association);
  }
  out["config"] = config_path;
  out["base_submaps"] = base.size();
  out["prepare_s"] = prepare_s;
  out["acked"] = shared.acked;
  out["refused"] = shared.refused;
  out["stream_errors"] = shared.stream_errors;
  out["reads"] = shared.reads;
  out["reader_errors"] = shared.reader_errors;
  out["first_error"] = shared.first_error;
  out["in_graph_at_end"] = stats.processed;
  out["graph_failed"] = stats.failed;
  out["max_queue"] = max_queue;
  out["queue_mean_middle_third"] = third_mean(queue, 1);
  out["queue_mean_last_third"] = third_mean(queue, 2);
  out["rss_mb_mean_middle_third"] = third_mean(rss, 1);
  out["rss_mb_mean_last_third"] = third_mean(rss, 2);
  out["ack_p95_ms_mean_middle_third"] = third_mean(p95_ms, 1);
  out["ack_p95_ms_mean_last_third"] = third_mean(p95_ms, 2);
  out["samples"] = samples;
  if (!png_path.empty()) {
    if (absl::Status s = adit::core::WritePng(adit::bench::SoakPlot(t_s, {queue, rss, p50_ms, p95_ms}), png_path);
        !s.ok()) {
      std::cerr << "soak_bench: " << s << "\n";
    }
  }
  (*server)->Shutdown();
  server->reset();
  if (temp) std::filesystem::remove_all(data_dir);
  std::cout << out.dump(2) << std::endl;
  if (!json_path.empty()) std::ofstream(json_path) << out.dump(2) << "\n";
  return shared.stream_errors == 0 && shared.refused == 0 ? 0 : 1;
}
