// SubmapUploader: streams one robot's finished submaps to the server over the UploadSubmaps
// bidirectional stream and keeps every submap until the server acknowledges it as durable
// (docs/design.md "Data flow" 3; the robot integrator's "no lost data on a dropped link").
//
// Protocol:
// - Send() converts and queues a submap and returns at once. A background thread keeps one
//   stream open (reopening it when there is something to send), and per stream a writer thread
//   writes queued submaps in index order while a reader thread reads the acknowledgements
//   (one per submap).
// - An ack with code 0 (duplicate = true included: the server already held it) drops the submap.
//   An ack with another code is a refusal (e.g. INVALID_ARGUMENT naming the field): the submap
//   is dropped, NOT resent, recorded as a permanent error, reported to `on_refused` and by every
//   later Flush(). Exception: UNAVAILABLE, ABORTED and DEADLINE_EXCEEDED acks mean "not stored
//   now" (e.g. the server's storage failed): that submap and every later refusal on the same
//   stream (out-of-order consequences) are kept, and the stream is restarted as for a dropped
//   link.
// - When the stream breaks (UNAVAILABLE, server gone, no ack within ack_timeout_s) the thread
//   reconnects with exponential backoff (initial_backoff_s doubling up to max_backoff_s),
//   registers the robot again, and resends every unacknowledged submap in index order. The
//   server is idempotent by (robot, index), so a submap that was stored but whose ack was lost
//   is acknowledged again as a duplicate and not stored twice: no loss, no duplicates.
// - When no acknowledgement arrives for patience_s while submaps are pending and the link is
//   down, the uploader gives up: Flush() and Send() return UNAVAILABLE. Errors that a retry cannot
//   fix (UNAUTHENTICATED, PERMISSION_DENIED, ...) stop it at once with that code.
// - Close() (and the destructor) stops the thread at once; unacknowledged submaps are dropped
//   (call Flush() first). Pending() returns the indices still unacknowledged.
//
// Thread-safety: every public method may be called from any thread, concurrently. `on_refused`
// runs on the uploader's internal thread with no lock held; it must not call Close() or Flush().
// The state is guarded by mu_ (checked by clang's -Wthread-safety): the queue (its entries are
// reached through it only), the stats, the refusals and the open stream's state.
#pragma once

#include <cstdint>
#include <functional>
#include <limits>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "client/map_client.h"
#include "core/submap.h"

namespace adit::v1 {
class Submap;
}  // namespace adit::v1

namespace adit::client {

struct UploaderOptions {
  double initial_backoff_s = 0.1;   // first wait before a reconnection attempt
  double max_backoff_s = 5.0;       // the wait doubles up to this
  // Give up when, with submaps pending, no ack has arrived for this long since the link broke.
  double patience_s = 120.0;
  // A written submap without an ack for this long means a dead link: the stream is restarted.
  double ack_timeout_s = 60.0;
  // Send() refuses (RESOURCE_EXHAUSTED) a submap whose message is larger than this; the
  // server's default maximum receive size is 32 MiB.
  int64_t max_message_bytes = 32 << 20;
  // Called once per refused submap with the server's status (code and message).
  std::function<void(int64_t index, const absl::Status& status)> on_refused;
};

struct UploaderStats {
  int64_t queued = 0;       // Send() calls accepted
  int64_t sent = 0;         // submaps written at least once
  int64_t resent = 0;       // writes of a submap already written on an earlier stream
  int64_t acked = 0;        // acknowledged with code 0 (durable on the server)
  int64_t duplicates = 0;   // of which the server already held (duplicate = true)
  int64_t refused = 0;      // acknowledged with an error code (not resent)
  int64_t reconnects = 0;   // streams opened after the first
  int64_t pending = 0;      // queued, not yet acknowledged
  double last_ack_latency_s = 0;  // last write -> its ack
  int64_t server_next_index = 0;  // next_submap_index of the last registration
};

class SubmapUploader {
 public:
  // Registers `robot` (synchronously: an unreachable server or a bad token fails here) and
  // starts the background thread. `client_options` provides the token and deadlines.
  static absl::StatusOr<std::unique_ptr<SubmapUploader>> Open(
      std::shared_ptr<grpc::Channel> channel, const ClientOptions& client_options,
      const std::string& robot, const UploaderOptions& options);
  ~SubmapUploader();  // Close()
  SubmapUploader(const SubmapUploader&) = delete;
  SubmapUploader& operator=(const SubmapUploader&) = delete;

  // The registration made by Open(): robot id and where the server's copy of this robot ends.
  const RobotRegistration& registration() const { return registration_; }

