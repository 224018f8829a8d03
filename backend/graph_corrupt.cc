#include "backend/graph_corrupt.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <optional>
#include <random>
#include <set>
#include <utility>

#include <Eigen/LU>

#include "absl/strings/str_cat.h"

namespace adit::backend {
namespace {

// Consecutive rejected draws after which the valid candidates left are enumerated.
constexpr int kMaxConsecutiveRejections = 2000;

// Distributions computed here from std::mt19937_64's bits (whose sequence the standard fixes),
// so that a seed gives the same graph with any standard library.
class Rng {
 public:
  explicit Rng(uint64_t seed) : engine_(seed) {}

  // Uniform in [0, n), n > 0, unbiased: draws below 2^64 mod n are rejected.
  uint64_t Below(uint64_t n) {
    const uint64_t threshold = (0 - n) % n;
    while (true) {
      const uint64_t x = engine_();
      if (x >= threshold) return x % n;
    }
  }

  // Uniform in [0, 1) on the 53-bit grid.
  double Uniform() { return static_cast<double>(engine_() >> 11) * 0x1.0p-53; }

  // N(0, sigma²) by Box–Muller, cosine branch, one deviate per call.
  double Normal(double sigma) {
    const double u1 = 1.0 - Uniform();  // (0, 1]
    const double u2 = Uniform();
    return sigma * std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * std::numbers::pi * u2);
  }

 private:
  std::mt19937_64 engine_;
};

bool IsSequential(const core::PoseGraphFile::Edge& e) {
  return e.to == e.from + 1 || e.from == e.to + 1;
}

// The loop closures' (or, with `loop_closures` false, the sequential edges') information matrix
// of median determinant: the lower median in (determinant, edge index) order. nullopt when there
// is no such edge.
std::optional<Eigen::Matrix3d> MedianInformation(const core::PoseGraphFile& file,
                                                 bool loop_closures) {
  std::vector<std::pair<double, size_t>> by_determinant;
  for (size_t i = 0; i < file.edges.size(); ++i) {
    if (IsSequential(file.edges[i]) == loop_closures) continue;
    by_determinant.emplace_back(file.edges[i].information.determinant(), i);
  }
  if (by_determinant.empty()) return std::nullopt;
  const auto median = by_determinant.begin() + (by_determinant.size() - 1) / 2;
  std::nth_element(by_determinant.begin(), median, by_determinant.end());
  return file.edges[median->second].information;
}

struct Anchor {
  size_t i = 0;  // indices into the sorted vertex ids, i < j
  size_t j = 0;
};

class Placer {
 public:
  Placer(const core::PoseGraphFile& in, const CorruptOptions& options, std::vector<int64_t> ids)
      : options_(options), ids_(std::move(ids)), rng_(options.seed) {
    for (const core::PoseGraphFile::Edge& e : in.edges) {
      connected_.insert(Key(e.from, e.to));
      // S(i) from the first edge between i and i+1.
      if (e.to == e.from + 1) steps_.try_emplace(e.from, e.measurement);
      if (e.from == e.to + 1) steps_.try_emplace(e.to, e.measurement.inverse());
    }
    for (const auto& [id, pose] : in.vertices) {
      auto next = in.vertices.find(id + 1);
      if (next != in.vertices.end()) steps_.try_emplace(id, pose.between(next->second));
    }
  }

  // Appends a group of `size` false edges (size 1 outside kGroup) to `result`.
  absl::Status PlaceGroup(int size, int group, CorruptResult* result) {
    std::optional<Anchor> anchor;
    if (!pool_.has_value()) {
      for (int tries = 0; tries < kMaxConsecutiveRejections && !anchor.has_value(); ++tries) {
        Anchor a = Draw(size);
        if (Valid(a, size)) anchor = a;
      }
    }
    if (!anchor.has_value()) {
      if (!pool_.has_value() || pool_size_ != size) {
        pool_ = Enumerate(size);
        pool_size_ = size;
      } else {
        std::erase_if(*pool_, [&](const Anchor& a) { return !Valid(a, size); });
      }
      if (pool_->empty()) return CannotPlace(result->false_edges.size());
      const size_t pick = rng_.Below(pool_->size());
      anchor = (*pool_)[pick];
      (*pool_)[pick] = pool_->back();
      pool_->pop_back();
    }
    core::Pose2 z(rng_.Normal(options_.sigma_xy_m), rng_.Normal(options_.sigma_xy_m),
                  rng_.Normal(options_.sigma_theta_rad));
    for (int k = 0; k < size; ++k) {
      const int64_t from = ids_[anchor->i + k];
      const int64_t to = ids_[anchor->j + k];
      if (k > 0) z = steps_.at(from - 1).inverse() * z * steps_.at(to - 1);
      connected_.insert(Key(from, to));
      result->false_edge_indices.push_back(result->graph.edges.size());
      result->graph.edges.push_back({from, to, z, result->information});
      result->false_edges.push_back({from, to, group});
    }
    return absl::OkStatus();
  }

