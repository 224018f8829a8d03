// read_budget_bench: issue 27's red-team cases of the read calls on a synthetic store, in an
// embedded map server (127.0.0.1:0, HTTP on 127.0.0.1:0, no tokens, no loop closures), with
// the process's RSS before, at its peak (sampled every 10 ms) and after each case:
//   - plan_absurd_goal: PlanRoute with goal_theta_rad = 1e300 (the status and the time);
//   - plan_stretched: a component stretched by two submaps at previous_from_this = (390, 390),
//     4 PlanRoute calls (the red team saw RSS 40 -> 3 296 MB);
//   - watch_one / watch_concurrent: /api/watch?since=0&robot=R&tail=100000 for a robot of
//     --submaps submaps of --poses-per-submap scan poses, once, then --watch-calls at once;
//   - trajectories_concurrent: --trajectory-calls GetTrajectories of that robot at once.
// Prints one JSON object. Not a test: it takes tens of seconds and depends on the machine.
#include <algorithm>
#include <atomic>
#include <chrono>
#include <fstream>
#include <iostream>
#include <string>
#include <thread>
#include <vector>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "server/map_server.h"
#include "tests/server/test_util.h"

// After Eigen (through the server's headers): glibc's resolv.h defines a macro `_res`.
#include <httplib.h>

