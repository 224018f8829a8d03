#include "client/submap_uploader.h"

#include <algorithm>
#include <chrono>
#include <utility>

#include <grpcpp/grpcpp.h>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "adit/v1/robot_service.grpc.pb.h"
#include "core/steady_deadline.h"
#include "proto/convert.h"

namespace adit::client {
namespace {

using Request = v1::UploadSubmapsRequest;
using Response = v1::UploadSubmapsResponse;

double NowS() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

std::chrono::steady_clock::time_point SteadyAt(double t_s) {
  return std::chrono::steady_clock::time_point(
      std::chrono::duration_cast<std::chrono::steady_clock::duration>(
          std::chrono::duration<double>(t_s)));
}

// Failures a new stream may fix; the others (auth, bad request, unimplemented) it cannot.
bool Retryable(const absl::Status& status) {
  switch (status.code()) {
    case absl::StatusCode::kOk:  // the server ended the stream (e.g. shutting down)
    case absl::StatusCode::kCancelled:
    case absl::StatusCode::kUnknown:
    case absl::StatusCode::kDeadlineExceeded:
    case absl::StatusCode::kResourceExhausted:
    case absl::StatusCode::kAborted:
    case absl::StatusCode::kInternal:
    case absl::StatusCode::kUnavailable:
      return true;
    default:
      return false;
  }
}

// Per-submap ack codes that mean "not now" rather than "never": the submap is kept and resent.
bool TransientAck(absl::StatusCode code) {
  return code == absl::StatusCode::kUnavailable || code == absl::StatusCode::kAborted ||
         code == absl::StatusCode::kDeadlineExceeded;
}

}  // namespace

// Reached through pending_ only, so guarded by mu_ with it.
struct SubmapUploader::Entry {
  std::shared_ptr<const Request> request;
  int64_t written_generation = 0;  // stream that last wrote it; 0 = never written
  double write_time_s = 0;
};

struct SubmapUploader::Stream {
  grpc::ClientContext context;
  std::unique_ptr<grpc::ClientReaderWriter<Request, Response>> rw;
  int64_t generation = 0;  // set before its reader and writer start; its flags: stream_state_
};

absl::StatusOr<std::unique_ptr<SubmapUploader>> SubmapUploader::Open(
    std::shared_ptr<grpc::Channel> channel, const ClientOptions& client_options,
    const std::string& robot, const UploaderOptions& options) {
  if (!(options.initial_backoff_s > 0) || !(options.max_backoff_s >= options.initial_backoff_s)) {
    return absl::InvalidArgumentError(
        "uploader backoff: need 0 < initial_backoff_s <= max_backoff_s");
  }
  if (!(options.patience_s >= 0)) return absl::InvalidArgumentError("patience_s: must be >= 0");
  if (!(options.ack_timeout_s > 0)) return absl::InvalidArgumentError("ack_timeout_s: must be > 0");
  if (options.max_message_bytes <= 0) {
    return absl::InvalidArgumentError("max_message_bytes: must be > 0");
  }
  MapClient client(channel, client_options);
  absl::StatusOr<RobotRegistration> registration = client.RegisterRobot(robot);
  if (!registration.ok()) {
    return absl::Status(registration.status().code(),
                        absl::StrCat("registering robot '", robot,
                                     "': ", std::string(registration.status().message())));
  }
  std::unique_ptr<SubmapUploader> uploader(
      new SubmapUploader(std::move(channel), client_options, robot, options, *registration));
  uploader->thread_ = std::thread([u = uploader.get()] { u->Run(); });
  return uploader;
}

SubmapUploader::SubmapUploader(std::shared_ptr<grpc::Channel> channel, ClientOptions client_options,
                               std::string robot, UploaderOptions options,
                               RobotRegistration registration)
    : channel_(channel),
      client_options_(client_options),
      robot_(std::move(robot)),
      options_(std::move(options)),
      registration_(std::move(registration)),
      client_(std::move(channel), std::move(client_options)) {
  stats_.server_next_index = registration_.next_submap_index;
}

SubmapUploader::~SubmapUploader() { Close(); }

absl::Status SubmapUploader::Send(const core::Submap& submap) {
  {
    absl::MutexLock lock(&mu_);
    if (closing_) return absl::FailedPreconditionError("uploader is closed");
    if (!fatal_.ok()) return fatal_;
  }
  if (submap.id.index < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("submap.index: ", submap.id.index, " is negative"));
  }
  auto request = std::make_shared<Request>();
  proto_convert::ToProto(submap, robot_, request->mutable_submap());
  const size_t bytes = request->ByteSizeLong();
  if (int64_t(bytes) > options_.max_message_bytes) {
    return absl::ResourceExhaustedError(absl::StrCat("submap ", submap.id.index, ": ", bytes,
                                                     " bytes exceed max_message_bytes ",
                                                     options_.max_message_bytes));
  }
  absl::MutexLock lock(&mu_);
  if (closing_) return absl::FailedPreconditionError("uploader is closed");
  if (!fatal_.ok()) return fatal_;
  auto entry = std::make_unique<Entry>();
  entry->request = std::move(request);
  if (!pending_.emplace(submap.id.index, std::move(entry)).second) {
    return absl::InvalidArgumentError(absl::StrCat(
        "submap.index: ", submap.id.index, " is already queued and not yet acknowledged"));
  }
  ++stats_.queued;
  cv_.SignalAll();
  return absl::OkStatus();
}

