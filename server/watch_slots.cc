#include "server/watch_slots.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"
#include "core/steady_deadline.h"

namespace adit::server {
namespace {

WatchSlots::Clock::duration Seconds(double s) {
  return std::chrono::duration_cast<WatchSlots::Clock::duration>(std::chrono::duration<double>(s));
}

}  // namespace

absl::Status WatchSlots::Validate(const WatchSlotOptions& options) {
  if (options.max_watchers < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("max_watchers: must be at least 1, got ", options.max_watchers));
  }
  if (options.max_per_principal < 1) {
    return absl::InvalidArgumentError(absl::StrCat(
        "max_watchers_per_token: must be at least 1, got ", options.max_per_principal));
  }
  if (!std::isfinite(options.write_deadline_s) || !(options.write_deadline_s > 0) ||
      options.write_deadline_s > 86400) {
    return absl::InvalidArgumentError(absl::StrCat(
        "watch_write_deadline_s: must be in (0, 86400] s, got ", options.write_deadline_s));
  }
  return absl::OkStatus();
}

WatchSlots::WatchSlots(const WatchSlotOptions& options)
    : options_(options),
      deadline_(Seconds(options.write_deadline_s)),
      stalled_after_(std::min(deadline_, Clock::duration(std::chrono::seconds(1)))) {
  reaper_ = std::thread([this] { Reap(); });
}

WatchSlots::~WatchSlots() {
  {
    absl::MutexLock lock(&mutex_);
    stop_ = true;
  }
  changed_.SignalAll();
  reaper_.join();
}

void WatchSlots::DropLocked(Entry& entry, const absl::Status& status) {
  entry.dropped = true;
  ++dropped_;
  entry.drop(status);
  changed_.SignalAll();
}

int WatchSlots::StalledLocked(Clock::time_point now) const {
  int n = 0;
  for (const Entry& e : entries_) {
    n += !e.dropped && e.writing_since && now - *e.writing_since >= stalled_after_;
  }
  return n;
}

absl::StatusOr<std::unique_ptr<WatchSlots::Slot>> WatchSlots::Admit(const std::string& principal,
                                                                    const std::string& who,
                                                                    Drop drop) {
  absl::MutexLock lock(&mutex_);
  const Clock::time_point now = Clock::now();
  int open = 0, mine = 0;
  Entry* slowest = nullptr;  // the open watcher whose write has been pending longest
  for (Entry& e : entries_) {
    if (e.dropped) continue;
    ++open;
    mine += e.principal == principal;
    if (e.writing_since && (slowest == nullptr || *e.writing_since < *slowest->writing_since)) {
      slowest = &e;
    }
  }
  if (mine >= options_.max_per_principal) {
    return absl::ResourceExhaustedError(absl::StrCat(
        "WatchMap: ", who, " holds ", mine, " watchers already (the limit per token, ",
        "--max-watchers-per-token, is ", options_.max_per_principal, ")"));
  }
  if (open >= options_.max_watchers) {
    if (slowest == nullptr || now - *slowest->writing_since < stalled_after_) {
      return absl::ResourceExhaustedError(absl::StrCat(
          "WatchMap: ", options_.max_watchers,
          " watchers are open already (the server's limit, --max-watchers) and all of them read"));
    }
    const double stalled_s = std::chrono::duration<double>(now - *slowest->writing_since).count();
    DropLocked(*slowest, absl::ResourceExhaustedError(absl::StrCat(
                             "WatchMap: dropped to admit another watcher: every slot (",
                             options_.max_watchers, ") was taken and this watcher had not read ",
                             "its update for ", absl::SixDigits(stalled_s), " s")));
  }
  entries_.push_back(Entry{principal, std::move(drop), std::nullopt, false});
  return std::unique_ptr<Slot>(new Slot(this, std::prev(entries_.end())));
}

WatchSlots::Slot::~Slot() {
  absl::MutexLock lock(&slots_->mutex_);
  slots_->entries_.erase(entry_);
  slots_->changed_.SignalAll();
}

void WatchSlots::Slot::BeginWrite() {
  absl::MutexLock lock(&slots_->mutex_);
  entry_->writing_since = Clock::now();
  slots_->changed_.SignalAll();
}

void WatchSlots::Slot::EndWrite() {
  absl::MutexLock lock(&slots_->mutex_);
  entry_->writing_since.reset();
}

int WatchSlots::open() const {
  absl::MutexLock lock(&mutex_);
  int n = 0;
  for (const Entry& e : entries_) n += !e.dropped;
  return n;
}

int64_t WatchSlots::dropped() const {
  absl::MutexLock lock(&mutex_);
  return dropped_;
}

bool WatchSlots::WaitUntilDropped(int64_t n, Clock::time_point deadline) const {
  absl::MutexLock lock(&mutex_);
  const absl::Time until = core::SteadyDeadline(deadline);
  while (dropped_ < n && !changed_.WaitWithDeadline(&mutex_, until)) {
  }
  return dropped_ >= n;
}

bool WatchSlots::WaitUntilStalled(int n, Clock::time_point deadline) const {
  absl::MutexLock lock(&mutex_);
  for (;;) {
    const Clock::time_point now = Clock::now();
    if (StalledLocked(now) >= n) return true;
    if (now >= deadline) return false;
    // Wake when the next pending write becomes stalled, or something changes.
    Clock::time_point next = deadline;
    for (const Entry& e : entries_) {
      if (!e.dropped && e.writing_since && *e.writing_since + stalled_after_ > now) {
        next = std::min(next, *e.writing_since + stalled_after_);
      }
    }
    changed_.WaitWithDeadline(&mutex_, core::SteadyDeadline(next));
  }
}

void WatchSlots::Reap() {
  absl::MutexLock lock(&mutex_);
  while (!stop_) {
    const Clock::time_point now = Clock::now();
    Clock::time_point next = Clock::time_point::max();
    for (Entry& e : entries_) {
      if (e.dropped || !e.writing_since) continue;
      if (now - *e.writing_since >= deadline_) {
        DropLocked(e, absl::DeadlineExceededError(absl::StrCat(
                          "WatchMap: dropped: this watcher did not read its update for ",
                          options_.write_deadline_s, " s (the write deadline, ",
                          "--watch-write-deadline)")));
      } else {
        next = std::min(next, *e.writing_since + deadline_);
      }
    }
    changed_.WaitWithDeadline(&mutex_, core::SteadyDeadline(next));
  }
}

}  // namespace adit::server
