// libFuzzer target: submap validation from protobuf (proto/convert: proto_convert::FromProto, the
// check server/robot_service.cc's HandleUpload runs on every UploadSubmapsRequest), see
// fuzz/fuzz_targets.h. The first byte chooses how the rest becomes a request:
//   even: the rest is the request's wire bytes, parsed as the server parses a stream message;
//   odd:  a request built field by field from the rest (sizes, counts, numbers drawn from the
//         edge values of the limits: -0, 1e-3 ± 1 ulp, 10, 1000 ± 1 ulp, 1e6, 1e12, 1e300,
//         inf, NaN, denormals, ...), so the validation behind the structure is reached.
// Checks on a request the server would acknowledge: its grid holds width × height cells within
// the limit, every number is finite and within the coordinate bounds; what the store restores
// (the request serialised, parsed, FromProto with the restore's wide limits, then
// CheckCoordinateBounds with the server's limits: server/map_server.cc Replay) is accepted and
// equal to what was acknowledged; the submap converted back (ToProto, as the client library
// sends it) is accepted again and gives the same submap.
// Thread-safety: reentrant.
#include <cmath>
#include <cstring>
#include <limits>
#include <string>

#include "adit/v1/robot_service.pb.h"
#include "proto/convert.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "fuzz/fuzz_targets.h"

namespace adit::fuzz {
namespace {

// Consumes the input: bytes, then zeros when it runs out.
class Bytes {
 public:
  Bytes(const uint8_t* data, size_t size) : data_(data), size_(size) {}
  uint8_t Byte() { return at_ < size_ ? data_[at_++] : 0; }
  uint32_t U32() {
    uint32_t v = 0;
    for (int i = 0; i < 4; ++i) v = (v << 8) | Byte();
    return v;
  }
  uint64_t U64() { return (uint64_t{U32()} << 32) | U32(); }
  // A number: mostly edge values of the limits, sometimes any 64 bits.
  double Number() {
    static constexpr double kInf = std::numeric_limits<double>::infinity();
    static const double kEdges[] = {
        0.0, -0.0, 1.0, -1.0, 0.05, 0.001, std::nextafter(0.001, 0.0), 10.0,
        std::nextafter(10.0, 11.0), 1000.0, std::nextafter(1000.0, 2000.0), -1000.0,
        std::nextafter(-1000.0, -2000.0), 1e6, std::nextafter(1e6, 2e6), -1e6, 1e12, 1e300, -1e300,
        kInf, -kInf, std::numeric_limits<double>::quiet_NaN(),
        std::numeric_limits<double>::denorm_min(), std::numeric_limits<double>::max(),
        std::numeric_limits<double>::lowest(), 3.141592653589793, -3.141592653589793,
        std::nextafter(-3.141592653589793, -4.0), 2147483648.0, 0.5, 1e-12};
    const uint8_t selector = Byte();
    if (selector < 200) return kEdges[selector % (sizeof(kEdges) / sizeof(kEdges[0]))];
    const uint64_t bits = U64();
    double v;
    std::memcpy(&v, &bits, sizeof(v));
    return v;
  }
  void Pose(adit::v1::Pose2* p) {
    p->set_x_m(Number());
    p->set_y_m(Number());
    p->set_theta_rad(Number());
  }
  std::string String(size_t max) {
    const size_t n = Byte() % (max + 1);
    std::string s;
    for (size_t i = 0; i < n; ++i) s.push_back(char(Byte()));
    return s;
  }

