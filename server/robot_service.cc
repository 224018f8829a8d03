#include "server/robot_service.h"

#include <chrono>
#include <memory>
#include <optional>

#include <grpcpp/support/method_handler.h>
#include <grpcpp/support/proto_buffer_reader.h>
#include <grpcpp/support/proto_buffer_writer.h>

#include "absl/strings/str_cat.h"
#include "core/steady_deadline.h"
#include "server/graph_worker.h"
#include "server/grpc_util.h"
#include "server/submap_store.h"

namespace adit::server {
namespace {

void SetCode(adit::v1::UploadSubmapsResponse* r, absl::StatusCode code, const std::string& msg) {
  r->set_code(static_cast<int>(ToGrpcCode(code)));
  r->set_message(msg);
}

// RobotService_method_names[1] in the generated code.
constexpr int kUploadSubmapsMethod = 1;

// The key a stream counts against in max_streams_per_token.
std::string StreamKey(const grpc::ServerContext& context) {
  const auto& metadata = context.client_metadata();
  if (auto it = metadata.find("authorization"); it != metadata.end()) {
    return std::string(it->second.data(), it->second.size());
  }
  return "";  // no token: every local client shares one key
}

}  // namespace

absl::Status UploadStreamOptions::Validate(int max_threads, int reserved_threads) const {
  if (max_streams <= 0 || max_streams_per_token <= 0) {
    return absl::InvalidArgumentError("upload stream limits must be positive");
  }
  if (max_streams > max_threads - reserved_threads) {
    return absl::InvalidArgumentError(
        absl::StrCat("--max-upload-streams ", max_streams, " leaves fewer than ",
                     reserved_threads, " of the ", max_threads,
                     " gRPC threads for reads and health"));
  }
  if (!(idle_timeout_s > 0) || !(write_timeout_s > 0)) {
    return absl::InvalidArgumentError("upload stream timeouts must be positive");
  }
  return absl::OkStatus();
}

// Admits one stream (or says which limit refuses it) and registers it with the watchdog.
class RobotServiceImpl::StreamSlot {
 public:
  StreamSlot(RobotServiceImpl* service, grpc::ServerContext* context)
      : service_(service), key_(StreamKey(*context)) {
    const UploadStreamOptions& o = service_->stream_options_;
    absl::MutexLock lock(&service_->streams_mutex_);
    int& for_key = service_->streams_per_key_[key_];
    if (for_key >= o.max_streams_per_token) {
      refusal_ = absl::ResourceExhaustedError(absl::StrCat(
          "upload streams: at most ", o.max_streams_per_token,
          " open at once per token (--max-upload-streams-per-token); close one and retry"));
    } else if (service_->counted_streams_ >= o.max_streams) {
      refusal_ = absl::ResourceExhaustedError(
          absl::StrCat("upload streams: at most ", o.max_streams,
                       " open at once on this server (--max-upload-streams); retry later"));
    }
    if (!refusal_.ok()) {
      if (for_key == 0) service_->streams_per_key_.erase(key_);
      return;
    }
    ++for_key;
    ++service_->counted_streams_;
    id_ = service_->next_stream_++;
    service_->streams_.emplace(id_, OpenStream{context, Clock::time_point::max(), "", false, key_});
  }
  ~StreamSlot() {
    if (!refusal_.ok()) return;
    absl::MutexLock lock(&service_->streams_mutex_);
    const auto it = service_->streams_.find(id_);
    if (!it->second.timed_out) service_->Uncount(key_);
    service_->streams_.erase(it);
  }
  const absl::Status& refusal() const { return refusal_; }

