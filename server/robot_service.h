// adit.v1.RobotService: robots register and stream submaps. Thin handlers: authenticate,
// validate and convert at the edge (proto/convert.h), store durably (SubmapStore), then hand the
// submap to the graph worker. Per submap of an upload stream, in this order:
//   1. authorise the robot: PERMISSION_DENIED (also for another robot's malformed submap);
//   2. validate: refusal INVALID_ARGUMENT naming the field, nothing stored, stream continues;
//   3. (robot, index) already stored: same bytes -> OK with duplicate = true, other bytes ->
//      ALREADY_EXISTS; index != the robot's next index -> FAILED_PRECONDITION
//      "submap.index: expected N";
//   4. commit to the store, queue to the graph worker, acknowledge OK.
// A stream's requests are read as raw bytes and parsed here: a request that does not parse
// (not protobuf, or a string field that is not UTF-8) ends the stream with INVALID_ARGUMENT
// "request N of this stream does not parse ..." (what was acknowledged before stays stored).
// Upload streams hold a gRPC thread each (sync API), so they are bounded (UploadStreamOptions):
// a stream beyond max_streams_per_token or max_streams is refused at once with
// RESOURCE_EXHAUSTED naming the limit, and a watchdog cancels a stream whose next request does
// not arrive within idle_timeout_s or whose ack cannot be written within write_timeout_s; the
// remaining threads serve reads and the health service.
// Thread-safety: gRPC calls handlers from many threads; the store is thread-safe and one mutex
// makes "store + enqueue" atomic, so the worker receives each robot's submaps in index order.
// The open streams are guarded by streams_mutex_, the robots' activity by activity_mutex_
// (checked by clang's -Wthread-safety).
#pragma once

#include <chrono>
#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <thread>

#include "absl/status/status.h"
#include "absl/synchronization/mutex.h"

#include "adit/v1/robot_service.grpc.pb.h"
#include "proto/convert.h"
#include "server/auth.h"
#include "server/serving_gate.h"

namespace adit::server {

class GraphWorker;
class SubmapStore;

struct UploadStreamOptions {
  int max_streams = 128;           // open upload streams, all clients together
  int max_streams_per_token = 16;  // per bearer token (without a tokens file: all local clients)
  double idle_timeout_s = 30;      // longest wait for a stream's next request (after its ack)
  double write_timeout_s = 10;     // longest wait to hand one ack to a client that does not read
  // OK if the limits are positive and leave at least `reserved_threads` of `max_threads`.
  absl::Status Validate(int max_threads, int reserved_threads) const;
};

// What the robot service saw of one robot since the server started (the live view's status).
struct RobotActivity {
  int open_streams = 0;  // upload streams that acknowledged a submap of this robot, still open
  std::optional<std::chrono::steady_clock::time_point> last_ack;  // of a stored (or resent) submap
  int64_t acks = 0;
};

class RobotServiceImpl final : public adit::v1::RobotService::Service {
 public:
  RobotServiceImpl(SubmapStore* store, GraphWorker* worker, const Authenticator* authenticator,
                   const proto_convert::SubmapLimits& limits,
                   const UploadStreamOptions& streams = {}, const ServingGate* gate = nullptr);
  ~RobotServiceImpl() override;

  grpc::Status RegisterRobot(grpc::ServerContext* context,
                             const adit::v1::RegisterRobotRequest* request,
                             adit::v1::RegisterRobotResponse* response) override;
  // The UploadSubmaps handler (installed in place of the generated one): raw requests.
  grpc::Status UploadSubmapsRaw(grpc::ServerContext* context,
                                grpc::ServerReaderWriter<grpc::ByteBuffer, grpc::ByteBuffer>* stream);

  grpc::Status FinishTrajectory(grpc::ServerContext* context,
                                const adit::v1::FinishTrajectoryRequest* request,
                                adit::v1::FinishTrajectoryResponse* response) override;

  // Per robot id (thread-safe).
  std::map<int32_t, RobotActivity> Activity() const ABSL_LOCKS_EXCLUDED(activity_mutex_);

  // One upload request -> its response (exposed for tests of the decision logic).
  adit::v1::UploadSubmapsResponse HandleUpload(const Principal& principal,
                                               const adit::v1::UploadSubmapsRequest& request)
      ABSL_LOCKS_EXCLUDED(upload_mutex_, activity_mutex_);

 private:
  SubmapStore* store_;
  GraphWorker* worker_;
  const Authenticator* authenticator_;
  using Clock = std::chrono::steady_clock;
  struct OpenStream {
    grpc::ServerContext* context;
    Clock::time_point deadline;  // max(): not waiting on the client
    const char* waiting_for;     // "request" or "ack write"
    bool timed_out = false;  // cancelled by the watchdog: no longer counted against the limits
    std::string key;          // its token (the per-token limit)
  };
  class StreamSlot;  // admission + deadline registration of one stream (RAII)
  void WatchStreams() ABSL_LOCKS_EXCLUDED(streams_mutex_);

  // The caller is authenticated, `robot` is a valid name it may write, and the server takes
  // writes (CheckGate): the preamble of the RPCs that change one robot's state.
  absl::Status AuthorizeRobotWrite(const grpc::ServerContext& context, const std::string& robot) const;
  absl::Status CheckGate() const { return gate_ != nullptr ? gate_->Check() : absl::OkStatus(); }

  proto_convert::SubmapLimits limits_;
  UploadStreamOptions stream_options_;
  const ServingGate* gate_;
  absl::Mutex upload_mutex_ ABSL_ACQUIRED_BEFORE(activity_mutex_);  // store + enqueue, atomic

  mutable absl::Mutex streams_mutex_;
  absl::CondVar streams_changed_;
  std::map<int64_t, OpenStream> streams_ ABSL_GUARDED_BY(streams_mutex_);  // by stream number
  // By bearer token, streams not timed out.
  std::map<std::string, int> streams_per_key_ ABSL_GUARDED_BY(streams_mutex_);
  // Streams not timed out (the total limit).
  int counted_streams_ ABSL_GUARDED_BY(streams_mutex_) = 0;
  // One stream stops counting: at its end, or when the watchdog cancels it (its slot is free
  // at once, before its handler has returned).
  void Uncount(const std::string& key) ABSL_EXCLUSIVE_LOCKS_REQUIRED(streams_mutex_);
  int64_t next_stream_ ABSL_GUARDED_BY(streams_mutex_) = 0;
  mutable absl::Mutex activity_mutex_;
  std::map<int32_t, RobotActivity> activity_ ABSL_GUARDED_BY(activity_mutex_);
  void NoteAck(int32_t robot) ABSL_LOCKS_EXCLUDED(activity_mutex_);
  bool stopping_ ABSL_GUARDED_BY(streams_mutex_) = false;
  std::thread watchdog_;
};

}  // namespace adit::server
