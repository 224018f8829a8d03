#include "server/cell_budget.h"

#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"

namespace adit::server {

CellBudget::CellBudget(int64_t capacity_cells, double wait_s)
    : capacity_(capacity_cells), wait_s_(wait_s) {}

CellBudget::Lease::~Lease() {
  if (budget_ == nullptr) return;
  absl::MutexLock lock(&budget_->mutex_);
  budget_->in_use_ -= cells_;
  budget_->released_.SignalAll();
}

absl::StatusOr<CellBudget::Lease> CellBudget::Acquire(int64_t cells) {
  if (cells > capacity_) {
    return absl::ResourceExhaustedError(
        absl::StrCat("map of ", cells, " cells exceeds the budget of ", capacity_,
                     " cells for maps built at once (--max-map-cells-in-flight)"));
  }
  absl::MutexLock lock(&mutex_);
  const absl::Time until = absl::Now() + absl::Seconds(wait_s_);
  const auto fits = [&]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mutex_) {
    return in_use_ + cells <= capacity_;
  };
  while (!fits() && !released_.WaitWithDeadline(&mutex_, until)) {
  }
  if (!fits()) {
    return absl::ResourceExhaustedError(absl::StrCat(
        "maps of ", in_use_, " cells are being built, and ", cells, " more exceed the budget of ",
        capacity_, " cells for maps built at once (--max-map-cells-in-flight); retry later"));
  }
  in_use_ += cells;
  return Lease(this, cells);
}

int64_t CellBudget::in_use() const {
  absl::MutexLock lock(&mutex_);
  return in_use_;
}

}  // namespace adit::server
