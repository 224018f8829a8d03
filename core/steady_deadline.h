// A std::chrono::steady_clock deadline as the absl::Time that absl::CondVar::WaitWithDeadline
// takes (absl's waits are on absl::Time): the same remaining time from now. time_point::max()
// is absl::InfiniteFuture(), a deadline already passed is a time in the past (no wait).
// Thread-safety: a pure function.
#pragma once

#include <chrono>

#include "absl/time/clock.h"
#include "absl/time/time.h"

namespace adit::core {

inline absl::Time SteadyDeadline(std::chrono::steady_clock::time_point deadline) {
  if (deadline == std::chrono::steady_clock::time_point::max()) return absl::InfiniteFuture();
  return absl::Now() + absl::FromChrono(deadline - std::chrono::steady_clock::now());
}

}  // namespace adit::core
