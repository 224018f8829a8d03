#include "core/g2o_io.h"

#include <charconv>
#include <cmath>
#include <cstdio>
#include <string_view>

#include "absl/strings/str_cat.h"
#include "core/covariance.h"
#include "core/line_reader.h"
#include "core/text_fields.h"

namespace adit::core {
namespace {

// Splits `line` at spaces / tabs into at most `max` tokens; returns the token count
// (max + 1 when there are more).
int Tokenize(std::string_view line, std::string_view* tokens, int max) {
  int n = 0;
  size_t i = 0;
  const size_t size = line.size();
  while (i < size) {
    while (i < size && (line[i] == ' ' || line[i] == '\t' || line[i] == '\r')) ++i;
    if (i >= size) break;
    size_t j = i;
    while (j < size && line[j] != ' ' && line[j] != '\t' && line[j] != '\r') ++j;
    if (n == max) return max + 1;
    tokens[n++] = line.substr(i, j - i);
    i = j;
  }
  return n;
}

bool ParseInt(std::string_view s, int64_t* out) {
  const auto [ptr, ec] = std::from_chars(s.data(), s.data() + s.size(), *out);
  return ec == std::errc() && ptr == s.data() + s.size();
}

// An EDGE2 line whose information layout is decided once the whole file has been seen.
struct PendingEdge {
  size_t edge_index;
  int64_t line;
  double v[6];
};

Eigen::Matrix3d UpperTriangleRowMajor(const double* v) {
  Eigen::Matrix3d m;
  m << v[0], v[1], v[2],  //
      v[1], v[3], v[4],   //
      v[2], v[4], v[5];
  return m;
}

Eigen::Matrix3d ToroInformation(const double* v) {
  // Ixx Ixy Iyy Itt Ixt Iyt
  Eigen::Matrix3d m;
  m << v[0], v[1], v[4],  //
      v[1], v[2], v[5],   //
      v[4], v[5], v[3];
  return m;
}

// Ω = RᵀR for iSAM's upper-triangular square root; false when R is singular.
bool IsamInformation(const double* v, Eigen::Matrix3d* info) {
  Eigen::Matrix3d r;
  r << v[0], v[1], v[2],  //
      0, v[3], v[4],      //
      0, 0, v[5];
  if (!(std::abs(v[0]) > 0 && std::abs(v[3]) > 0 && std::abs(v[5]) > 0)) return false;
  *info = r.transpose() * r;
  return true;
}

// An information entry (g2o, TORO) or an entry of its square root (iSAM), and every entry of the
// information iSAM's RᵀR gives. With |x|, |y| <= 1e6 m and |θ| <= 1e6 rad (kPositionRange,
// kHeadingRange) the squares and products χ² is made of stay finite: e² Ω <= (1e6)² 1e12 per term.
constexpr FieldRange kInformationRange{-1e12, 1e12, ""};

// tok[first, first + count) into v: a pose x y θ, then information entries; each finite and
// within its range, else InvalidArgument naming the field ("bad number 'x' in field 3", "field 3
// (x) '1e308' is outside [-1000000, 1000000] m").
absl::Status ParseNumbers(const std::string_view* tok, int first, int count, double* v) {
  static constexpr const char* kPoseNames[] = {"x", "y", "theta"};
  for (int k = 0; k < count; ++k) {
    const std::string_view text = tok[first + k];
    if (!ParseFiniteDouble(text, &v[k])) {
      return absl::InvalidArgumentError(
          absl::StrCat("bad number '", std::string(text), "' in field ", first + k));
    }
    const FieldRange& range = k < 2 ? kPositionRange : k == 2 ? kHeadingRange : kInformationRange;
    if (!InFieldRange(v[k], range)) {
      const std::string name = k < 3 ? kPoseNames[k] : absl::StrCat("information ", k - 2);
      return CheckFieldRange(v[k], text, absl::StrCat("field ", first + k, " (", name, ")"), range);
    }
  }
  return absl::OkStatus();
}

// An information matrix computed from the file's entries (iSAM's RᵀR): every entry within
// kInformationRange, else InvalidArgument naming it.
absl::Status CheckInformation(const Eigen::Matrix3d& info, std::string_view what) {
  for (int r = 0; r < 3; ++r) {
    for (int c = r; c < 3; ++c) {
      const absl::Status s = CheckFieldRange(
          info(r, c), absl::StrCat(std::string(what), " information entry (", r, ", ", c, ")"),
          kInformationRange);
      if (!s.ok()) return s;
    }
  }
  return absl::OkStatus();
}

std::string FormatDouble(double v) {
  char buf[32];
  const int n = std::snprintf(buf, sizeof(buf), "%.17g", v);
  return std::string(buf, n);
}

}  // namespace

namespace {

absl::StatusOr<PoseGraphFile> ReadPoseGraph(LineReader& reader, PoseGraphFormat format) {
  const std::string& path = reader.path();

  PoseGraphFile graph;
  std::vector<PendingEdge> pending;  // EDGE2 / ODOMETRY, information layout not yet known
  bool saw_g2o = false, saw_toro = false, saw_vertex2 = false, saw_odometry = false;

  constexpr int kMaxTokens = 16;
  std::string_view tok[kMaxTokens + 1];
  std::string_view line;
  while (reader.Next(&line)) {
    const int n = Tokenize(line, tok, kMaxTokens);
    if (n == 0 || tok[0].front() == '#') continue;
    const std::string_view tag = tok[0];
    auto error = [&](const std::string& reason) {
      return reader.Error(absl::StrCat(std::string(tag), ": ", reason));
    };
    auto expect = [&](int count) -> absl::Status {
      if (n != count) {
        return error(absl::StrCat("expected ", count - 1, " fields, got ",
                                  n > kMaxTokens ? std::string("more") : std::to_string(n - 1)));
      }
      return absl::OkStatus();
    };
    const bool is_g2o_tag = tag == "VERTEX_SE2" || tag == "EDGE_SE2" || tag == "FIX";
    const bool is_toro_tag = tag == "VERTEX2" || tag == "EDGE2" || tag == "ODOMETRY";
    saw_g2o = saw_g2o || is_g2o_tag;
    saw_toro = saw_toro || is_toro_tag;
    if (saw_g2o && saw_toro) {
      return error("g2o tags (VERTEX_SE2, EDGE_SE2, FIX) and TORO/iSAM tags (VERTEX2, EDGE2, "
                   "ODOMETRY) may not be mixed in one file");
    }
    if (format == PoseGraphFormat::kG2o && is_toro_tag) {
      return error("not a g2o tag (file read as g2o)");
    }
    if ((format == PoseGraphFormat::kToro || format == PoseGraphFormat::kIsam) && is_g2o_tag) {
      return error("g2o tag in a file read as TORO/iSAM");
    }

    if (tag == "VERTEX_SE2" || tag == "VERTEX2") {
      if (absl::Status s = expect(5); !s.ok()) return s;
      int64_t id;
      double v[3];
      if (!ParseInt(tok[1], &id)) return error(absl::StrCat("bad vertex id '", std::string(tok[1]), "'"));
      if (absl::Status s = ParseNumbers(tok, 2, 3, v); !s.ok()) {
        return error(std::string(s.message()));
      }
      if (!graph.vertices.emplace(id, Pose2(v[0], v[1], v[2])).second) {
        return error(absl::StrCat("duplicate vertex ", id));
      }
      if (tag == "VERTEX2") saw_vertex2 = true;
    } else if (tag == "EDGE_SE2" || tag == "EDGE2" || tag == "ODOMETRY") {
      if (absl::Status s = expect(12); !s.ok()) return s;
      int64_t from, to;
      if (!ParseInt(tok[1], &from)) return error(absl::StrCat("bad vertex id '", std::string(tok[1]), "'"));
      if (!ParseInt(tok[2], &to)) return error(absl::StrCat("bad vertex id '", std::string(tok[2]), "'"));
      if (from == to) return error(absl::StrCat("self-loop on vertex ", from));
      double v[9];
      if (absl::Status s = ParseNumbers(tok, 3, 9, v); !s.ok()) {
        return error(std::string(s.message()));
      }
      PoseGraphFile::Edge edge;
      edge.from = from;
      edge.to = to;
      edge.measurement = Pose2(v[0], v[1], v[2]);
      if (tag == "EDGE_SE2") {
        edge.information = UpperTriangleRowMajor(v + 3);
        if (!IsSymmetricPositiveDefinite(edge.information)) {
          return error("information matrix is not symmetric positive definite");
        }
      } else {
        if (tag == "ODOMETRY") saw_odometry = true;
        PendingEdge p{graph.edges.size(), reader.line_number(), {}};
        std::copy(v + 3, v + 9, p.v);
        pending.push_back(p);
      }
      graph.edges.push_back(edge);
    } else if (tag == "FIX") {
      if (n < 2) return error("expected at least one vertex id");
      for (int k = 1; k < n && k < kMaxTokens; ++k) {
        int64_t id;
        if (!ParseInt(tok[k], &id)) return error(absl::StrCat("bad vertex id '", std::string(tok[k]), "'"));
        graph.fixed.insert(id);
      }
      if (n > kMaxTokens) return error("too many ids on one FIX line");
    } else if (tag.starts_with("VERTEX_SE3") || tag.starts_with("EDGE_SE3") ||
               tag == "VERTEX3" || tag == "EDGE3") {
      return error("3-D pose graphs are not supported (2-D only)");
    } else {
      return error("unknown tag");
    }
  }
  if (!reader.status().ok()) return reader.status();

  if (!pending.empty()) {
    PoseGraphFormat layout = format;
    if (layout == PoseGraphFormat::kAuto) {
      if (saw_odometry) {
        layout = PoseGraphFormat::kIsam;
      } else if (saw_vertex2) {
        layout = PoseGraphFormat::kToro;
      } else {
        bool all_toro_spd = true;
        for (const PendingEdge& p : pending) {
          if (!IsSymmetricPositiveDefinite(ToroInformation(p.v))) {
            all_toro_spd = false;
            break;
          }
        }
        layout = all_toro_spd ? PoseGraphFormat::kToro : PoseGraphFormat::kIsam;
      }
    }
    for (const PendingEdge& p : pending) {
      Eigen::Matrix3d info;
      bool ok;
      if (layout == PoseGraphFormat::kIsam) {
        ok = IsamInformation(p.v, &info) && IsSymmetricPositiveDefinite(info);
      } else {
        info = ToroInformation(p.v);
        ok = IsSymmetricPositiveDefinite(info);
      }
      const char* what = layout == PoseGraphFormat::kIsam ? "iSAM" : "TORO";
      if (!ok) {
        return absl::InvalidArgumentError(
            absl::StrCat(path, ":", p.line, ": ", what,
                         " information matrix is not symmetric positive definite"));
      }
      if (absl::Status s = CheckInformation(info, what); !s.ok()) {
        return absl::InvalidArgumentError(absl::StrCat(path, ":", p.line, ": ", s.message()));
      }
      graph.edges[p.edge_index].information = info;
    }
  }
  return graph;
}

}  // namespace

absl::StatusOr<PoseGraphFile> ReadPoseGraphFile(const std::string& path, PoseGraphFormat format) {
  absl::StatusOr<std::unique_ptr<LineReader>> opened = LineReader::Open(path);
  if (!opened.ok()) return opened.status();
  return ReadPoseGraph(**opened, format);
}

absl::StatusOr<PoseGraphFile> ReadPoseGraphBytes(std::string name, std::string bytes,
                                                 PoseGraphFormat format) {
  std::unique_ptr<LineReader> reader = LineReader::FromBytes(std::move(name), std::move(bytes));
  return ReadPoseGraph(*reader, format);
}

std::string ToG2oString(const PoseGraphFile& graph) {
  std::string out;
  out.reserve(64 * graph.vertices.size() + 160 * graph.edges.size() + 16);
  for (const auto& [id, pose] : graph.vertices) {
    absl::StrAppend(&out, "VERTEX_SE2 ", id, " ", FormatDouble(pose.x()), " ", FormatDouble(pose.y()),
                    " ", FormatDouble(pose.theta()), "\n");
  }
  for (int64_t id : graph.fixed) absl::StrAppend(&out, "FIX ", id, "\n");
  for (const PoseGraphFile::Edge& e : graph.edges) {
    const Eigen::Matrix3d& I = e.information;
    absl::StrAppend(&out, "EDGE_SE2 ", e.from, " ", e.to, " ", FormatDouble(e.measurement.x()), " ",
                    FormatDouble(e.measurement.y()), " ", FormatDouble(e.measurement.theta()));
    const double upper[6] = {I(0, 0), I(0, 1), I(0, 2), I(1, 1), I(1, 2), I(2, 2)};
    for (double v : upper) absl::StrAppend(&out, " ", FormatDouble(v));
    out += '\n';
  }
  return out;
}

absl::Status WriteG2oFile(const std::string& path, const PoseGraphFile& graph) {
  return WriteFileAtomically(path, ToG2oString(graph));
}

}  // namespace adit::core