absl::Status SubmapUploader::Flush(double timeout_s) {
  const auto deadline = std::chrono::steady_clock::now() +
                        std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                            std::chrono::duration<double>(std::max(0.0, timeout_s)));
  absl::MutexLock lock(&mu_);
  const absl::Time until = core::SteadyDeadline(deadline);
  while (!(pending_.empty() || !fatal_.ok() || closing_) && !cv_.WaitWithDeadline(&mu_, until)) {
  }
  if (pending_.empty()) {
    if (refusals_.empty()) return absl::OkStatus();
    const absl::Status& first = refusals_.front().second;
    return absl::Status(first.code(), absl::StrCat(refusals_.size(), " submap(s) refused; first: ",
                                                   std::string(first.message())));
  }
  const std::string still = absl::StrCat(pending_.size(), " submap(s) still pending");
  if (!fatal_.ok()) {
    return absl::Status(fatal_.code(), absl::StrCat(std::string(fatal_.message()), "; ", still));
  }
  if (closing_) return absl::FailedPreconditionError(absl::StrCat("uploader closed; ", still));
  return absl::DeadlineExceededError(absl::StrFormat("%s after %.3g s", still, timeout_s));
}

void SubmapUploader::Close() {
  {
    absl::MutexLock lock(&mu_);
    closing_ = true;
    if (stream_ != nullptr) stream_->context.TryCancel();
    if (register_context_ != nullptr) register_context_->TryCancel();
    cv_.SignalAll();
  }
  if (thread_.joinable() && thread_.get_id() != std::this_thread::get_id()) thread_.join();
}

UploaderStats SubmapUploader::stats() const {
  absl::MutexLock lock(&mu_);
  UploaderStats stats = stats_;
  stats.pending = int64_t(pending_.size());
  return stats;
}

std::vector<int64_t> SubmapUploader::Pending() const {
  absl::MutexLock lock(&mu_);
  std::vector<int64_t> indices;
  for (const auto& [index, entry] : pending_) indices.push_back(index);
  return indices;
}

std::vector<std::pair<int64_t, absl::Status>> SubmapUploader::Refusals() const {
  absl::MutexLock lock(&mu_);
  return refusals_;
}

void SubmapUploader::Fail(absl::Status status) {
  if (fatal_.ok()) fatal_ = std::move(status);
  cv_.SignalAll();
}

bool SubmapUploader::PatienceExhausted() {
  if (!outage_start_s_.has_value() || pending_.empty()) return false;
  const double down_s = NowS() - *outage_start_s_;
  if (down_s < options_.patience_s) return false;
  Fail(absl::UnavailableError(absl::StrFormat(
      "server %s unreachable for %.3g s (patience_s %.3g)", client_options_.server, down_s,
      options_.patience_s)));
  return true;
}

