// One budget of bytes shared by the server's read calls (`--read-budget-mb`): GetMap builds,
// GetTrajectories answers, /api/watch bodies and PlanRoute's grids (docs/operations.md "Read
// budget"). A call holds a Lease of the bytes it estimates before allocating them; one that does
// not fit waits up to `wait_s` for leases to be returned, then is refused with RESOURCE_EXHAUSTED
// naming the budget and the sizes ("busy"). A call larger than the whole budget is refused at
// once, also RESOURCE_EXHAUSTED, and NeverFits(status) tells the two refusals apart (a status
// payload), so a front end may answer that case as a bad request instead.
// A Lease may be resized (a cached planner's grids grow and shrink) and released early.
// Thread-safety: all methods are thread-safe (in_use_ is guarded by mutex_, checked by clang's
// -Wthread-safety); a Lease belongs to one owner and is released by its destructor.
#pragma once

#include <cstdint>
#include <string>


#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "absl/synchronization/mutex.h"

namespace adit::server {

class MemoryBudget {
 public:
  // `name` is how refusals name the budget, e.g. "the read budget (--read-budget-mb)".
  MemoryBudget(std::string name, int64_t capacity_bytes, double wait_s);

  class Lease {
   public:
    Lease() = default;  // holds nothing
    Lease(Lease&& other) noexcept : budget_(other.budget_), bytes_(other.bytes_) {
      other.budget_ = nullptr;
      other.bytes_ = 0;
    }
    Lease& operator=(Lease&& other) noexcept;
    Lease(const Lease&) = delete;
    Lease& operator=(const Lease&) = delete;
    ~Lease() { Release(); }

    int64_t bytes() const { return bytes_; }
    void Release();
    // Shrinks without waiting; grows only when the budget has room now (false otherwise, the
    // lease unchanged). A lease that holds nothing cannot be resized.
    bool Resize(int64_t bytes);

   private:
    friend class MemoryBudget;
    Lease(MemoryBudget* budget, int64_t bytes) : budget_(budget), bytes_(bytes) {}
    MemoryBudget* budget_ = nullptr;
    int64_t bytes_ = 0;
  };

  // `what` names the call in the refusal ("GetMap of 1200 x 900 cells").
  absl::StatusOr<Lease> Acquire(int64_t bytes, absl::string_view what)
      ABSL_LOCKS_EXCLUDED(mutex_);
  // The same, waiting at most `wait_s` (<= 0: not at all) instead of the budget's wait.
  absl::StatusOr<Lease> Acquire(int64_t bytes, absl::string_view what, double wait_s)
      ABSL_LOCKS_EXCLUDED(mutex_);
  int64_t in_use() const ABSL_LOCKS_EXCLUDED(mutex_);
  int64_t capacity() const { return capacity_; }
  double wait_s() const { return wait_s_; }
  const std::string& name() const { return name_; }

  // True for Acquire's refusal of a call larger than the whole budget (no wait can help).
  static bool NeverFits(const absl::Status& status);

 private:
  const std::string name_;
  const int64_t capacity_;
  const double wait_s_;
  mutable absl::Mutex mutex_;
  absl::CondVar released_;
  int64_t in_use_ ABSL_GUARDED_BY(mutex_) = 0;
};

// "12.3 MiB", for the refusals and the logs.
std::string MebibytesText(int64_t bytes);

}  // namespace adit::server