 private:
  static std::pair<int64_t, int64_t> Key(int64_t a, int64_t b) {
    return {std::min(a, b), std::max(a, b)};
  }

  size_t n() const { return ids_.size(); }
  bool IsLocal() const {
    return options_.mode == OutlierMode::kLocal || options_.mode == OutlierMode::kLocalGroup;
  }

  // One draw; may be invalid (Valid() decides).
  Anchor Draw(int size) {
    const uint64_t range = n() - static_cast<size_t>(size) + 1;
    if (IsLocal()) {  // Vertigo's --local: d uniform in [0, window], 0 redrawn, 1 → 2
      const size_t i = rng_.Below(range);
      size_t d = rng_.Below(static_cast<uint64_t>(options_.local_window) + 1);
      if (d == 1) d = 2;
      return {i, i + d};  // d = 0: invalid, drawn again
    }
    // kRandom (size 1) and kGroup: both anchors where the whole group fits.
    size_t i = rng_.Below(range), j = rng_.Below(range);
    if (i > j) std::swap(i, j);
    return {i, j};
  }

  bool ValidPair(size_t i, size_t j) const {
    return ids_[j] > ids_[i] + 1 && !connected_.contains(Key(ids_[i], ids_[j]));
  }

  bool Valid(const Anchor& a, int size) const {
    if (a.i >= a.j || a.j + static_cast<size_t>(size) > n()) return false;
    for (int k = 0; k < size; ++k) {
      if (ids_[a.i + k] != ids_[a.i] + k || ids_[a.j + k] != ids_[a.j] + k) return false;
      if (!ValidPair(a.i + k, a.j + k)) return false;
      if (k + 1 < size &&
          (!steps_.contains(ids_[a.i] + k) || !steps_.contains(ids_[a.j] + k))) {
        return false;
      }
    }
    return true;
  }

  // Every valid anchor left, in index order.
  std::vector<Anchor> Enumerate(int size) const {
    std::vector<Anchor> all;
    for (size_t i = 0; i < n(); ++i) {
      size_t j_begin = i + 1, j_end = n();  // Valid() needs ids more than 1 apart
      if (IsLocal()) {  // as Draw(): 2 to local_window places after i
        j_begin = i + 2;
        j_end = std::min(n(), i + static_cast<size_t>(options_.local_window) + 1);
      }
      for (size_t j = j_begin; j < j_end; ++j) {
        if (Valid({i, j}, size)) all.push_back({i, j});
      }
    }
    return all;
  }

  absl::Status CannotPlace(size_t placed) const {
    std::string what;
    switch (options_.mode) {
      case OutlierMode::kRandom:
        what = "no unconnected pair of vertices more than 1 apart is left";
        break;
      case OutlierMode::kLocal:
        what = absl::StrCat("no unconnected pair of vertices 2 to ", options_.local_window,
                            " apart (--local-window) is left");
        break;
      case OutlierMode::kGroup:
      case OutlierMode::kLocalGroup:
        what = "no anchor is left for a group of unconnected pairs (from + k, to + k) with a step "
               "(edge or vertices) between consecutive vertices on both sides";
        break;
    }
    return absl::InvalidArgumentError(absl::StrCat("only ", placed, " of ", options_.outliers,
                                                   " false edges could be placed in a graph of ",
                                                   n(), " vertices: ", what));
  }