  // Queues `submap` (its id.robot is ignored: the uploader's robot name is used). Fails with
  // FAILED_PRECONDITION after Close(), with the uploader's permanent error once it gave up,
  // INVALID_ARGUMENT for a negative index or an index already queued and not yet acknowledged,
  // RESOURCE_EXHAUSTED when the message exceeds max_message_bytes.
  absl::Status Send(const core::Submap& submap) ABSL_LOCKS_EXCLUDED(mu_);

  // Blocks until every queued submap is acknowledged (or refused). Returns OK when all were
  // stored; the first refusal (its code, naming the submap) if any submap was ever refused;
  // DEADLINE_EXCEEDED after timeout_s, or the permanent error (UNAVAILABLE when patience ran
  // out), both naming how many submaps are still pending.
  absl::Status Flush(double timeout_s) ABSL_LOCKS_EXCLUDED(mu_);

  // Stops the stream and the thread; unacknowledged submaps are dropped. Idempotent.
  void Close() ABSL_LOCKS_EXCLUDED(mu_);

  UploaderStats stats() const ABSL_LOCKS_EXCLUDED(mu_);
  // Unacknowledged indices, ascending.
  std::vector<int64_t> Pending() const ABSL_LOCKS_EXCLUDED(mu_);
  // Every refusal so far: (index, status).
  std::vector<std::pair<int64_t, absl::Status>> Refusals() const ABSL_LOCKS_EXCLUDED(mu_);

 private:
  struct Entry;
  struct Stream;
  SubmapUploader(std::shared_ptr<grpc::Channel> channel, ClientOptions client_options,
                 std::string robot, UploaderOptions options, RobotRegistration registration);

  // The open stream's state (one stream at a time: RunStream resets it when it opens one).
  struct StreamState {
    bool reader_done = false;
    bool writer_stop = false;
    bool poisoned = false;  // a transient refusal arrived: restart the stream
    absl::Status poison;
    int64_t acks = 0;
  };

  void Run() ABSL_LOCKS_EXCLUDED(mu_);
  // Registers the robot again before a new stream (cancellable by Close()).
  absl::StatusOr<RobotRegistration> Reregister() ABSL_LOCKS_EXCLUDED(mu_);
  // One stream's life: open, write and read until it breaks or Close(). Returns its final
  // status; *acks receives how many acknowledgements it brought.
  absl::Status RunStream(int64_t* acks) ABSL_LOCKS_EXCLUDED(mu_);
  void ReadAcks(Stream* stream) ABSL_LOCKS_EXCLUDED(mu_);
  // Writes unwritten submaps in index order.
  void WriteSubmaps(Stream* stream) ABSL_LOCKS_EXCLUDED(mu_);
  // Waits up to `seconds` (bounded by the remaining patience) unless closing; false if closing.
  bool WaitBackoff(double seconds) ABSL_LOCKS_EXCLUDED(mu_);
  // True (and the uploader failed with UNAVAILABLE) when the patience ran out.
  bool PatienceExhausted() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // Permanent error; wakes everyone.
  void Fail(absl::Status status) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);

  const std::shared_ptr<grpc::Channel> channel_;
  const ClientOptions client_options_;
  const std::string robot_;
  const UploaderOptions options_;
  const RobotRegistration registration_;
  MapClient client_;  // authorization metadata and registration

  mutable absl::Mutex mu_;
  absl::CondVar cv_;  // state changes: queue, acks, stream end, failure, closing
  // Unacknowledged, by index.
  std::map<int64_t, std::unique_ptr<Entry>> pending_ ABSL_GUARDED_BY(mu_);
  UploaderStats stats_ ABSL_GUARDED_BY(mu_);
  std::vector<std::pair<int64_t, absl::Status>> refusals_ ABSL_GUARDED_BY(mu_);
  absl::Status fatal_ ABSL_GUARDED_BY(mu_);  // permanent error (the uploader gave up)
  bool closing_ ABSL_GUARDED_BY(mu_) = false;
  int64_t stream_generation_ ABSL_GUARDED_BY(mu_) = 0;  // increases with every opened stream
  // The open stream (owned by RunStream), for Close(), and its state.
  Stream* stream_ ABSL_GUARDED_BY(mu_) = nullptr;
  StreamState stream_state_ ABSL_GUARDED_BY(mu_);
  // A running Reregister(), for Close().
  grpc::ClientContext* register_context_ ABSL_GUARDED_BY(mu_) = nullptr;
  // Link broken with submaps pending, since (steady s).
  std::optional<double> outage_start_s_ ABSL_GUARDED_BY(mu_);
  std::thread thread_;
};

}  // namespace adit::client