  // The client has `timeout_s` to deliver the next request / accept the next ack; then the
  // watchdog cancels the stream.
  void Expect(const char* what, double timeout_s) {
    absl::MutexLock lock(&service_->streams_mutex_);
    OpenStream& s = service_->streams_.at(id_);
    s.waiting_for = what;
    s.deadline = Clock::now() + std::chrono::duration_cast<Clock::duration>(
                                    std::chrono::duration<double>(timeout_s));
    service_->streams_changed_.SignalAll();
  }
  void Arrived() {
    absl::MutexLock lock(&service_->streams_mutex_);
    service_->streams_.at(id_).deadline = Clock::time_point::max();
  }
  // Why the watchdog cancelled the stream (OK if it did not).
  absl::Status TimedOut() const {
    absl::MutexLock lock(&service_->streams_mutex_);
    const OpenStream& s = service_->streams_.at(id_);
    if (!s.timed_out) return absl::OkStatus();
    const double timeout_s = std::string(s.waiting_for) == "request"
                                 ? service_->stream_options_.idle_timeout_s
                                 : service_->stream_options_.write_timeout_s;
    return absl::DeadlineExceededError(absl::StrCat("upload stream: no ", s.waiting_for,
                                                    " within ", timeout_s, " s; cancelled"));
  }

