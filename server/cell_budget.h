// A budget of map cells shared by concurrent GetMap builds (a build holds about 8 bytes per
// cell: the grid's log-odds and known flags, its bytes and the response). A build of N cells
// holds N cells of the budget while it runs; one that does not fit waits up to `wait_s` for
// running builds to end, then is refused with RESOURCE_EXHAUSTED naming the budget. A build
// larger than the whole budget is refused at once.
// Thread-safety: all methods are thread-safe (in_use_ is guarded by mutex_, checked by clang's
// -Wthread-safety); a Lease is released by its destructor.
#pragma once

#include <cstdint>

#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"

namespace adit::server {

class CellBudget {
 public:
  CellBudget(int64_t capacity_cells, double wait_s);

  class Lease {
   public:
    Lease(Lease&& other) noexcept : budget_(other.budget_), cells_(other.cells_) {
      other.budget_ = nullptr;
    }
    Lease(const Lease&) = delete;
    Lease& operator=(const Lease&) = delete;
    Lease& operator=(Lease&&) = delete;
    ~Lease();

   private:
    friend class CellBudget;
    Lease(CellBudget* budget, int64_t cells) : budget_(budget), cells_(cells) {}
    CellBudget* budget_;
    int64_t cells_;
  };

  absl::StatusOr<Lease> Acquire(int64_t cells) ABSL_LOCKS_EXCLUDED(mutex_);
  int64_t in_use() const ABSL_LOCKS_EXCLUDED(mutex_);
  int64_t capacity() const { return capacity_; }

 private:
  const int64_t capacity_;
  const double wait_s_;
  mutable absl::Mutex mutex_;
  absl::CondVar released_;
  int64_t in_use_ ABSL_GUARDED_BY(mutex_) = 0;
};

}  // namespace adit::server
