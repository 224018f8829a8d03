// /api/watch's body under the read budget (server/memory_budget.h): the next update of a
// WatchSession as JSON (server/proto_json.h). Before the update is built the call holds a lease
// of its estimate: WatchSession::EstimateUpdateBytes × kWatchBytesPerWireByte (the update's
// messages, its JSON and the HTTP library's copy of the body); over the budget it waits, then
// RESOURCE_EXHAUSTED naming the budget (the web server answers 503).
// Thread-safety: as WatchSession (one caller); the budget is thread-safe.
#pragma once

#include <cstdint>
#include <string>

#include "absl/status/statusor.h"
#include "server/live_map.h"
#include "server/memory_budget.h"

namespace adit::server {

// Bytes held per serialised byte of the update: its messages (~3: every pose is two heap
// messages), its JSON (reserved at 3: numbers in text ~2.4, bytes in base64 1.33) and the HTTP
// library's copy of the JSON (3), rounded up.
inline constexpr int64_t kWatchBytesPerWireByte = 10;

struct WatchBody {
  std::string json;
  MemoryBudget::Lease lease;  // hold until the body has been handed over
};

absl::StatusOr<WatchBody> BuildWatchBody(WatchSession& session, const MapView& view,
                                         MemoryBudget& budget);

}  // namespace adit::server
