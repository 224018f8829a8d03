// SubmapSink: where one robot's finished submaps go (the seam between the robot-side front-end
// and the map, Cartographer's MapBuilderInterface lesson: callers cannot tell local from
// remote). Implementations: client::UploaderSink (gRPC to a map server, acknowledged and
// resent by client::SubmapUploader) and backend::MapBuilderSink (a backend::MapBuilder in this
// process, synchronously). frontend::RunLocalSlam drives a scan sequence into one.
//
// Protocol: Add() the robot's submaps in index order (0, 1, 2, ... or, for a robot resuming,
// from where the map's copy ends), then Flush(). Add may block to apply back-pressure; an
// error from Add means that submap is not going into the map (later ones would be out of
// order, so a caller stops there). Flush() returns once every added submap is in the map
// (acknowledged as durable by the server, or processed by the builder): OK only if all of them
// are; otherwise the first error (e.g. the server's refusal of one submap, naming it).
// It lives in core (header only) so that the front-end, the back-end and the client can share
// it without depending on each other; it pulls in no gRPC.
//
// Thread-safety: a sink serves one robot and is called by one thread at a time. Different
// sinks may be used from different threads at once (e.g. one robot thread each, several
// UploaderSinks into one server); what that needs of the map behind them is stated by each
// implementation.
#pragma once

#include <memory>
#include <string>

#include "absl/status/status.h"

namespace adit::core {

struct Submap;

class SubmapSink {
 public:
  virtual ~SubmapSink() = default;

  // Hands over the robot's next finished submap.
  virtual absl::Status Add(std::shared_ptr<const Submap> submap) = 0;
  // Blocks until every added submap is in the map (see the protocol above).
  virtual absl::Status Flush() = 0;
  // The robot's name (as the map knows it), for messages.
  virtual const std::string& robot() const = 0;
};

}  // namespace adit::core
