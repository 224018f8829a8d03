// WatchMap's admission and write deadline (docs/operations.md "WatchMap slots"). Each open
// stream holds a slot (and a gRPC thread, blocked in ServerWriter::Write while its client does
// not read: HTTP/2 flow control). So that no client can hold them all:
// - a principal (one token; without a tokens file, the loopback clients together) may hold at
//   most max_per_principal slots: beyond, RESOURCE_EXHAUSTED naming the cap;
// - a watcher whose update has not been accepted for write_deadline_s (its client stopped
//   reading) is dropped with DEADLINE_EXCEEDED "did not read for D s";
// - when every slot is taken, the watcher whose write has been pending longest is dropped
//   (RESOURCE_EXHAUSTED) to admit the new one, if that write has been pending for
//   min(1 s, write_deadline_s) or more ("stalled"); otherwise (all are reading) the new one is
//   refused with RESOURCE_EXHAUSTED naming the limit.
// Dropping calls the slot's `drop` with the status: the caller cancels the stream with it (gRPC
// sends the status ahead of the unread data and fails the blocked Write). A dropped slot stops
// counting at once; the handler frees it on return. One reaper thread watches the deadlines.
// Thread-safety: all methods are thread-safe; a Slot belongs to its handler's thread. The slots
// are guarded by mutex_ (checked by clang's -Wthread-safety).
#pragma once

#include <chrono>
#include <cstdint>
#include <functional>
#include <list>
#include <memory>
#include <optional>
#include <string>
#include <thread>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"

namespace adit::server {

struct WatchSlotOptions {
  int max_watchers = 32;       // slots in all
  int max_per_principal = 8;   // slots per token (or for the loopback clients together)
  double write_deadline_s = 30;  // an update not accepted for this long drops its watcher
};

class WatchSlots {
 public:
  using Clock = std::chrono::steady_clock;
  using Drop = std::function<void(const absl::Status&)>;

 private:
  struct Entry {
    std::string principal;  // the cap's key
    Drop drop;
    std::optional<Clock::time_point> writing_since;  // a write pending since
    bool dropped = false;
  };

 public:
  // One admitted watcher; its destructor frees the slot.
  class Slot {
   public:
    ~Slot();
    Slot(const Slot&) = delete;
    Slot& operator=(const Slot&) = delete;
    // Around each write of an update (ServerWriter::Write).
    void BeginWrite();
    void EndWrite();

   private:
    friend class WatchSlots;
    Slot(WatchSlots* slots, std::list<Entry>::iterator entry) : slots_(slots), entry_(entry) {}
    WatchSlots* slots_;
    std::list<Entry>::iterator entry_;
  };

  // Rejects a non-positive limit or deadline (InvalidArgument naming the option).
  static absl::Status Validate(const WatchSlotOptions& options);
  explicit WatchSlots(const WatchSlotOptions& options);
  ~WatchSlots();  // stops the reaper; every Slot must be gone
  WatchSlots(const WatchSlots&) = delete;
  WatchSlots& operator=(const WatchSlots&) = delete;

  // Admits a watcher of `principal` (`who` names it in messages, e.g. "this operator token"), or
  // RESOURCE_EXHAUSTED. `drop` cancels its stream with a status (called at most once, under
  // the slots' lock: it must not block or call back).
  absl::StatusOr<std::unique_ptr<Slot>> Admit(const std::string& principal,
                                              const std::string& who, Drop drop)
      ABSL_LOCKS_EXCLUDED(mutex_);

  int open() const ABSL_LOCKS_EXCLUDED(mutex_);  // admitted and not dropped
  int64_t dropped() const ABSL_LOCKS_EXCLUDED(mutex_);  // watchers dropped so far
  // Tests: blocks until `n` watchers have been dropped in all, or `deadline`; true if they were.
  bool WaitUntilDropped(int64_t n, Clock::time_point deadline) const ABSL_LOCKS_EXCLUDED(mutex_);
  // Tests: blocks until `n` watchers are stalled (a write pending for the eviction's minimum),
  // or `deadline`; true if they are.
  bool WaitUntilStalled(int n, Clock::time_point deadline) const ABSL_LOCKS_EXCLUDED(mutex_);

 private:
  void Reap() ABSL_LOCKS_EXCLUDED(mutex_);  // the reaper thread
  void DropLocked(Entry& entry, const absl::Status& status) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mutex_);
  int StalledLocked(Clock::time_point now) const ABSL_EXCLUSIVE_LOCKS_REQUIRED(mutex_);

  const WatchSlotOptions options_;
  const Clock::duration deadline_;
  const Clock::duration stalled_after_;  // min(1 s, deadline_)
  mutable absl::Mutex mutex_;
  mutable absl::CondVar changed_;
  std::list<Entry> entries_ ABSL_GUARDED_BY(mutex_);
  int64_t dropped_ ABSL_GUARDED_BY(mutex_) = 0;
  bool stop_ ABSL_GUARDED_BY(mutex_) = false;
  std::thread reaper_;
};

}  // namespace adit::server