bool SubmapUploader::WaitBackoff(double seconds) {
  absl::MutexLock lock(&mu_);
  if (outage_start_s_.has_value()) {
    const double remaining_s = *outage_start_s_ + options_.patience_s - NowS();
    seconds = std::min(seconds, std::max(0.0, remaining_s));
  }
  const absl::Time until = core::SteadyDeadline(SteadyAt(NowS() + seconds));
  while (!closing_ && !cv_.WaitWithDeadline(&mu_, until)) {
  }
  return !closing_;
}

absl::StatusOr<RobotRegistration> SubmapUploader::Reregister() {
  auto stub = v1::RobotService::NewStub(channel_);
  grpc::ClientContext context;
  client_.PrepareContext(&context, client_options_.rpc_timeout_s);
  {
    absl::MutexLock lock(&mu_);
    if (closing_) return absl::CancelledError("uploader is closing");
    register_context_ = &context;
  }
  v1::RegisterRobotRequest request;
  request.set_robot(robot_);
  v1::RegisterRobotResponse response;
  const absl::Status status = ToAbslStatus(stub->RegisterRobot(&context, request, &response));
  {
    absl::MutexLock lock(&mu_);
    register_context_ = nullptr;
  }
  if (!status.ok()) return status;
  RobotRegistration registration;
  registration.robot = robot_;
  registration.robot_id = response.robot_id();
  registration.next_submap_index = response.next_submap_index();
  return registration;
}

void SubmapUploader::Run() {
  double backoff_s = options_.initial_backoff_s;
  bool first = true;
  while (true) {
    if (!first) {
      {
        absl::MutexLock lock(&mu_);
        // Idle: reconnect only when there is something to send.
        while (!(closing_ || !pending_.empty())) cv_.Wait(&mu_);
        if (closing_ || PatienceExhausted()) return;
      }
      absl::StatusOr<RobotRegistration> registration = Reregister();
      absl::ReleasableMutexLock lock(&mu_);
      if (closing_) return;
      if (!registration.ok()) {
        if (!Retryable(registration.status())) {
          Fail(absl::Status(registration.status().code(),
                            absl::StrCat("registering robot '", robot_, "' again: ",
                                         std::string(registration.status().message()))));
          return;
        }
        if (!outage_start_s_.has_value()) outage_start_s_ = NowS();
        lock.Release();
        if (!WaitBackoff(backoff_s)) return;
        backoff_s = std::min(2 * backoff_s, options_.max_backoff_s);
        continue;
      }
      stats_.server_next_index = registration->next_submap_index;
      ++stats_.reconnects;
    }
    first = false;
    int64_t acks = 0;
    const absl::Status status = RunStream(&acks);
    absl::ReleasableMutexLock lock(&mu_);
    if (closing_) return;
    if (acks > 0) backoff_s = options_.initial_backoff_s;
    if (!Retryable(status)) {
      Fail(absl::Status(status.code(), absl::StrCat("upload stream: ",
                                                    std::string(status.message()))));
      return;
    }
    if (pending_.empty()) {
      outage_start_s_.reset();  // nothing is waiting: no outage to count
      continue;
    }
    if (!outage_start_s_.has_value()) outage_start_s_ = NowS();
    if (PatienceExhausted()) return;
    lock.Release();
    if (!WaitBackoff(backoff_s)) return;
    backoff_s = std::min(2 * backoff_s, options_.max_backoff_s);
  }
}