  const CorruptOptions& options_;
  const std::vector<int64_t> ids_;
  Rng rng_;
  std::set<std::pair<int64_t, int64_t>> connected_;  // (smaller id, larger id)
  std::map<int64_t, core::Pose2> steps_;             // S(i): pose of i+1 in the frame of i
  std::optional<std::vector<Anchor>> pool_;          // valid anchors, once drawing stalled
  int pool_size_ = 0;
};

}  // namespace

absl::StatusOr<OutlierMode> ParseOutlierMode(const std::string& name) {
  if (name == "random") return OutlierMode::kRandom;
  if (name == "local") return OutlierMode::kLocal;
  if (name == "group") return OutlierMode::kGroup;
  if (name == "local-group") return OutlierMode::kLocalGroup;
  return absl::InvalidArgumentError(absl::StrCat(
      "unknown outlier mode '", name, "' (expected random, local, group or local-group)"));
}

const char* ToString(OutlierMode mode) {
  switch (mode) {
    case OutlierMode::kRandom: return "random";
    case OutlierMode::kLocal: return "local";
    case OutlierMode::kGroup: return "group";
    case OutlierMode::kLocalGroup: return "local-group";
  }
  return "unknown";
}

absl::StatusOr<CorruptResult> CorruptGraph(const core::PoseGraphFile& in,
                                           const CorruptOptions& options) {
  if (options.outliers < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("number of outliers must be >= 0, got ", options.outliers));
  }
  if (options.group_size < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("group size must be >= 1, got ", options.group_size));
  }
  const bool grouped =
      options.mode == OutlierMode::kGroup || options.mode == OutlierMode::kLocalGroup;
  if ((options.mode == OutlierMode::kLocal || options.mode == OutlierMode::kLocalGroup) &&
      options.local_window < 2) {
    return absl::InvalidArgumentError(absl::StrCat(
        "local window must be >= 2 vertices (false edges skip at least one), got ",
        options.local_window));
  }
  if (!(options.sigma_xy_m >= 0) || !(options.sigma_theta_rad >= 0) ||
      !std::isfinite(options.sigma_xy_m) || !std::isfinite(options.sigma_theta_rad)) {
    return absl::InvalidArgumentError("measurement standard deviations must be finite and >= 0");
  }
  std::set<int64_t> id_set;
  for (const auto& [id, pose] : in.vertices) id_set.insert(id);
  for (const core::PoseGraphFile::Edge& e : in.edges) {
    id_set.insert(e.from);
    id_set.insert(e.to);
  }
  if (id_set.size() < 4) {
    return absl::InvalidArgumentError(absl::StrCat(
        "the graph has ", id_set.size(), " vertices; false loop closures need at least 4"));
  }
  const uint64_t pairs = id_set.size() * (id_set.size() - 1) / 2;
  if (static_cast<uint64_t>(options.outliers) > pairs) {
    return absl::InvalidArgumentError(absl::StrCat(options.outliers,
                                                   " false edges requested, but a graph of ",
                                                   id_set.size(), " vertices has only ", pairs,
                                                   " vertex pairs"));
  }
  if (grouped && static_cast<size_t>(options.group_size) + 2 > id_set.size()) {
    return absl::InvalidArgumentError(absl::StrCat("group size ", options.group_size,
                                                   " does not fit in a graph of ", id_set.size(),
                                                   " vertices (at most vertices - 2)"));
  }
  std::optional<Eigen::Matrix3d> information = MedianInformation(in, /*loop_closures=*/true);
  if (!information.has_value()) information = MedianInformation(in, /*loop_closures=*/false);
  if (!information.has_value()) {
    return absl::InvalidArgumentError(
        "the graph has no edges to take the false edges' information matrix from");
  }

  CorruptResult result;
  result.graph = in;
  result.vertices = static_cast<int>(id_set.size());
  result.information = *information;
  result.graph.edges.reserve(in.edges.size() + static_cast<size_t>(options.outliers));
  Placer placer(in, options, std::vector<int64_t>(id_set.begin(), id_set.end()));
  const int group_size = grouped ? options.group_size : 1;
  int group = 0;
  for (int placed = 0; placed < options.outliers; placed += group_size, ++group) {
    if (absl::Status s =
            placer.PlaceGroup(std::min(group_size, options.outliers - placed), group, &result);
        !s.ok()) {
      return s;
    }
  }
  return result;
}

}  // namespace adit::backend