 private:
  RobotServiceImpl* service_;
  std::string key_;
  int64_t id_ = -1;
  absl::Status refusal_;
};

RobotServiceImpl::RobotServiceImpl(SubmapStore* store, GraphWorker* worker,
                                   const Authenticator* authenticator,
                                   const proto_convert::SubmapLimits& limits,
                                   const UploadStreamOptions& streams, const ServingGate* gate)
    : store_(store),
      worker_(worker),
      authenticator_(authenticator),
      limits_(limits),
      stream_options_(streams),
      gate_(gate) {
  // Requests as raw bytes, so that one that does not parse can be answered with an error
  // (the generated handler's Read() would just return false, like the end of the stream).
  MarkMethodStreamed(
      kUploadSubmapsMethod,
      new grpc::internal::BidiStreamingHandler<RobotServiceImpl, grpc::ByteBuffer,
                                               grpc::ByteBuffer>(
          [](RobotServiceImpl* service, grpc::ServerContext* context,
             grpc::ServerReaderWriter<grpc::ByteBuffer, grpc::ByteBuffer>* stream) {
            return service->UploadSubmapsRaw(context, stream);
          },
          this));
  watchdog_ = std::thread([this] { WatchStreams(); });
}

RobotServiceImpl::~RobotServiceImpl() {
  {
    absl::MutexLock lock(&streams_mutex_);
    stopping_ = true;
    streams_changed_.SignalAll();
  }
  watchdog_.join();
}

void RobotServiceImpl::Uncount(const std::string& key) {
  --counted_streams_;
  if (--streams_per_key_[key] == 0) streams_per_key_.erase(key);
}

void RobotServiceImpl::WatchStreams() {
  absl::MutexLock lock(&streams_mutex_);
  while (!stopping_) {
    Clock::time_point next = Clock::time_point::max();
    const Clock::time_point now = Clock::now();
    for (auto& [id, s] : streams_) {
      if (s.timed_out) continue;
      if (s.deadline <= now) {
        s.timed_out = true;
        Uncount(s.key);  // the client may open another at once
        s.context->TryCancel();  // thread-safe; the blocked Read/Write returns false
      } else {
        next = std::min(next, s.deadline);
      }
    }
    if (next == Clock::time_point::max()) {
      streams_changed_.Wait(&streams_mutex_);
    } else {
      streams_changed_.WaitWithDeadline(&streams_mutex_, core::SteadyDeadline(next));
    }
  }
}

absl::Status RobotServiceImpl::AuthorizeRobotWrite(const grpc::ServerContext& context, const std::string& robot) const {
  auto principal = AuthenticateCall(*authenticator_, context);
  if (!principal.ok()) return principal.status();
  if (absl::Status s = proto_convert::ValidateRobotName(robot, "robot", limits_.max_robot_name_length); !s.ok()) {
    return s;
  }
  if (absl::Status s = CanWriteRobot(*principal, robot); !s.ok()) return s;
  return CheckGate();
}

grpc::Status RobotServiceImpl::RegisterRobot(grpc::ServerContext* context,
                                             const adit::v1::RegisterRobotRequest* request,
                                             adit::v1::RegisterRobotResponse* response) {
  if (absl::Status s = AuthorizeRobotWrite(*context, request->robot()); !s.ok()) return ToGrpc(s);
  auto id = store_->GetOrCreateRobot(request->robot());
  if (!id.ok()) return ToGrpc(absl::UnavailableError(absl::StrCat("storage: ", id.status().message())));
  response->set_robot(request->robot());
  response->set_robot_id(*id);
  response->set_next_submap_index(store_->NextIndex(*id));
  return grpc::Status::OK;
}

grpc::Status RobotServiceImpl::FinishTrajectory(grpc::ServerContext* context,
                                                const adit::v1::FinishTrajectoryRequest* request,
                                                adit::v1::FinishTrajectoryResponse* response) {
  if (absl::Status s = AuthorizeRobotWrite(*context, request->robot()); !s.ok()) return ToGrpc(s);
  const std::optional<int32_t> id = store_->FindRobot(request->robot());
  if (!id) return ToGrpc(absl::NotFoundError(absl::StrCat("robot: unknown robot '", request->robot(), "'")));
  // Every acknowledged submap was queued before its ack, so the optimisation queued now runs
  // after all of them.
  const auto t0 = std::chrono::steady_clock::now();
  if (absl::Status s = worker_->OptimizeAfterQueued(); !s.ok()) return ToGrpc(s);
  const double optimize_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const auto snapshot = worker_->snapshot();
  int64_t submaps = 0;
  for (auto it = snapshot->submaps.lower_bound(core::SubmapId{*id, 0});
       it != snapshot->submaps.end() && it->first.robot == *id; ++it) {
    ++submaps;
  }
  response->set_robot(request->robot());
  response->set_submaps(submaps);
  response->set_version(snapshot->version);
  response->set_final_chi2(snapshot->stats.final_chi2);
  response->set_optimize_s(optimize_s);
  return grpc::Status::OK;
}

adit::v1::UploadSubmapsResponse RobotServiceImpl::HandleUpload(
    const Principal& principal, const adit::v1::UploadSubmapsRequest& request) {
  adit::v1::UploadSubmapsResponse response;
  const adit::v1::Submap& in = request.submap();
  response.set_robot(in.robot());
  response.set_index(in.index());
  if (!request.has_submap()) {
    SetCode(&response, absl::StatusCode::kInvalidArgument, "submap: missing");
    return response;
  }
  // 1. Authorise (before validating: a robot learns nothing about another robot's submaps).
  if (auto s = CanWriteRobot(principal, in.robot()); !s.ok()) {
    SetCode(&response, s.code(), std::string(s.message()));
    return response;
  }
  // 2. Validate and convert.
  absl::StatusOr<core::Submap> submap = proto_convert::FromProto(in, limits_);
  if (!submap.ok()) {
    SetCode(&response, submap.status().code(), std::string(submap.status().message()));
    return response;
  }
  // 3-4. Deduplicate, check the index, store, queue: atomically with respect to other streams.
  const std::string bytes = in.SerializeAsString();
  absl::MutexLock lock(&upload_mutex_);
  std::optional<int32_t> robot_id = store_->FindRobot(in.robot());
  absl::StatusOr<PutResult> put;
  if (robot_id) {
    put = store_->PutSubmap(*robot_id, in.index(), bytes);
  } else if (in.index() != 0) {
    SetCode(&response, absl::StatusCode::kFailedPrecondition,
            absl::StrCat("submap.index: expected 0 (robot '", in.robot(), "' has no submaps)"));
    return response;
  } else {
    // The robot is created with its first submap (a refused write leaves no empty robot).
    absl::StatusOr<std::pair<int32_t, PutResult>> first = store_->PutFirstSubmap(in.robot(), bytes);
    if (first.ok()) {
      robot_id = first->first;
      put = first->second;
    } else {
      put = first.status();
    }
  }
  if (!put.ok()) {
    SetCode(&response, absl::StatusCode::kUnavailable,
            absl::StrCat("storage: ", put.status().message()));
    return response;
  }
  switch (put->outcome) {
    case PutOutcome::kStored: {
      submap->id.robot = *robot_id;
      worker_->Enqueue(std::make_shared<const core::Submap>(std::move(*submap)));
      SetCode(&response, absl::StatusCode::kOk, "");
      NoteAck(*robot_id);
      break;
    }
    case PutOutcome::kDuplicate:
      SetCode(&response, absl::StatusCode::kOk, "");
      NoteAck(*robot_id);
      response.set_duplicate(true);
      break;
    case PutOutcome::kConflict:
      SetCode(&response, absl::StatusCode::kAlreadyExists,
              absl::StrCat("submap.index: submap ", in.index(), " of robot '", in.robot(),
                           "' is already stored with different content"));
      break;
    case PutOutcome::kOutOfOrder:
      SetCode(&response, absl::StatusCode::kFailedPrecondition,
              absl::StrCat("submap.index: expected ", put->next_index, ", got ", in.index()));
      break;
  }
  return response;
}

void RobotServiceImpl::NoteAck(int32_t robot) {
  absl::MutexLock lock(&activity_mutex_);
  RobotActivity& activity = activity_[robot];
  activity.last_ack = Clock::now();
  ++activity.acks;
}

std::map<int32_t, RobotActivity> RobotServiceImpl::Activity() const {
  absl::MutexLock lock(&activity_mutex_);
  return activity_;
}

grpc::Status RobotServiceImpl::UploadSubmapsRaw(
    grpc::ServerContext* context,
    grpc::ServerReaderWriter<grpc::ByteBuffer, grpc::ByteBuffer>* stream) {
  auto principal = AuthenticateCall(*authenticator_, *context);
  if (!principal.ok()) return ToGrpc(principal.status());
  if (auto s = CanWriteAny(*principal); !s.ok()) return ToGrpc(s);
  if (auto s = CheckGate(); !s.ok()) return ToGrpc(s);
  StreamSlot slot(this, context);
  if (!slot.refusal().ok()) return ToGrpc(slot.refusal());
  grpc::ByteBuffer raw;
  adit::v1::UploadSubmapsRequest request;
  // The robot this stream uploads for (its first acknowledged submap's): "connected" while open.
  struct Connected {
    RobotServiceImpl* service;
    std::optional<int32_t> robot;
    void Attach(int32_t id) {
      absl::MutexLock lock(&service->activity_mutex_);
      robot = id;
      ++service->activity_[id].open_streams;
    }
    ~Connected() {
      if (!robot) return;
      absl::MutexLock lock(&service->activity_mutex_);
      --service->activity_[*robot].open_streams;
    }
  } connected{this, std::nullopt};
  for (int64_t n = 0;; ++n) {
    slot.Expect("request", stream_options_.idle_timeout_s);
    if (!stream->Read(&raw)) break;
    slot.Arrived();
    request.Clear();
    grpc::ProtoBufferReader reader(&raw);
    if (!request.ParseFromZeroCopyStream(&reader)) {
      return ToGrpc(absl::InvalidArgumentError(absl::StrCat(
          "request ", n, " of this stream does not parse as adit.v1.UploadSubmapsRequest (not "
          "protobuf, or a string field such as submap.robot that is not UTF-8); the stream "
          "ends here, the ",
          n, " requests before it were answered")));
    }
    const adit::v1::UploadSubmapsResponse response = HandleUpload(*principal, request);
    if (!connected.robot && response.code() == 0) {
      if (std::optional<int32_t> id = store_->FindRobot(response.robot())) connected.Attach(*id);
    }
    grpc::ByteBuffer out;
    bool own_buffer = false;
    if (!grpc::SerializationTraits<adit::v1::UploadSubmapsResponse>::Serialize(response, &out,
                                                                               &own_buffer)
             .ok()) {
      return ToGrpc(absl::InternalError("upload stream: cannot serialise an ack"));
    }
    slot.Expect("ack write", stream_options_.write_timeout_s);
    const bool written = stream->Write(out);
    slot.Arrived();
    if (!written) break;  // the client went away; what is stored stays stored
  }
  if (absl::Status timed_out = slot.TimedOut(); !timed_out.ok()) return ToGrpc(timed_out);
  return grpc::Status::OK;
}

}  // namespace adit::server
