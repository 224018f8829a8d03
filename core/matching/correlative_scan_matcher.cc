#include "core/matching/correlative_scan_matcher.h"

#include <algorithm>
#include <cmath>
#include <functional>

namespace adit::core {

namespace {

uint8_t Quantise(uint16_t value) {
  const float p = CellValueToProbability(value);
  return uint8_t(std::lround((p - kMinProbability) / (kMaxProbability - kMinProbability) * 255.f));
}

}  // namespace

FastCorrelativeScanMatcher::FastCorrelativeScanMatcher(int branch_and_bound_depth)
    : depth_(std::max(1, branch_and_bound_depth)) {}

FastCorrelativeScanMatcher::FastCorrelativeScanMatcher(const ProbabilityGrid& grid,
                                                       int branch_and_bound_depth)
    : FastCorrelativeScanMatcher(branch_and_bound_depth) {
  Rebuild(grid);
}

void FastCorrelativeScanMatcher::Rebuild(const ProbabilityGrid& grid) {
  geometry_ = grid.geometry();
  levels_.resize(size_t(depth_));
  const int w = grid.width(), h = grid.height();
  // Level 0: the quantised grid.
  static const std::vector<uint8_t> table = [] {
    std::vector<uint8_t> t(size_t(kMaxCellValue) + 1);
    for (int v = 0; v <= kMaxCellValue; ++v) t[size_t(v)] = Quantise(uint16_t(v));
    return t;
  }();
  Level& l0 = levels_[0];
  l0.offset = 0;
  l0.width = w;
  l0.height = h;
  l0.cells.resize(size_t(w) * size_t(h));
  const std::vector<uint16_t>& src = grid.cells();
  for (size_t i = 0; i < l0.cells.size(); ++i) l0.cells[i] = table[src[i] & kMaxCellValue];
  // Level k from level k-1: max over the 2x2 blocks of sub-blocks s = 2^(k-1) apart, as a
  // row pass then a column pass. Level k's cell (x, y) is fine cell (x - offset_k, y - offset_k).
  std::vector<uint8_t>& tmp = row_max_;
  for (int k = 1; k < depth_; ++k) {
    const Level& prev = levels_[size_t(k - 1)];
    Level& cur = levels_[size_t(k)];
    const int s = 1 << (k - 1);
    cur.offset = (1 << k) - 1;
    cur.width = w + cur.offset;
    cur.height = h + cur.offset;
    // Row pass: tmp has cur's width and prev's height (rows of prev).
    // tmp(x, yp) = max(prev(xp, yp), prev(xp + s, yp)) with xp = x - cur.offset + prev.offset.
    tmp.assign(size_t(cur.width) * size_t(prev.height), 0);
    const int shift = cur.offset - prev.offset;  // = s
    for (int yp = 0; yp < prev.height; ++yp) {
      const uint8_t* in = prev.cells.data() + size_t(yp) * size_t(prev.width);
      uint8_t* out = tmp.data() + size_t(yp) * size_t(cur.width);
      for (int x = 0; x < cur.width; ++x) {
        const int xp = x - shift;
        const uint8_t a = (xp >= 0 && xp < prev.width) ? in[xp] : 0;
        const int xq = xp + s;
        const uint8_t b = (xq >= 0 && xq < prev.width) ? in[xq] : 0;
        out[x] = std::max(a, b);
      }
    }
    // Column pass.
    cur.cells.assign(size_t(cur.width) * size_t(cur.height), 0);
    for (int y = 0; y < cur.height; ++y) {
      const int yp = y - shift, yq = yp + s;
      uint8_t* out = cur.cells.data() + size_t(y) * size_t(cur.width);
      const bool has_a = yp >= 0 && yp < prev.height, has_b = yq >= 0 && yq < prev.height;
      if (has_a && has_b) {
        const uint8_t* a = tmp.data() + size_t(yp) * size_t(cur.width);
        const uint8_t* b = tmp.data() + size_t(yq) * size_t(cur.width);
        for (int x = 0; x < cur.width; ++x) out[x] = std::max(a[x], b[x]);
      } else if (has_a || has_b) {
        const uint8_t* a = tmp.data() + size_t(has_a ? yp : yq) * size_t(cur.width);
        std::copy_n(a, cur.width, out);
      }
    }
  }
}

FastCorrelativeScanMatcher::SearchParams FastCorrelativeScanMatcher::MakeSearchParams(
    const PointCloud2& points, const CorrelativeSearchWindow& window) const {
  SearchParams sp;
  double max_range = 0;
  for (const Point2& p : points) max_range = std::max(max_range, double(p.norm()));
  const double res = geometry_.resolution_m;
  double step = window.angular_step_rad;
  if (!(step > 0)) {
    step = max_range > res ? std::acos(1.0 - res * res / (2.0 * max_range * max_range)) : 0.1;
  }
  const int half = window.angular_window_rad > 0
                       ? int(std::ceil(window.angular_window_rad / step))
                       : 0;
  sp.num_angles = 2 * half + 1;
  sp.angle_step = step;
  sp.linear_cells = std::max(0, int(std::ceil(window.linear_window_m / res - 1e-9)));
  const double per_prob = 255.0 / (kMaxProbability - kMinProbability) * double(points.size());
  sp.penalty_t = window.translation_penalty_per_m2 * res * res * per_prob;
  sp.penalty_r = window.rotation_penalty_per_rad2 * step * step * per_prob;
  sp.max_evaluated = std::max<int64_t>(0, window.max_evaluated);
  return sp;
}

void FastCorrelativeScanMatcher::DiscretiseScans(const Pose2& initial, const PointCloud2& points,
                                                 const SearchParams& sp, Scratch* scratch) const {
  scratch->points_per_angle = points.size();
  scratch->discrete.resize(size_t(sp.num_angles) * points.size());
  const double inv_res = 1.0 / geometry_.resolution_m;
  const double ox = (initial.x() - geometry_.origin_m.x()) * inv_res;
  const double oy = (initial.y() - geometry_.origin_m.y()) * inv_res;
  const int half = sp.num_angles / 2;
  for (int a = 0; a < sp.num_angles; ++a) {
    const double theta = initial.theta() + double(a - half) * sp.angle_step;
    const double c = std::cos(theta) * inv_res, s = std::sin(theta) * inv_res;
    Eigen::Array2i* out = scratch->discrete.data() + size_t(a) * points.size();
    for (size_t i = 0; i < points.size(); ++i) {
      const double px = points[i].x(), py = points[i].y();
      out[i] = Eigen::Array2i(int(std::floor(ox + c * px - s * py)),
                              int(std::floor(oy + s * px + c * py)));
    }
  }
}

int64_t FastCorrelativeScanMatcher::ScoreAt(int level, int angle_index, int x, int y,
                                            const Scratch& scratch) const {
  const Level& l = levels_[size_t(level)];
  const size_t points_per_angle = scratch.points_per_angle;
  const Eigen::Array2i* pts = scratch.discrete.data() + size_t(angle_index) * points_per_angle;
  int64_t sum = 0;
  const int dx = x + l.offset, dy = y + l.offset;
  const uint8_t* cells = l.cells.data();
  for (size_t i = 0; i < points_per_angle; ++i) {
    const int cx = pts[i].x() + dx, cy = pts[i].y() + dy;
    if (unsigned(cx) < unsigned(l.width) && unsigned(cy) < unsigned(l.height)) {
      sum += cells[size_t(cy) * size_t(l.width) + size_t(cx)];
    }
  }
  return sum;
}

double FastCorrelativeScanMatcher::Penalty(int level, const Candidate& c,
                                           const SearchParams& sp) const {
  if (sp.penalty_t == 0 && sp.penalty_r == 0) return 0;
  // Closest offset to 0 within the candidate's block [x, x + 2^level - 1].
  const int size = (1 << level) - 1;
  auto closest = [size](int lo) {
    const int hi = lo + size;
    return (lo <= 0 && hi >= 0) ? 0 : std::min(std::abs(lo), std::abs(hi));
  };
  const double dx = closest(c.x), dy = closest(c.y);
  const double da = double(c.angle_index - sp.num_angles / 2);
  return sp.penalty_t * (dx * dx + dy * dy) + sp.penalty_r * da * da;
}

void FastCorrelativeScanMatcher::ScoreCandidates(int level, const SearchParams& sp,
                                                 const Scratch& scratch,
                                                 std::vector<Candidate>* candidates) const {
  for (Candidate& c : *candidates) {
    c.score = double(ScoreAt(level, c.angle_index, c.x, c.y, scratch)) - Penalty(level, c, sp);
  }
  std::sort(candidates->begin(), candidates->end(),
            [](const Candidate& a, const Candidate& b) { return a.score > b.score; });
}

FastCorrelativeScanMatcher::Candidate FastCorrelativeScanMatcher::BranchAndBound(
    int level, std::vector<Candidate>* candidates, double min_score, const SearchParams& sp,
    int64_t* evaluated, Scratch* scratch) const {
  if (level == 0) return candidates->front();
  Candidate best;
  best.score = min_score;
  const int half = 1 << (level - 1);
  std::vector<Candidate>& children = scratch->candidate_pool[size_t(level - 1)];
  for (size_t i = 0; i < candidates->size(); ++i) {
    const Candidate parent = (*candidates)[i];
    if (parent.score <= best.score) break;
    if (sp.max_evaluated > 0 && *evaluated >= sp.max_evaluated) {
      scratch->budget_exhausted = true;
      break;
    }
    children.clear();
    for (int dx : {0, half}) {
      if (parent.x + dx > sp.linear_cells) break;
      for (int dy : {0, half}) {
        if (parent.y + dy > sp.linear_cells) break;
        children.push_back(Candidate{parent.angle_index, parent.x + dx, parent.y + dy, 0});
      }
    }
    ScoreCandidates(level - 1, sp, *scratch, &children);
    *evaluated += int64_t(children.size());
    const Candidate c = BranchAndBound(level - 1, &children, best.score, sp, evaluated, scratch);
    if (c.score > best.score) best = c;
  }
  return best;
}

bool FastCorrelativeScanMatcher::Finish(const Pose2& initial, const SearchParams& sp,
                                        const Candidate& best, double min_score_q, size_t n,
                                        const Scratch& scratch, CorrelativeMatch* result) const {
  if (best.score <= min_score_q) return false;
  const double res = geometry_.resolution_m;
  const int half = sp.num_angles / 2;
  result->pose = Pose2(initial.x() + best.x * res, initial.y() + best.y * res,
                       initial.theta() + double(best.angle_index - half) * sp.angle_step);
  result->score =
      QuantisedToProbability(double(ScoreAt(0, best.angle_index, best.x, best.y, scratch)) /
                             double(n));
  return true;
}

namespace {
double MinScoreQuantised(double min_score, size_t n) {
  const double q = (min_score - kMinProbability) / (kMaxProbability - kMinProbability) * 255.0;
  return std::max(-1.0, q) * double(n);
}
}  // namespace

bool FastCorrelativeScanMatcher::Match(const Pose2& initial, const PointCloud2& points,
                                       const CorrelativeSearchWindow& window, double min_score,
                                       CorrelativeMatch* result, Scratch* scratch) const {
  if (!built() || points.empty()) return false;
  const SearchParams sp = MakeSearchParams(points, window);
  DiscretiseScans(initial, points, sp, scratch);
  if (scratch->candidate_pool.size() < size_t(depth_) + 1) {
    scratch->candidate_pool.resize(size_t(depth_) + 1);
  }
  const int top = depth_ - 1;
  const int step = 1 << top;
  std::vector<Candidate>& candidates = scratch->candidate_pool[size_t(depth_)];
  candidates.clear();
  for (int a = 0; a < sp.num_angles; ++a) {
    for (int x = -sp.linear_cells; x <= sp.linear_cells; x += step) {
      for (int y = -sp.linear_cells; y <= sp.linear_cells; y += step) {
        candidates.push_back(Candidate{a, x, y, 0});
      }
    }
  }
  ScoreCandidates(top, sp, *scratch, &candidates);
  int64_t evaluated = int64_t(candidates.size());
  const double min_q = MinScoreQuantised(min_score, points.size());
  Candidate best;
  best.score = min_q;
  scratch->budget_exhausted = false;
  if (top == 0) {
    if (!candidates.empty() && candidates.front().score > min_q) best = candidates.front();
  } else {
    best = BranchAndBound(top, &candidates, min_q, sp, &evaluated, scratch);
  }
  result->evaluated = evaluated;
  result->budget_exhausted = scratch->budget_exhausted;
  if (scratch->budget_exhausted) return false;
  return Finish(initial, sp, best, min_q, points.size(), *scratch, result);
}

bool FastCorrelativeScanMatcher::MatchBruteForce(const Pose2& initial, const PointCloud2& points,
                                                 const CorrelativeSearchWindow& window,
                                                 double min_score, CorrelativeMatch* result,
                                                 Scratch* scratch) const {
  if (!built() || points.empty()) return false;
  const SearchParams sp = MakeSearchParams(points, window);
  DiscretiseScans(initial, points, sp, scratch);
  const double min_q = MinScoreQuantised(min_score, points.size());
  Candidate best;
  best.score = min_q;
  int64_t evaluated = 0;
  for (int a = 0; a < sp.num_angles; ++a) {
    for (int x = -sp.linear_cells; x <= sp.linear_cells; ++x) {
      for (int y = -sp.linear_cells; y <= sp.linear_cells; ++y) {
        Candidate c{a, x, y, 0};
        c.score = double(ScoreAt(0, a, x, y, *scratch)) - Penalty(0, c, sp);
        ++evaluated;
        if (c.score > best.score) best = c;
      }
    }
  }
  result->evaluated = evaluated;
  return Finish(initial, sp, best, min_q, points.size(), *scratch, result);
}

double FastCorrelativeScanMatcher::ScorePose(const Pose2& pose, const PointCloud2& points) const {
  if (!built() || points.empty()) return 0;
  const double inv_res = 1.0 / geometry_.resolution_m;
  const Level& l = levels_[0];
  int64_t sum = 0;
  for (const Point2& p : points) {
    const Eigen::Vector2d w = (pose * p.cast<double>() - geometry_.origin_m) * inv_res;
    sum += l.at(int(std::floor(w.x())), int(std::floor(w.y())));
  }
  return QuantisedToProbability(double(sum) / double(points.size()));
}

}  // namespace adit::core