namespace {

using adit::server::testing::AlongTheBand;
using adit::server::testing::MakeSubmap;
using Clock = std::chrono::steady_clock;

double RssMb() {
  std::ifstream statm("/proc/self/statm");
  long pages = 0, resident = 0;
  statm >> pages >> resident;
  return double(resident) * double(sysconf(_SC_PAGESIZE)) / 1e6;
}

// Runs `work`, sampling the RSS; {"seconds", "rss_before_mb", "rss_peak_mb", "rss_after_mb"}.
nlohmann::json Measure(const std::function<void(nlohmann::json*)>& work) {
  nlohmann::json out;
  std::atomic<bool> done{false};
  std::atomic<double> peak{RssMb()};
  out["rss_before_mb"] = peak.load();
  std::thread sampler([&] {
    while (!done) {
      peak = std::max(peak.load(), RssMb());
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
  });
  const auto t0 = Clock::now();
  work(&out);
  out["seconds"] = std::chrono::duration<double>(Clock::now() - t0).count();
  done = true;
  sampler.join();
  out["rss_peak_mb"] = std::max(peak.load(), RssMb());
  out["rss_after_mb"] = RssMb();
  return out;
}

// In streams of 100 submaps (each stream has the test helper's 10 s deadline).
void Feed(adit::v1::RobotService::Stub& robots, const std::vector<adit::v1::Submap>& submaps) {
  for (size_t from = 0; from < submaps.size(); from += 100) {
    const std::vector<adit::v1::Submap> part(
        submaps.begin() + long(from), submaps.begin() + long(std::min(submaps.size(), from + 100)));
    const adit::server::testing::UploadResult up = adit::server::testing::Upload(robots, "", part);
    if (up.acks.size() != part.size()) {
      std::cerr << "upload: " << up.acks.size() << " of " << part.size() << " acked: "
                << up.status.error_message() << std::endl;
      std::exit(1);
    }
  }
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app("read_budget_bench: issue 27's read-call cases against the read budget");
  int submaps = 1000, poses_per_submap = 100, watch_calls = 8, trajectory_calls = 100;
  adit::server::ServerOptions options;
  app.add_option("--submaps", submaps, "submaps of the watched robot")->capture_default_str();
  app.add_option("--poses-per-submap", poses_per_submap, "scan poses per submap")
      ->capture_default_str();
  app.add_option("--watch-calls", watch_calls, "concurrent /api/watch calls")->capture_default_str();
  app.add_option("--trajectory-calls", trajectory_calls, "concurrent GetTrajectories calls")
      ->capture_default_str();
  app.add_option("--read-budget-mb", options.map_query.read_budget_mb)->capture_default_str();
  CLI11_PARSE(app, argc, argv);

  adit::server::testing::TempDir dir;
  options.data_dir = dir.file("data");
  options.listen_address = "127.0.0.1:0";
  options.http_listen = "127.0.0.1:0";
  options.announce = false;
  options.map_builder.search_loop_closures = false;
  options.web.max_long_polls = std::max(8, watch_calls);
  auto server = adit::server::MapServer::Start(options);
  if (!server.ok()) {
    std::cerr << server.status() << std::endl;
    return 1;
  }
  auto channel = adit::server::testing::InsecureChannel((*server)->address());
  auto robots = adit::v1::RobotService::NewStub(channel);
  auto maps = adit::v1::MapService::NewStub(channel);
  nlohmann::json out;
  out["read_budget_mb"] = options.map_query.read_budget_mb;

  // The watched robot: long trajectory; the stretched one: two submaps 390 m apart.
  std::vector<adit::v1::Submap> walk;
  for (int k = 0; k < submaps; ++k) {
    adit::v1::Submap s = MakeSubmap("walker", k);
    s.clear_scan_poses();
    for (int i = 0; i < poses_per_submap; ++i) {
      adit::v1::TimedPose2* p = s.add_scan_poses();
      p->set_time_s(s.first_scan_time_s() + 4.0 * i / poses_per_submap);
      p->mutable_pose()->set_x_m(1.6 * i / poses_per_submap);
      p->mutable_pose()->set_theta_rad(0.001 * i);
    }
    walk.push_back(std::move(s));
  }
  Feed(*robots, walk);
  walk.clear();
  adit::v1::Submap far0 = MakeSubmap("far", 0), far1 = MakeSubmap("far", 1);
  far1.mutable_previous_from_this()->set_x_m(390);
  far1.mutable_previous_from_this()->set_y_m(390);
  Feed(*robots, {far0, far1});
  (*server)->WaitUntilIdle();
  out["rss_loaded_mb"] = RssMb();

  out["plan_absurd_goal"] = Measure([&](nlohmann::json* o) {
    adit::v1::PlanRouteRequest r = AlongTheBand("walker");
    r.set_has_goal_theta(true);
    r.set_goal_theta_rad(1e300);
    adit::v1::PlanRouteResponse response;
    grpc::ClientContext ctx;
    const grpc::Status s = maps->PlanRoute(&ctx, r, &response);
    (*o)["status"] = s.error_code();
    (*o)["message"] = s.error_message();
  });
  out["plan_stretched"] = Measure([&](nlohmann::json* o) {
    for (int i = 0; i < 4; ++i) {
      adit::v1::PlanRouteResponse response;
      grpc::ClientContext ctx;
      const grpc::Status s = maps->PlanRoute(&ctx, AlongTheBand("far"), &response);
      (*o)["status"] = s.error_code();
      (*o)["message"] = s.ok() ? response.reason() : s.error_message();
    }
  });
  const int http_port = (*server)->web()->port();
  const auto watch = [&](nlohmann::json* o, int calls) {
    std::vector<std::thread> threads;
    std::atomic<int64_t> bytes{0}, ok{0};
    std::string last_error;
    std::mutex error_mutex;
    for (int c = 0; c < calls; ++c) {
      threads.emplace_back([&] {
        httplib::Client client("127.0.0.1", http_port);
        client.set_read_timeout(300);
        httplib::Result r = client.Get("/api/watch?since=0&robot=walker&tail=100000");
        if (r && r->status == 200) {
          ++ok;
          bytes = int64_t(r->body.size());
        } else {
          std::lock_guard<std::mutex> lock(error_mutex);
          last_error = r ? std::to_string(r->status) + " " + r->body : "no answer";
        }
      });
    }
    for (std::thread& t : threads) t.join();
    (*o)["ok"] = ok.load();
    (*o)["body_bytes"] = bytes.load();
    if (!last_error.empty()) (*o)["refused"] = last_error;
  };
  out["watch_one"] = Measure([&](nlohmann::json* o) { watch(o, 1); });
  out["watch_concurrent"] = Measure([&](nlohmann::json* o) { watch(o, watch_calls); });
  out["trajectories_concurrent"] = Measure([&](nlohmann::json* o) {
    std::vector<std::thread> threads;
    std::atomic<int> ok{0}, exhausted{0};
    std::atomic<int64_t> answer_bytes{0};
    std::atomic<double> slowest{0};
    for (int c = 0; c < trajectory_calls; ++c) {
      threads.emplace_back([&] {
        adit::v1::GetTrajectoriesRequest request;
        request.add_robots("walker");
        adit::v1::GetTrajectoriesResponse response;
        grpc::ClientContext ctx;
        const auto t0 = Clock::now();
        const grpc::Status s = maps->GetTrajectories(&ctx, request, &response);
        const double t = std::chrono::duration<double>(Clock::now() - t0).count();
        double seen = slowest.load();
        while (t > seen && !slowest.compare_exchange_weak(seen, t)) {
        }
        if (s.ok()) {
          ++ok;
          answer_bytes = int64_t(response.ByteSizeLong());
        } else if (s.error_code() == grpc::StatusCode::RESOURCE_EXHAUSTED) {
          ++exhausted;
        }
      });
    }
    for (std::thread& t : threads) t.join();
    (*o)["ok"] = ok.load();
    (*o)["resource_exhausted"] = exhausted.load();
    (*o)["answer_bytes"] = answer_bytes.load();
    (*o)["slowest_s"] = slowest.load();
  });
  std::cout << out.dump(2) << std::endl;
  (*server)->Shutdown();
  return 0;
}
