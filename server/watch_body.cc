#include "server/watch_body.h"

#include <optional>
#include <utility>

#include "absl/strings/str_cat.h"
#include "server/proto_json.h"

namespace adit::server {

absl::StatusOr<WatchBody> BuildWatchBody(WatchSession& session, const MapView& view,
                                         MemoryBudget& budget) {
  const int64_t wire = session.EstimateUpdateBytes(view);
  absl::StatusOr<MemoryBudget::Lease> lease = budget.Acquire(
      wire * kWatchBytesPerWireByte,
      absl::StrCat("/api/watch's update of about ", MebibytesText(wire), " (serialised)"));
  if (!lease.ok()) return lease.status();
  WatchBody body{std::string(), *std::move(lease)};
  std::optional<adit::v1::WatchMapUpdate> update = session.Next(view);
  if (!update) update.emplace();  // the first call always answers; later ones may not
  body.json.reserve(size_t(update->ByteSizeLong()) * 3);
  AppendProtoJson(*update, &body.json);
  return body;
}

}  // namespace adit::server
