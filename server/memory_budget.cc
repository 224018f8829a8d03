#include "server/memory_budget.h"

#include <algorithm>
#include <utility>

#include "absl/strings/cord.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/time/clock.h"

namespace adit::server {
namespace {

constexpr char kNeverFitsPayload[] = "adit.server.MemoryBudget/never-fits";

}  // namespace

std::string MebibytesText(int64_t bytes) {
  return absl::StrFormat("%.1f MiB", double(bytes) / double(1 << 20));
}

MemoryBudget::MemoryBudget(std::string name, int64_t capacity_bytes, double wait_s)
    : name_(std::move(name)), capacity_(capacity_bytes), wait_s_(wait_s) {}

MemoryBudget::Lease& MemoryBudget::Lease::operator=(Lease&& other) noexcept {
  if (this != &other) {
    Release();
    budget_ = std::exchange(other.budget_, nullptr);
    bytes_ = std::exchange(other.bytes_, 0);
  }
  return *this;
}

void MemoryBudget::Lease::Release() {
  if (budget_ == nullptr) return;
  absl::MutexLock lock(&budget_->mutex_);
  budget_->in_use_ -= bytes_;
  budget_->released_.SignalAll();
  budget_ = nullptr;
  bytes_ = 0;
}

bool MemoryBudget::Lease::Resize(int64_t bytes) {
  if (budget_ == nullptr || bytes < 0) return false;
  absl::MutexLock lock(&budget_->mutex_);
  if (bytes > bytes_ && budget_->in_use_ + (bytes - bytes_) > budget_->capacity_) return false;
  budget_->in_use_ += bytes - bytes_;
  if (bytes < bytes_) budget_->released_.SignalAll();
  bytes_ = bytes;
  return true;
}

absl::StatusOr<MemoryBudget::Lease> MemoryBudget::Acquire(int64_t bytes, absl::string_view what) {
  return Acquire(bytes, what, wait_s_);
}

absl::StatusOr<MemoryBudget::Lease> MemoryBudget::Acquire(int64_t bytes, absl::string_view what,
                                                          double wait_s) {
  bytes = std::max<int64_t>(bytes, 0);
  if (bytes > capacity_) {
    absl::Status refused = absl::ResourceExhaustedError(
        absl::StrCat(what, " needs about ", MebibytesText(bytes), ", more than the whole ",
                     name_, " of ", MebibytesText(capacity_)));
    refused.SetPayload(kNeverFitsPayload, absl::Cord("1"));
    return refused;
  }
  absl::MutexLock lock(&mutex_);
  const absl::Time until = absl::Now() + absl::Seconds(std::max(0.0, wait_s));
  const auto fits = [&]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mutex_) {
    return in_use_ + bytes <= capacity_;
  };
  while (!fits() && !released_.WaitWithDeadline(&mutex_, until)) {
  }
  if (!fits()) {
    return absl::ResourceExhaustedError(absl::StrCat(
        what, " needs about ", MebibytesText(bytes), ", but ", MebibytesText(in_use_), " of the ",
        name_, " of ", MebibytesText(capacity_), " are held by other calls (waited ",
        absl::StrFormat("%.3g", std::max(0.0, wait_s)), " s); retry later"));
  }
  in_use_ += bytes;
  return Lease(this, bytes);
}

int64_t MemoryBudget::in_use() const {
  absl::MutexLock lock(&mutex_);
  return in_use_;
}

bool MemoryBudget::NeverFits(const absl::Status& status) {
  return status.GetPayload(kNeverFitsPayload).has_value();
}

}  // namespace adit::server