absl::Status SubmapUploader::RunStream(int64_t* acks) {
  auto stub = v1::RobotService::NewStub(channel_);
  Stream stream;
  client_.PrepareContext(&stream.context, /*timeout_s=*/0);  // long-lived: no deadline
  {
    absl::MutexLock lock(&mu_);
    if (closing_) return absl::CancelledError("uploader is closing");
    stream.generation = ++stream_generation_;
    stream_ = &stream;
    stream_state_ = StreamState{};
  }
  stream.rw = stub->UploadSubmaps(&stream.context);
  std::thread reader([&] { ReadAcks(&stream); });
  std::thread writer([&] { WriteSubmaps(&stream); });

  // Supervise: the stream ends when the reader sees its end (server status, broken link, a
  // failed write kills the call too), on Close(), or when an ack is overdue (a silent server:
  // writes may even block on flow control, so this thread, not the writer, watches the time).
  absl::Status local_error;
  {
    absl::MutexLock lock(&mu_);
    while (!stream_state_.reader_done) {
      if (closing_) {
        stream.context.TryCancel();
        break;
      }
      double oldest_write_s = -1;
      for (const auto& [index, entry] : pending_) {
        if (entry->written_generation == stream.generation &&
            (oldest_write_s < 0 || entry->write_time_s < oldest_write_s)) {
          oldest_write_s = entry->write_time_s;
        }
      }
      if (oldest_write_s >= 0) {
        const double ack_deadline_s = oldest_write_s + options_.ack_timeout_s;
        if (NowS() >= ack_deadline_s) {
          local_error = absl::UnavailableError(absl::StrFormat(
              "no acknowledgement within ack_timeout_s %.3g", options_.ack_timeout_s));
          stream.context.TryCancel();
          break;
        }
        cv_.WaitWithDeadline(&mu_, core::SteadyDeadline(SteadyAt(ack_deadline_s)));
      } else {
        cv_.Wait(&mu_);
      }
    }
    stream_state_.writer_stop = true;
    cv_.SignalAll();
  }
  reader.join();
  writer.join();
  const absl::Status status = ToAbslStatus(stream.rw->Finish());
  absl::MutexLock lock(&mu_);
  stream_ = nullptr;
  *acks = stream_state_.acks;
  if (!local_error.ok()) return local_error;
  if (stream_state_.poisoned) return stream_state_.poison;
  return status;
}

void SubmapUploader::WriteSubmaps(Stream* stream) {
  while (true) {
    std::shared_ptr<const Request> request;
    {
      absl::MutexLock lock(&mu_);
      Entry* next = nullptr;
      while (!(stream_state_.writer_stop || stream_state_.reader_done || closing_)) {
        for (auto& [index, entry] : pending_) {  // lowest unwritten index first
          if (entry->written_generation != stream->generation) {
            next = entry.get();
            break;
          }
        }
        if (next != nullptr) break;
        cv_.Wait(&mu_);
      }
      if (next == nullptr) return;
      if (next->written_generation == 0) {
        ++stats_.sent;
      } else {
        ++stats_.resent;
      }
      next->written_generation = stream->generation;
      next->write_time_s = NowS();
      request = next->request;
      cv_.SignalAll();  // the supervisor watches the ack deadline of this write
    }
    if (!stream->rw->Write(*request)) return;  // the call is over; the reader sees its end
  }
}

void SubmapUploader::ReadAcks(Stream* stream) {
  Response response;
  while (stream->rw->Read(&response)) {
    std::function<void(int64_t, const absl::Status&)> callback;
    absl::Status refusal;
    {
      absl::MutexLock lock(&mu_);
      auto it = pending_.find(response.index());
      if (it == pending_.end() || it->second->written_generation != stream->generation) {
        continue;  // not ours, or not written on this stream: ignore
      }
      const auto code = absl::StatusCode(response.code());
      if (code != absl::StatusCode::kOk && (TransientAck(code) || stream_state_.poisoned)) {
        // The server could not store it now (e.g. "storage: ..."), or an earlier submap of this
        // stream could not be: later refusals (out of order) are its consequence. Keep them all
        // and restart the stream; they are resent in index order after the backoff.
        if (!stream_state_.poisoned) {
          stream_state_.poisoned = true;
          stream_state_.poison =
              absl::Status(code, absl::StrCat("submap ", response.index(),
                                              " not stored now: ", response.message()));
          stream->context.TryCancel();
          cv_.SignalAll();
        }
        continue;
      }
      ++stream_state_.acks;
      outage_start_s_.reset();  // the server answers and decides: the link works
      if (code == absl::StatusCode::kOk) {
        ++stats_.acked;
        if (response.duplicate()) ++stats_.duplicates;
        stats_.last_ack_latency_s = NowS() - it->second->write_time_s;
      } else {
        ++stats_.refused;
        refusal = absl::Status(code, absl::StrCat("submap ", response.index(), " of robot '",
                                                  robot_, "' refused: ", response.message()));
        refusals_.emplace_back(response.index(), refusal);
        callback = options_.on_refused;
      }
      pending_.erase(it);
      cv_.SignalAll();
    }
    if (callback) callback(response.index(), refusal);
  }
  absl::MutexLock lock(&mu_);
  stream_state_.reader_done = true;
  cv_.SignalAll();
}

}  // namespace adit::client
