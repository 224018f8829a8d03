// UploaderSink: the gRPC core::SubmapSink. Add() queues the submap on a client::SubmapUploader
// (Send: it returns at once, the uploader streams, waits for acknowledgements and resends in
// the background; see client/submap_uploader.h for the protocol and its errors), Flush() waits
// until every queued submap is acknowledged as durable (SubmapUploader::Flush), at most
// flush_timeout_s. The robot is named by the uploader's registration.
// Thread-safety: as core::SubmapSink (one thread calls Add / Flush). Several UploaderSinks,
// one per robot thread, may stream into one server at once (the server serialises them into
// its single graph worker). uploader() is thread-safe (SubmapUploader is).
#pragma once

#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "core/submap_sink.h"

namespace adit::client {

class MapClient;
class SubmapUploader;
struct UploaderOptions;

class UploaderSink final : public core::SubmapSink {
 public:
  // Registers `robot` and opens its upload stream (MapClient::OpenUploader).
  static absl::StatusOr<std::unique_ptr<UploaderSink>> Open(const MapClient& client,
                                                            const std::string& robot,
                                                            const UploaderOptions& options,
                                                            double flush_timeout_s);
  UploaderSink(std::unique_ptr<SubmapUploader> uploader, double flush_timeout_s);
  ~UploaderSink() override;  // closes the uploader (unacknowledged submaps are dropped)

  absl::Status Add(std::shared_ptr<const core::Submap> submap) override;
  absl::Status Flush() override;
  const std::string& robot() const override;

  // The uploader (client/submap_uploader.h): its stats, Pending(), Refusals(), Close().
  SubmapUploader& uploader() { return *uploader_; }

 private:
  std::unique_ptr<SubmapUploader> uploader_;
  double flush_timeout_s_;
};

}  // namespace adit::client
