// In-process fakes of the adit.v1 services for client tests, with fault injection: the fake
// RobotService can drop a stream (before or after storing a submap), refuse a submap or withhold
// acks; its store is a separate object so a "restarted" server can keep what was stored.
// Servers listen on 127.0.0.1 port 0 (or a port learnt from an earlier instance).
// Thread-safety: the store is locked; policies run on gRPC threads.
#pragma once

#include <chrono>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include <grpcpp/grpcpp.h>

#include "adit/v1/map_service.grpc.pb.h"
#include "adit/v1/robot_service.grpc.pb.h"

namespace adit::client::testing {

inline constexpr char kToken[] = "test-token";

inline grpc::Status CheckAuth(const grpc::ServerContext* context) {
  auto it = context->client_metadata().find("authorization");
  if (it == context->client_metadata().end()) {
    return grpc::Status(grpc::StatusCode::UNAUTHENTICATED, "missing bearer token");
  }
  if (std::string(it->second.data(), it->second.size()) != std::string("Bearer ") + kToken) {
    return grpc::Status(grpc::StatusCode::UNAUTHENTICATED, "unknown token");
  }
  return grpc::Status::OK;
}

// What the fake does with a submap it receives.
enum class Action {
  kStoreAndAck,   // the normal path (duplicate = true when already stored)
  kStoreThenDrop, // stored, then the stream fails with UNAVAILABLE before the ack
  kDrop,          // the stream fails with UNAVAILABLE, nothing stored
  kRefuse,        // acked with INVALID_ARGUMENT, nothing stored
  kHold,          // never acked
  kTransient,     // acked with UNAVAILABLE "storage: ...", nothing stored
  kOutOfOrder,    // acked with FAILED_PRECONDITION (as after a gap), nothing stored
};

// Durable state of the fake server; survives a restart.
struct FakeStore {
  std::mutex mu;
  std::map<int64_t, v1::Submap> stored;        // by index (one robot)
  std::map<int64_t, int> received;             // how often each index arrived
  std::map<int64_t, int> stores;               // how often each index was written to `stored`
  std::vector<std::vector<int64_t>> streams;   // indices received, per stream
  int registrations = 0;
};

class FakeRobotService final : public v1::RobotService::Service {
 public:
  using Policy = std::function<Action(int stream, int64_t index)>;
  FakeRobotService(FakeStore* store, Policy policy) : store_(store), policy_(std::move(policy)) {}

  grpc::Status RegisterRobot(grpc::ServerContext* context, const v1::RegisterRobotRequest* request,
                             v1::RegisterRobotResponse* response) override {
    if (grpc::Status s = CheckAuth(context); !s.ok()) return s;
    std::lock_guard<std::mutex> lock(store_->mu);
    ++store_->registrations;
    response->set_robot(request->robot());
    response->set_robot_id(7);
    response->set_next_submap_index(int64_t(store_->stored.size()));
    return grpc::Status::OK;
  }

  grpc::Status UploadSubmaps(
      grpc::ServerContext* context,
      grpc::ServerReaderWriter<v1::UploadSubmapsResponse, v1::UploadSubmapsRequest>* stream)
      override {
    if (grpc::Status s = CheckAuth(context); !s.ok()) return s;
    int stream_no;
    {
      std::lock_guard<std::mutex> lock(store_->mu);
      stream_no = int(store_->streams.size());
      store_->streams.emplace_back();
    }
    v1::UploadSubmapsRequest request;
    while (stream->Read(&request)) {
      const int64_t index = request.submap().index();
      Action action;
      bool duplicate = false;
      {
        std::lock_guard<std::mutex> lock(store_->mu);
        ++store_->received[index];
        store_->streams[stream_no].push_back(index);
        action = policy_ ? policy_(stream_no, index) : Action::kStoreAndAck;
        if (action == Action::kStoreAndAck || action == Action::kStoreThenDrop) {
          duplicate = store_->stored.count(index) > 0;
          if (!duplicate) {
            store_->stored[index] = request.submap();
            ++store_->stores[index];
          }
        }
      }
      v1::UploadSubmapsResponse ack;
      ack.set_robot(request.submap().robot());
      ack.set_index(index);
      switch (action) {
        case Action::kStoreAndAck:
          ack.set_duplicate(duplicate);
          stream->Write(ack);
          break;
        case Action::kStoreThenDrop:
        case Action::kDrop:
          return grpc::Status(grpc::StatusCode::UNAVAILABLE, "fake: link dropped");
        case Action::kRefuse:
          ack.set_code(int(grpc::StatusCode::INVALID_ARGUMENT));
          ack.set_message("submap.covariance: not symmetric positive-definite");
          stream->Write(ack);
          break;
        case Action::kHold:
          break;
        case Action::kTransient:
          ack.set_code(int(grpc::StatusCode::UNAVAILABLE));
          ack.set_message("storage: database is locked");
          stream->Write(ack);
          break;
        case Action::kOutOfOrder:
          ack.set_code(int(grpc::StatusCode::FAILED_PRECONDITION));
          ack.set_message("submap.index: expected 4, got " + std::to_string(index));
          stream->Write(ack);
          break;
      }
    }
    return grpc::Status::OK;
  }

 private:
  FakeStore* store_;
  Policy policy_;
};

// A gRPC server on 127.0.0.1 (port 0 = any free port) running the given services.
class FakeServer {
 public:
  explicit FakeServer(std::vector<grpc::Service*> services, int port = 0) {
    grpc::ServerBuilder builder;
    builder.AddListeningPort("127.0.0.1:" + std::to_string(port), grpc::InsecureServerCredentials(),
                             &port_);
    for (grpc::Service* service : services) builder.RegisterService(service);
    server_ = builder.BuildAndStart();
  }
  ~FakeServer() { Shutdown(); }
  bool ok() const { return server_ != nullptr && port_ > 0; }
  int port() const { return port_; }
  std::string address() const { return "127.0.0.1:" + std::to_string(port_); }
  // Cancels every open call at once (a server going away).
  void Shutdown() {
    if (server_ == nullptr) return;
    server_->Shutdown(std::chrono::system_clock::now());
    server_->Wait();
    server_.reset();
  }

 private:
  int port_ = 0;
  std::unique_ptr<grpc::Server> server_;
};

}  // namespace adit::client::testing
