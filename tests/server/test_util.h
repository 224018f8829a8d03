// Helpers for the server tests: small synthetic submaps, temporary data directories, channels
// with bearer tokens, and one-shot upload calls.
#pragma once

#include <atomic>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <unistd.h>

#include <grpcpp/create_channel.h>
#include <grpcpp/security/credentials.h>

#include "adit/v1/map_service.grpc.pb.h"
#include "adit/v1/robot_service.grpc.pb.h"

namespace adit::server::testing {

// A submap of `robot` with a 20x15 grid (300 cells, a wall of occupied cells on row 10), 40
// points, 5 scan poses, 2 m forward of the previous one. Deterministic per (robot, index).
inline adit::v1::Submap MakeSubmap(const std::string& robot, int64_t index) {
  adit::v1::Submap s;
  s.set_robot(robot);
  s.set_index(index);
  const double t0 = 100.0 + 10.0 * double(index);
  s.set_first_scan_time_s(t0);
  s.set_last_scan_time_s(t0 + 4.0);
  auto* g = s.mutable_grid()->mutable_geometry();
  g->set_resolution_m(0.1);
  g->set_origin_x_m(-1.0);
  g->set_origin_y_m(-0.75);
  g->set_width(20);
  g->set_height(15);
  std::string cells(300, '\0');
  for (int ix = 0; ix < 20; ++ix) {
    for (int iy = 0; iy < 10; ++iy) cells[size_t(iy * 20 + ix)] = char(20);  // free
    cells[size_t(10 * 20 + ix)] = char(250);                                  // occupied wall
  }
  cells[size_t(index % 300)] = char(1 + (index * 7) % 254);  // makes every submap different
  s.mutable_grid()->set_cells(cells);
  for (int i = 0; i < 40; ++i) {
    s.add_points_xy(float(-1.0 + 0.05 * i));
    s.add_points_xy(0.3f);
  }
  for (int i = 0; i < 5; ++i) {
    auto* p = s.add_scan_poses();
    p->set_time_s(t0 + i);
    p->mutable_pose()->set_x_m(0.4 * i);
    p->mutable_pose()->set_y_m(0.0);
    p->mutable_pose()->set_theta_rad(0.01 * i);
  }
  s.mutable_previous_from_this()->set_x_m(index == 0 ? 0.0 : 2.0);
  s.mutable_previous_from_this()->set_y_m(0.0);
  s.mutable_previous_from_this()->set_theta_rad(0.0);
  const double cov[9] = {0.01, 0.001, 0, 0.001, 0.02, 0, 0, 0, 0.005};
  for (double v : cov) s.mutable_covariance()->add_values(v);
  s.mutable_local_pose()->set_x_m(2.0 * double(index));
  return s;
}

// A PlanRoute along the free band of MakeSubmap's submaps (y in [-0.75, 0.25] below the wall):
// from (0, -0.25) to (3.5, -0.25), any heading at the goal.
inline adit::v1::PlanRouteRequest AlongTheBand(const std::string& robot) {
  adit::v1::PlanRouteRequest r;
  r.set_robot(robot);
  r.mutable_start()->set_x_m(0.0);
  r.mutable_start()->set_y_m(-0.25);
  r.set_goal_x_m(3.5);
  r.set_goal_y_m(-0.25);
  return r;
}

// A fresh directory under the test temp dir, removed by the destructor.
class TempDir {
 public:
  TempDir() {
    static std::atomic<int> counter{0};
    path_ = std::filesystem::temp_directory_path() /
            ("adit_server_test_" + std::to_string(getpid()) + "_" + std::to_string(counter++));
    std::filesystem::remove_all(path_);
    std::filesystem::create_directories(path_);
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  std::string path() const { return path_.string(); }
  std::string file(const std::string& name) const { return (path_ / name).string(); }

 private:
  std::filesystem::path path_;
};

inline std::shared_ptr<grpc::Channel> InsecureChannel(const std::string& address) {
  return grpc::CreateChannel(address, grpc::InsecureChannelCredentials());
}

// A client context with a deadline and (if non-empty) the bearer token.
inline std::unique_ptr<grpc::ClientContext> Context(const std::string& token,
                                                    double timeout_s = 10.0) {
  auto c = std::make_unique<grpc::ClientContext>();
  if (!token.empty()) c->AddMetadata("authorization", "Bearer " + token);
  c->set_deadline(std::chrono::system_clock::now() +
                  std::chrono::milliseconds(int64_t(timeout_s * 1000)));
  return c;
}

struct UploadResult {
  grpc::Status status;                                  // of the stream
  std::vector<adit::v1::UploadSubmapsResponse> acks;   // one per submap answered
};

// Opens one stream, sends every submap, reads one response per submap, closes.
inline UploadResult Upload(adit::v1::RobotService::Stub& stub, const std::string& token,
                           const std::vector<adit::v1::Submap>& submaps) {
  UploadResult result;
  auto context = Context(token);
  auto stream = stub.UploadSubmaps(context.get());
  for (const auto& s : submaps) {
    adit::v1::UploadSubmapsRequest request;
    *request.mutable_submap() = s;
    if (!stream->Write(request)) break;
    adit::v1::UploadSubmapsResponse response;
    if (!stream->Read(&response)) break;
    result.acks.push_back(response);
  }
  stream->WritesDone();
  adit::v1::UploadSubmapsResponse extra;
  while (stream->Read(&extra)) result.acks.push_back(extra);
  result.status = stream->Finish();
  return result;
}

}  // namespace adit::server::testing
