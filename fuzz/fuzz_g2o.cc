// libFuzzer target: pose-graph files (core/g2o_io: g2o, TORO / HOG-Man, iSAM), see
// fuzz/fuzz_targets.h. The input is the bytes of a graph file (plain or gzip), read in every
// format (auto-detected, g2o, TORO, iSAM). Checks on every graph read: measurements and
// vertices finite, no self-loop, every information matrix symmetric positive definite; the g2o
// text of the graph (ToG2oString, what `adit graph` writes) reads back as g2o to exactly the
// same graph (the header's promise: 17 significant digits, an exact round trip).
// Thread-safety: reentrant.
#include <cmath>
#include <string>

#include "core/covariance.h"
#include "core/g2o_io.h"
#include "absl/strings/match.h"
#include "fuzz/fuzz_targets.h"

namespace adit::fuzz {
namespace {

bool FinitePose(const core::Pose2& p) {
  return std::isfinite(p.x()) && std::isfinite(p.y()) && std::isfinite(p.theta());
}

bool SamePose(const core::Pose2& a, const core::Pose2& b) {
  return a.x() == b.x() && a.y() == b.y() && a.theta() == b.theta();
}

void CheckGraph(const core::PoseGraphFile& graph) {
  for (const auto& [id, pose] : graph.vertices) ADIT_FUZZ_CHECK(FinitePose(pose), "vertex finite");
  for (const core::PoseGraphFile::Edge& e : graph.edges) {
    ADIT_FUZZ_CHECK(e.from != e.to, "self-loop accepted");
    ADIT_FUZZ_CHECK(FinitePose(e.measurement), "edge measurement finite");
    ADIT_FUZZ_CHECK(core::IsSymmetricPositiveDefinite(e.information),
                    "edge information not symmetric positive definite");
  }
  const std::string text = core::ToG2oString(graph);
  absl::StatusOr<core::PoseGraphFile> again =
      core::ReadPoseGraphBytes("written.g2o", text, core::PoseGraphFormat::kG2o);
  ADIT_FUZZ_CHECK(again.ok(), "the g2o text of a graph does not read back: " +
                                  std::string(again.status().message()));
  ADIT_FUZZ_CHECK(again->fixed == graph.fixed, "FIX ids changed in the round trip");
  ADIT_FUZZ_CHECK(again->vertices.size() == graph.vertices.size(), "vertex count changed");
  for (const auto& [id, pose] : graph.vertices) {
    const auto it = again->vertices.find(id);
    ADIT_FUZZ_CHECK(it != again->vertices.end() && SamePose(it->second, pose),
                    "a vertex changed in the round trip");
  }
  ADIT_FUZZ_CHECK(again->edges.size() == graph.edges.size(), "edge count changed");
  for (size_t i = 0; i < graph.edges.size(); ++i) {
    const core::PoseGraphFile::Edge &a = graph.edges[i], &b = again->edges[i];
    ADIT_FUZZ_CHECK(a.from == b.from && a.to == b.to && SamePose(a.measurement, b.measurement),
                    "an edge changed in the round trip");
    // Written as the upper triangle: the lower one comes back mirrored.
    for (int r = 0; r < 3; ++r) {
      for (int c = r; c < 3; ++c) {
        ADIT_FUZZ_CHECK(a.information(r, c) == b.information(r, c),
                        "an information entry changed in the round trip");
      }
    }
  }
}

}  // namespace

int FuzzG2o(const uint8_t* data, size_t size) {
  const std::string bytes(reinterpret_cast<const char*>(data), size);
  for (core::PoseGraphFormat format : {core::PoseGraphFormat::kAuto, core::PoseGraphFormat::kG2o,
                                       core::PoseGraphFormat::kToro, core::PoseGraphFormat::kIsam}) {
    absl::StatusOr<core::PoseGraphFile> graph = core::ReadPoseGraphBytes("fuzz.g2o", bytes, format);
    if (!graph.ok()) {
      const absl::StatusCode code = graph.status().code();
      ADIT_FUZZ_CHECK(code == absl::StatusCode::kInvalidArgument ||
                          code == absl::StatusCode::kDataLoss,
                      "unexpected error code: " + graph.status().ToString());
      ADIT_FUZZ_CHECK(absl::StartsWith(graph.status().message(), "fuzz.g2o:"),
                      "an error that does not name the file: " + graph.status().ToString());
      continue;
    }
    CheckGraph(*graph);
  }
  return 0;
}

}  // namespace adit::fuzz

#ifndef ADIT_FUZZ_REPLAY
extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  return adit::fuzz::FuzzG2o(data, size);
}
#endif
