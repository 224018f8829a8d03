#include "client/uploader_sink.h"

#include <utility>

#include "client/map_client.h"
#include "client/submap_uploader.h"

namespace adit::client {

absl::StatusOr<std::unique_ptr<UploaderSink>> UploaderSink::Open(const MapClient& client,
                                                                  const std::string& robot,
                                                                  const UploaderOptions& options,
                                                                  double flush_timeout_s) {
  auto uploader = client.OpenUploader(robot, options);
  if (!uploader.ok()) return uploader.status();
  return std::make_unique<UploaderSink>(std::move(*uploader), flush_timeout_s);
}

UploaderSink::UploaderSink(std::unique_ptr<SubmapUploader> uploader, double flush_timeout_s)
    : uploader_(std::move(uploader)), flush_timeout_s_(flush_timeout_s) {}

UploaderSink::~UploaderSink() = default;

const std::string& UploaderSink::robot() const { return uploader_->registration().robot; }

absl::Status UploaderSink::Add(std::shared_ptr<const core::Submap> submap) {
  return uploader_->Send(*submap);
}

absl::Status UploaderSink::Flush() { return uploader_->Flush(flush_timeout_s_); }

}  // namespace adit::client