 private:
  const uint8_t* data_;
  size_t size_;
  size_t at_ = 0;
};

void BuildRequest(Bytes& in, adit::v1::UploadSubmapsRequest* request) {
  adit::v1::Submap* s = request->mutable_submap();
  const uint8_t name = in.Byte();
  s->set_robot(name < 128 ? std::string("robot_") + char('a' + name % 26) : in.String(70));
  const uint8_t index = in.Byte();
  s->set_index(index < 200 ? int64_t(index % 4)
                           : int64_t(in.U64()));  // any int64 now and then
  s->set_first_scan_time_s(in.Number());
  s->set_last_scan_time_s(in.Byte() < 128 ? s->first_scan_time_s() + 1 : in.Number());
  const uint8_t grid = in.Byte();
  if (grid != 255) {
    adit::v1::GridGeometry* g = s->mutable_grid()->mutable_geometry();
    g->set_resolution_m(in.Byte() < 160 ? 0.05 : in.Number());
    g->set_origin_x_m(in.Number());
    g->set_origin_y_m(in.Number());
    const uint8_t sizes = in.Byte();
    if (sizes < 240) {
      g->set_width(1 + sizes % 16);
      g->set_height(1 + in.Byte() % 16);
    } else {
      g->set_width(int32_t(in.U32()));
      g->set_height(int32_t(in.U32()));
    }
    int64_t cells = int64_t(g->width()) * g->height();
    if (cells < 0 || cells > 4096) cells = in.Byte();
    const uint8_t skew = in.Byte();
    if (skew >= 250) cells += int64_t(skew) - 252;  // -2 .. +3 cells
    std::string bytes;
    for (int64_t i = 0; i < std::max<int64_t>(cells, 0); ++i) bytes.push_back(char(in.Byte()));
    s->mutable_grid()->set_cells(bytes);
  }
  const int points = in.Byte() % 9;
  for (int i = 0; i < 2 * points + (in.Byte() >= 250 ? 1 : 0); ++i) {
    s->add_points_xy(float(in.Number()));
  }
  const int poses = in.Byte() % 5;
  for (int i = 0; i < poses; ++i) {
    adit::v1::TimedPose2* p = s->add_scan_poses();
    p->set_time_s(in.Number());
    in.Pose(p->mutable_pose());
  }
  in.Pose(s->mutable_previous_from_this());
  const uint8_t covariance = in.Byte();
  if (covariance < 128) {
    const double d = covariance < 64 ? 0.01 : std::abs(in.Number());
    for (int i = 0; i < 9; ++i) s->mutable_covariance()->add_values(i % 4 == 0 ? d : 0.0);
  } else {
    const int n = covariance < 250 ? 9 : covariance % 12;
    for (int i = 0; i < n; ++i) s->mutable_covariance()->add_values(in.Number());
  }
  in.Pose(s->mutable_local_pose());
}

bool Finite(const core::Pose2& p) {
  return std::isfinite(p.x()) && std::isfinite(p.y()) && std::isfinite(p.theta());
}

bool Same(const core::Pose2& a, const core::Pose2& b) {
  return a.x() == b.x() && a.y() == b.y() && a.theta() == b.theta();
}

std::string Text(const core::Pose2& p) {
  return absl::StrCat("(", proto_convert::ExactNumber(p.x()), ", ", proto_convert::ExactNumber(p.y()),
                      ", ", proto_convert::ExactNumber(p.theta()), ")");
}

// "" when equal, else the first field that differs.
std::string Difference(const core::Submap& a, const core::Submap& b) {
  if (a.id.index != b.id.index) return "index";
  if (a.first_scan_time_s != b.first_scan_time_s || a.last_scan_time_s != b.last_scan_time_s) {
    return "scan times";
  }
  if (!(a.grid_geometry == b.grid_geometry)) return "grid geometry";
  if (!(a.grid_cells == b.grid_cells)) return "grid cells";
  if (a.points != b.points) return "points";
  if (a.scan_poses.size() != b.scan_poses.size()) return "scan pose count";
  for (size_t i = 0; i < a.scan_poses.size(); ++i) {
    if (a.scan_poses[i].time_s != b.scan_poses[i].time_s || !Same(a.scan_poses[i].pose, b.scan_poses[i].pose)) {
      return absl::StrCat("scan_poses[", i, "] ", Text(a.scan_poses[i].pose), " vs ",
                          Text(b.scan_poses[i].pose));
    }
  }
  if (!Same(a.previous_from_this, b.previous_from_this)) {
    return "previous_from_this " + Text(a.previous_from_this) + " vs " + Text(b.previous_from_this);
  }
  if (!Same(a.local_pose, b.local_pose)) return "local_pose " + Text(a.local_pose) + " vs " + Text(b.local_pose);
  if (a.covariance != b.covariance) return "covariance";
  return "";
}

void CheckAccepted(const adit::v1::Submap& in, const core::Submap& out,
                   const proto_convert::SubmapLimits& limits) {
  const core::GridGeometry& g = out.grid_geometry;
  ADIT_FUZZ_CHECK(g.width > 0 && g.height > 0 && int64_t(g.width) * g.height <= limits.max_grid_cells,
                  "accepted grid size out of the limit");
  ADIT_FUZZ_CHECK(int64_t(out.grid_cells.size()) == int64_t(g.width) * g.height,
                  "accepted grid cells != width x height");
  ADIT_FUZZ_CHECK(out.grid_cells.DecodeToString() == in.grid().cells(), "grid cells changed");
  ADIT_FUZZ_CHECK(g.resolution_m >= limits.min_resolution_m && g.resolution_m <= limits.max_resolution_m,
                  "accepted resolution out of range");
  const double e = limits.max_submap_extent_m;
  const double x0 = g.origin_m.x(), y0 = g.origin_m.y();
  ADIT_FUZZ_CHECK(std::abs(x0) <= e && std::abs(y0) <= e &&
                      std::abs(x0 + g.width * g.resolution_m) <= e &&
                      std::abs(y0 + g.height * g.resolution_m) <= e,
                  "accepted grid corner outside the submap extent");
  for (const core::Point2& p : out.points) {
    ADIT_FUZZ_CHECK(std::isfinite(p.x()) && std::isfinite(p.y()) && std::abs(p.x()) <= e &&
                        std::abs(p.y()) <= e,
                    "accepted point outside the submap extent");
  }
  ADIT_FUZZ_CHECK(!out.scan_poses.empty(), "accepted submap without scan poses");
  for (const core::TimedPose2& p : out.scan_poses) {
    ADIT_FUZZ_CHECK(std::isfinite(p.time_s) && Finite(p.pose) && std::abs(p.pose.x()) <= e &&
                        std::abs(p.pose.y()) <= e,
                    "accepted scan pose outside the submap extent");
  }
  ADIT_FUZZ_CHECK(std::isfinite(out.first_scan_time_s) && out.first_scan_time_s <= out.last_scan_time_s,
                  "accepted scan times");
  const double step = out.id.index == 0 ? limits.max_abs_position_m : limits.max_step_m;
  ADIT_FUZZ_CHECK(Finite(out.previous_from_this) && std::abs(out.previous_from_this.x()) <= step &&
                      std::abs(out.previous_from_this.y()) <= step,
                  "accepted previous_from_this outside its bound");
  ADIT_FUZZ_CHECK(Finite(out.local_pose) &&
                      std::abs(out.local_pose.x()) <= limits.max_abs_position_m &&
                      std::abs(out.local_pose.y()) <= limits.max_abs_position_m,
                  "accepted local_pose outside its bound");
  ADIT_FUZZ_CHECK(out.covariance.allFinite(), "accepted covariance not finite");
  ADIT_FUZZ_CHECK(proto_convert::CheckCoordinateBounds(in, limits).ok(),
                  "FromProto accepts what CheckCoordinateBounds refuses");
}

// What server/map_server.cc's Replay does with a stored submap.
void CheckRestores(const adit::v1::Submap& in, const core::Submap& acknowledged,
                   const proto_convert::SubmapLimits& limits) {
  const proto_convert::SubmapLimits wide = proto_convert::SubmapLimits::Unlimited();
  adit::v1::Submap stored;
  ADIT_FUZZ_CHECK(stored.ParseFromString(in.SerializeAsString()), "a stored submap does not parse");
  absl::StatusOr<core::Submap> restored = proto_convert::FromProto(stored, wide);
  ADIT_FUZZ_CHECK(restored.ok(), "an acknowledged submap does not restore: " +
                                     restored.status().ToString());
  ADIT_FUZZ_CHECK(proto_convert::CheckCoordinateBounds(stored, limits).ok(),
                  "an acknowledged submap is skipped on restore");
  const std::string difference = Difference(*restored, acknowledged);
  ADIT_FUZZ_CHECK(difference.empty(), "a restored submap differs from the acknowledged one: " + difference);
}

}  // namespace

int FuzzSubmap(const uint8_t* data, size_t size) {
  if (size == 0) return 0;
  adit::v1::UploadSubmapsRequest request;
  if (data[0] % 2 == 0) {
    if (!request.ParseFromArray(data + 1, int(size - 1))) return 0;  // the stream's error
  } else {
    Bytes in(data + 1, size - 1);
    BuildRequest(in, &request);
  }
  if (!request.has_submap()) return 0;  // "submap: missing"
  const proto_convert::SubmapLimits limits;  // the server's defaults
  absl::StatusOr<core::Submap> submap = proto_convert::FromProto(request.submap(), limits);
  if (!submap.ok()) {
    ADIT_FUZZ_CHECK(submap.status().code() == absl::StatusCode::kInvalidArgument,
                    "a refusal that is not INVALID_ARGUMENT: " + submap.status().ToString());
    ADIT_FUZZ_CHECK(absl::StartsWith(submap.status().message(), "submap."),
                    "a refusal that does not name the field: " + submap.status().ToString());
    return 0;
  }
  CheckAccepted(request.submap(), *submap, limits);
  CheckRestores(request.submap(), *submap, limits);
  adit::v1::Submap again;
  proto_convert::ToProto(*submap, request.submap().robot(), &again);
  absl::StatusOr<core::Submap> resent = proto_convert::FromProto(again, limits);
  ADIT_FUZZ_CHECK(resent.ok(), "an accepted submap sent back is refused: " + resent.status().ToString());
  const std::string difference = Difference(*resent, *submap);
  ADIT_FUZZ_CHECK(difference.empty(), "an accepted submap sent back changes: " + difference);
  return 0;
}

}  // namespace adit::fuzz

#ifndef ADIT_FUZZ_REPLAY
extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  return adit::fuzz::FuzzSubmap(data, size);
}
#endif
