#include "backend/planning/planner.h"

#include <chrono>
#include <cmath>
#include <limits>
#include <numbers>
#include <queue>

#include <Eigen/Eigenvalues>

#include "absl/container/flat_hash_map.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace adit::backend::planning {
namespace {

constexpr float kInf = std::numeric_limits<float>::infinity();
// A 16-connected grid distance exceeds the Euclidean one by at most 2.75 %.
constexpr double kHeuristicScale = 1.0 / 1.0275;

double AngleDiff(double a, double b) { return std::remainder(a - b, 2.0 * std::numbers::pi); }

uint8_t ThresholdByte(double cost_threshold) {
  return cost_threshold >= 1.0 ? CSpace::kLethal
                               : uint8_t(std::clamp(std::lround(cost_threshold * 254.0), 0L, 254L));
}

}  // namespace

absl::Status PlannerOptions::Validate() const {
  auto positive = [](double v) { return std::isfinite(v) && v > 0; };
  if (!positive(step_m)) return absl::InvalidArgumentError("step_m: must be > 0");
  if (!positive(state_cell_m)) return absl::InvalidArgumentError("state_cell_m: must be > 0");
  if (!positive(min_turning_radius_m)) {
    return absl::InvalidArgumentError("min_turning_radius_m: must be > 0");
  }
  if (!(reverse_factor >= 1)) return absl::InvalidArgumentError("reverse_factor: must be >= 1");
  if (!(rotate_cost_m >= 0)) return absl::InvalidArgumentError("rotate_cost_m: must be >= 0");
  if (!(switch_penalty_m >= 0)) return absl::InvalidArgumentError("switch_penalty_m: must be >= 0");
  if (!(cost_weight >= 0)) return absl::InvalidArgumentError("cost_weight: must be >= 0");
  if (!(cost_threshold > 0 && cost_threshold <= 1)) {
    return absl::InvalidArgumentError("cost_threshold: must be in (0, 1]");
  }
  if (!(heuristic_weight >= 1) || !std::isfinite(heuristic_weight)) {
    return absl::InvalidArgumentError("heuristic_weight: must be >= 1");
  }
  if (!(goal_radius_m >= 0) || !(max_goal_radius_m >= goal_radius_m)) {
    return absl::InvalidArgumentError("goal_radius_m: need 0 <= goal_radius_m <= max_goal_radius_m");
  }
  if (!(goal_growth > 1)) return absl::InvalidArgumentError("goal_growth: must be > 1");
  if (!(goal_heading_tolerance_rad >= 0)) {
    return absl::InvalidArgumentError("goal_heading_tolerance_rad: must be >= 0");
  }
  if (max_expansions <= 0) return absl::InvalidArgumentError("max_expansions: must be > 0");
  if (!(max_plan_s > 0 && max_plan_s <= 3600)) {
    return absl::InvalidArgumentError("max_plan_s: must be in (0, 3600] s");
  }
  if (smoothing_iterations < 0) return absl::InvalidArgumentError("smoothing_iterations: must be >= 0");
  if (!(margin_escape_m >= 0 && margin_escape_m <= 5)) {
    return absl::InvalidArgumentError("margin_escape_m: must be in [0, 5] m");
  }
  if (!(max_escape_m >= 0 && max_escape_m <= 1)) {
    return absl::InvalidArgumentError("max_escape_m: must be in [0, 1] m");
  }
  return absl::OkStatus();
}

// When a Plan() stops: its time budget (max_plan_s) spent or the caller's cancellation, looked
// at every kEvery calls of Poll() (an expansion, a settled field cell) and at each Check().
class Planner::Stopper {
 public:
  using Clock = std::chrono::steady_clock;
  Stopper(Clock::time_point deadline, const std::function<bool()>& cancelled)
      : deadline_(deadline), cancelled_(cancelled) {}
  bool Poll() { return stopped_ || (++calls_ % kEvery == 0 && Check()); }
  bool Check() {
    if (stopped_) return true;
    if (Clock::now() >= deadline_) {
      stopped_ = out_of_time_ = true;
    } else if (cancelled_ && cancelled_()) {
      stopped_ = was_cancelled_ = true;
    }
    return stopped_;
  }
  bool stopped() const { return stopped_; }
  bool out_of_time() const { return out_of_time_; }
  bool cancelled() const { return was_cancelled_; }

 private:
  static constexpr int64_t kEvery = 256;
  const Clock::time_point deadline_;
  const std::function<bool()>& cancelled_;
  int64_t calls_ = 0;
  bool stopped_ = false, out_of_time_ = false, was_cancelled_ = false;
};

// Lazy Dijkstra from the goal region over the 2-D cells where some heading fits.
struct Planner::Field {
  uint64_t version = 0;
  Eigen::Vector2d goal_m;
  double radius_m = 0;
  int seeds = 0;
  bool soft_goal = false;  // no pose fits outside the margin in the goal region: seeded around it
  int w = 0, h = 0;
  std::vector<float> dist;
  std::vector<uint8_t> settled;
  using Entry = std::pair<float, int>;
  std::priority_queue<Entry, std::vector<Entry>, std::greater<>> open;

  // Distance of the cell (kInf when not connected), settling cells until it is known; kInf
  // too when `stopper` stops it first (the field stays valid: a later Get() resumes).
  float Get(CSpace* cspace, int ix, int iy, double cost_weight, uint8_t threshold,
            Stopper* stopper) {
    if (ix < 0 || iy < 0 || ix >= w || iy >= h) return kInf;
    const int target = iy * w + ix;
    const double res = cspace->grid().geometry.resolution_m;
    // 16-connected: the 8 neighbours and the 8 knight moves.
    static constexpr int kDx[16] = {1, -1, 0, 0, 1, 1, -1, -1, 2, 2, -2, -2, 1, 1, -1, -1};
    static constexpr int kDy[16] = {0, 0, 1, -1, 1, -1, 1, -1, 1, -1, 1, -1, 2, -2, 2, -2};
    static const double kLength[16] = {1, 1, 1, 1, std::numbers::sqrt2, std::numbers::sqrt2,
                                       std::numbers::sqrt2, std::numbers::sqrt2, std::sqrt(5.0),
                                       std::sqrt(5.0), std::sqrt(5.0), std::sqrt(5.0),
                                       std::sqrt(5.0), std::sqrt(5.0), std::sqrt(5.0),
                                       std::sqrt(5.0)};
    while (!settled[size_t(target)] && !open.empty() && !stopper->Poll()) {
      const auto [d, c] = open.top();
      open.pop();
      if (settled[size_t(c)]) continue;
      settled[size_t(c)] = 1;
      const int cx = c % w, cy = c / w;
      const double factor = 1.0 + cost_weight * cspace->MinCost(cx, cy) / 254.0;
      for (int k = 0; k < 16; ++k) {
        const int nx = cx + kDx[k], ny = cy + kDy[k];
        if (nx < 0 || ny < 0 || nx >= w || ny >= h) continue;
        const int n = ny * w + nx;
        if (settled[size_t(n)] || cspace->MinCost(nx, ny) >= threshold) continue;
        const float nd = d + float(res * kLength[k] * factor);
        if (nd < dist[size_t(n)]) {
          dist[size_t(n)] = nd;
          open.emplace(nd, n);
        }
      }
    }
    return settled[size_t(target)] ? dist[size_t(target)] : kInf;
  }
};

Planner::Planner(CSpace* cspace, const PlannerOptions& options) : cspace_(cspace), options_(options) {}

int64_t Planner::CachedBytes() const {
  int64_t bytes = 0;
  if (field_) {
    bytes += int64_t(field_->dist.size()) * int64_t(sizeof(float) + 1) +
             int64_t(field_->open.size()) * int64_t(sizeof(Field::Entry));
  }
  if (previous_) {
    bytes += int64_t(previous_->result.path.size()) * int64_t(sizeof(PathPose) + sizeof(double));
  }
  return bytes;
}

Planner::Field* Planner::FieldFor(const Eigen::Vector2d& goal_m, double radius_m,
                                  Stopper* stopper) {
  if (field_ && field_->version == cspace_->version() && field_->goal_m == goal_m &&
      field_->radius_m == radius_m) {
    return field_.get();
  }
  auto field = std::make_shared<Field>();
  field->version = cspace_->version();
  field->goal_m = goal_m;
  field->radius_m = radius_m;
  const CostGrid& grid = cspace_->grid();
  field->w = grid.width();
  field->h = grid.height();
  field->dist.assign(size_t(field->w) * field->h, kInf);
  field->settled.assign(field->dist.size(), 0);
  const uint8_t threshold = ThresholdByte(options_.cost_threshold);
  const double res = grid.geometry.resolution_m;
  const Eigen::Array2i g = grid.CellOf(goal_m);
  // The cells within `reach` of the goal where some heading fits, at their distance beyond
  // radius_m (0 inside the goal region).
  auto seed = [&](double reach) {
    const int r = int(std::ceil(reach / res)) + 1;
    for (int iy = g.y() - r; iy <= g.y() + r; ++iy) {
      for (int ix = g.x() - r; ix <= g.x() + r; ++ix) {
        if (!grid.Contains(ix, iy)) continue;
        const double d = (grid.CellCenter(ix, iy) - goal_m).norm();
        if (d > std::max(reach, 0.5 * res)) continue;
        if (cspace_->MinCost(ix, iy) >= threshold) continue;
        const int c = iy * field->w + ix;
        const float offset = float(std::max(0.0, d - radius_m));
        field->dist[size_t(c)] = offset;
        field->open.emplace(offset, c);
        ++field->seeds;
      }
    }
  };
  seed(radius_m);
  auto fits_in_margin = [&] {
    for (int k = 0; k < 16; ++k) {
      if (cspace_->MarginCost(goal_m.x(), goal_m.y(), k * std::numbers::pi / 8) < threshold) {
        return true;
      }
    }
    return false;
  };
  if (field->seeds == 0 && options_.margin_escape_m > 0 && fits_in_margin()) {
    // The last metres to the goal run inside the margin (Search::SampleCost).
    field->soft_goal = true;
    seed(radius_m + options_.margin_escape_m);
  }
  field_ = std::move(field);
  return field_.get();
}

bool Planner::SegmentFree(const PathPose& a, const PathPose& b) {
  const double res = cspace_->grid().geometry.resolution_m;
  const double len = std::hypot(b.x_m - a.x_m, b.y_m - a.y_m);
  const double turn = AngleDiff(b.theta_rad, a.theta_rad);
  const double bin = 2.0 * std::numbers::pi / cspace_->heading_bins();
  const int n = std::max(1, int(std::ceil(std::max(len / (0.5 * res), std::abs(turn) / bin))));
  const uint8_t threshold = ThresholdByte(options_.cost_threshold);
  for (int i = 0; i <= n; ++i) {
    const double t = double(i) / n;
    if (cspace_->CostAt(a.x_m + t * (b.x_m - a.x_m), a.y_m + t * (b.y_m - a.y_m),
                        a.theta_rad + t * turn) >= threshold) {
      return false;
    }
  }
  return true;
}

double PathLength(const std::vector<PathPose>& path) {
  double length = 0;
  for (size_t i = 1; i < path.size(); ++i) {
    length += std::hypot(path[i].x_m - path[i - 1].x_m, path[i].y_m - path[i - 1].y_m);
  }
  return length;
}

// Elastic smoothing: each free point moves halfway towards the midpoint of its neighbours and
// takes the local tangent as its heading (or keeps its heading when the tangent does not fit),
// when the footprint stays clear on the two segments around it. The start, the end and the cusps
// (direction changes) stay fixed.
void Planner::Smooth(std::vector<PathPose>* path, size_t movable_end) {
  std::vector<PathPose>& p = *path;
  const size_t n = p.size();
  if (n < 3 || options_.smoothing_iterations == 0) return;
  std::vector<uint8_t> fixed(n, 0);
  fixed[0] = fixed[n - 1] = 1;
  for (size_t i = 1; i + 1 < n; ++i) {
    fixed[i] = p[i].reverse != p[i + 1].reverse || i >= movable_end;
  }
  for (int iter = 0; iter < options_.smoothing_iterations; ++iter) {
    bool moved = false;
    for (size_t i = 1; i + 1 < n; ++i) {
      if (fixed[i]) continue;
      PathPose candidate = p[i];
      candidate.x_m += 0.25 * (p[i - 1].x_m + p[i + 1].x_m - 2 * p[i].x_m);
      candidate.y_m += 0.25 * (p[i - 1].y_m + p[i + 1].y_m - 2 * p[i].y_m);
      if (std::hypot(candidate.x_m - p[i].x_m, candidate.y_m - p[i].y_m) < 1e-4) continue;
      const double forward = std::atan2(p[i + 1].y_m - p[i - 1].y_m, p[i + 1].x_m - p[i - 1].x_m);
      const double tangent =
          p[i + 1].reverse ? std::remainder(forward + std::numbers::pi, 2 * std::numbers::pi) : forward;
      for (double theta : {tangent, p[i].theta_rad}) {
        candidate.theta_rad = theta;
        if (SegmentFree(p[i - 1], candidate) && SegmentFree(candidate, p[i + 1])) {
          p[i] = candidate;
          moved = true;
          break;
        }
      }
    }
    if (!moved) break;
  }
}

std::optional<PlanResult> Planner::Reuse(const PlanRequest& request) {
  if (!previous_ || previous_->version != cspace_->version() ||
      previous_->goal_m != request.goal_m || previous_->goal_theta_rad != request.goal_theta_rad) {
    return std::nullopt;
  }
  const std::vector<PathPose>& path = previous_->result.path;
  const double bin = 2.0 * std::numbers::pi / cspace_->heading_bins();
  for (size_t i = 0; i + 1 < path.size(); ++i) {
    if (std::hypot(path[i].x_m - request.start.x(), path[i].y_m - request.start.y()) >
            0.5 * options_.step_m ||
        std::abs(AngleDiff(path[i].theta_rad, request.start.theta())) > bin) {
      continue;
    }
    PlanResult result = previous_->result;
    result.path.assign(path.begin() + long(i), path.end());
    result.path[0] = {request.start.x(), request.start.y(), request.start.theta(), false};
    if (!SegmentFree(result.path[0], result.path[1])) return std::nullopt;
    const double old_length = result.length_m;
    result.length_m = PathLength(result.path);
    result.cost *= old_length > 0 ? result.length_m / old_length : 1.0;
    result.expansions = 0;
    result.reused = true;
    result.spliced = false;
    return result;
  }
  return std::nullopt;
}

namespace {

// A motion primitive from one heading index: an arc driven forward or in reverse, or a turn in
// place.
struct Motion {
  int dk = 0;
  bool reverse = false;
  bool rotate = false;                   // turn in place by dk bins
  std::vector<Eigen::Vector3d> offsets;  // dx, dy, θ at each sample (last = end)
};

struct Node {
  double x, y;
  int k;
  double g;
  int parent;
  bool reverse;
  int splice = -1;  // a terminal state: joins the previous path at this pose
};

// The cheapest join of a state into the previous path: (total cost, pose index, reverse), or
// index -1.
struct Join {
  double total = 0;
  int index = -1;
  bool reverse = false;
};

absl::Status CheckRequest(const PlanRequest& request) {
  if (!std::isfinite(request.start.x()) || !std::isfinite(request.start.y()) ||
      !std::isfinite(request.start.theta())) {
    return absl::InvalidArgumentError("start: not finite");
  }
  if (!request.goal_m.allFinite()) return absl::InvalidArgumentError("goal: not finite");
  if (request.goal_theta_rad && !std::isfinite(*request.goal_theta_rad)) {
    return absl::InvalidArgumentError("goal_theta: not finite");
  }
  // Beyond this an angle's remainder modulo 2π has lost its meaning (the spacing of doubles
  // near it approaches a bin).
  if (std::abs(request.start.theta()) > kMaxAngleRad) {
    return absl::InvalidArgumentError(absl::StrCat("start.theta: must be within ±", kMaxAngleRad,
                                                   " rad, got ", request.start.theta()));
  }
  if (request.goal_theta_rad && std::abs(*request.goal_theta_rad) > kMaxAngleRad) {
    return absl::InvalidArgumentError(absl::StrCat("goal_theta: must be within ±", kMaxAngleRad,
                                                   " rad, got ", *request.goal_theta_rad));
  }
  return absl::OkStatus();
}

}  // namespace

// One Plan() that searches: the checks of the start, the motion table from the start heading,
// the closed-set lattice, the previous path's poses by cell (splicing), then a weighted A* per
// goal radius until one reaches the goal region.
class Planner::Search {
 public:
  Search(Planner* planner, const PlanRequest& request, Stopper* stopper);

  // Why the search cannot start (the start outside the map or in collision), or nullopt.
  std::optional<std::string> StartProblem();
  // The path to the goal region, grown from goal_radius_m until one is found (then it becomes
  // the planner's previous path), or the reason there is none ("unnavigable: ...").
  void Run(PlanResult* result);

 private:
  using Open = std::pair<double, int>;  // (f, node); ties: larger g first via tiny bias
  // The states of one weighted A* run.
  struct Frontier {
    std::vector<Node> nodes;
    absl::flat_hash_map<int64_t, int> best;  // closed-set key -> its cheapest node
    std::priority_queue<Open, std::vector<Open>, std::greater<>> open;
  };

  void BuildMotions();
  int StrideCells(double resolution_m) const;
  int64_t KeyOf(double x, double y, int k) const;
  void IndexPreviousPath();
  Join BestJoin(double x, double y, int k, double g, bool node_reverse, bool first) const;
  void PushJoin(Frontier* frontier, int ni, const Join& join) const;
  // The weighted A* to the goal region of `radius` (the goal node, or -1) and its expansions.
  int SearchTo(Field* field, float h_start, double radius, Frontier* frontier,
               int64_t* expansions);
  void Expand(Field* field, double radius, int ni, bool may_splice, Frontier* frontier);
  // The path to `goal_node` (and the rest of the previous path when it joined it), smoothed.
  void TakePath(const Frontier& frontier, int goal_node, double radius, PlanResult* result);
  // Why no path reaches the goal region of `radius`, or "" when a search is to be run.
  std::string FieldProblem(const Field* field, float h_start, double radius) const;
  // The C-space cost of a motion sample; inside the margin near a start or goal in it, the
  // margin's cost (CSpace::MarginCost).
  uint8_t SampleCost(double x, double y, double theta, const Field* field) const;
  // The heuristic of a pose: the distance field where some heading fits the cell, else (a pose
  // in the margin) the straight distance to the goal region.
  float Heuristic(Field* field, double x, double y, double radius) const;

  Planner* planner_;
  const PlanRequest& request_;
  Stopper* stopper_;
  const PlannerOptions& options_;
  CSpace* cspace_;
  const CostGrid& grid_;
  const double res_;
  const int bins_;
  const double bin_rad_;
  const uint8_t threshold_;
  const Eigen::Array2i start_cell_;
  const double theta0_;
  bool soft_start_ = false;  // the start is inside the clearance margin
  // Motion table: heading index k (θ = θ0 + k·bin) -> samples of each primitive.
  std::vector<std::vector<Motion>> motions_;
  int stride_ = 1;
  int64_t sw_ = 0;
  // Splicing into the previous path (same goal, same C-space): its poses by closed-set cell,
  // each registered in the cells within step_m of it.
  const Previous* splice_into_ = nullptr;
  double join_m_ = 0;
  double stride_m_ = 0;
  absl::flat_hash_map<int64_t, std::vector<int>> splice_cells_;
};

Planner::Search::Search(Planner* planner, const PlanRequest& request, Stopper* stopper)
    : planner_(planner),
      request_(request),
      stopper_(stopper),
      options_(planner->options_),
      cspace_(planner->cspace_),
      grid_(cspace_->grid()),
      res_(grid_.geometry.resolution_m),
      bins_(cspace_->heading_bins()),
      bin_rad_(2.0 * std::numbers::pi / bins_),
      threshold_(ThresholdByte(options_.cost_threshold)),
      start_cell_(grid_.CellOf(Eigen::Vector2d(request_.start.x(), request_.start.y()))),
      theta0_(request_.start.theta()) {}

std::optional<std::string> Planner::Search::StartProblem() {
  if (!grid_.Contains(start_cell_.x(), start_cell_.y())) {
    return absl::StrFormat("the start (%.2f, %.2f) is outside the map", request_.start.x(),
                           request_.start.y());
  }
  const core::Pose2& start = request_.start;
  if (cspace_->CostAt(start.x(), start.y(), start.theta()) < threshold_) return std::nullopt;
  if (options_.margin_escape_m > 0 &&
      cspace_->MarginCost(start.x(), start.y(), start.theta()) < threshold_) {
    soft_start_ = true;  // inside the clearance margin: planned from, the margin as a cost
    return std::nullopt;
  }
  FootprintContact contact = ContactAt(grid_, cspace_->footprint(), start.x(), start.y(),
                                       start.theta());
  std::string escape = absl::StrFormat(
      "and no pose within %.2f m ahead or behind (max_escape_m) is clear of it",
      options_.max_escape_m);
  if (grid_.At(start_cell_.x(), start_cell_.y()) >= kLethalCost) {
    contact.ix = start_cell_.x(), contact.iy = start_cell_.y();
    escape = "with its centre (no escape from inside an obstacle)";
  }
  if (!contact.Overlaps(res_)) {
    return absl::StrFormat(
        "the start pose (%.2f, %.2f, %.2f rad) is in collision: %s", start.x(), start.y(),
        start.theta(),
        contact.terrain >= kLethalCost ? "a wheel stands on a step"
                                       : absl::StrFormat("the footprint with %.2f m clearance "
                                                         "overlaps an obstacle or unknown space",
                                                         cspace_->footprint().clearance_m));
  }
  const Eigen::Vector2d cell = grid_.CellCenter(contact.ix, contact.iy);
  const bool unknown = !grid_.unknown.empty() && grid_.unknown[grid_.Index(contact.ix, contact.iy)];
  return absl::StrCat(
      absl::StrFormat("the start pose (%.2f, %.2f, %.2f rad) is in collision: the footprint "
                      "overlaps the %s cell (%d, %d) at (%.2f, %.2f) ",
                      start.x(), start.y(), start.theta(), unknown ? "unknown" : "occupied",
                      contact.ix, contact.iy, cell.x(), cell.y()),
      escape);
}

uint8_t Planner::Search::SampleCost(double x, double y, double theta, const Field* field) const {
  const uint8_t c = cspace_->CostAt(x, y, theta);
  if (c < threshold_ || !(soft_start_ || field->soft_goal)) return c;
  const double reach = options_.margin_escape_m;
  const bool near_start =
      soft_start_ && std::hypot(x - request_.start.x(), y - request_.start.y()) <= reach;
  const bool near_goal =
      field->soft_goal && (Eigen::Vector2d(x, y) - request_.goal_m).norm() <= field->radius_m + reach;
  return near_start || near_goal ? cspace_->MarginCost(x, y, theta) : c;
}

float Planner::Search::Heuristic(Field* field, double x, double y, double radius) const {
  const Eigen::Array2i cell = grid_.CellOf(Eigen::Vector2d(x, y));
  if (cspace_->MinCost(cell.x(), cell.y()) < threshold_) {
    return field->Get(cspace_, cell.x(), cell.y(), options_.cost_weight, threshold_, stopper_);
  }
  if (!(soft_start_ || field->soft_goal)) return kInf;
  return float(std::max(0.0, (Eigen::Vector2d(x, y) - request_.goal_m).norm() - radius));
}

void Planner::Search::BuildMotions() {
  const int m = std::max(1, int(std::floor(options_.step_m / options_.min_turning_radius_m / bin_rad_)));
  const int samples = std::max(2, int(std::ceil(options_.step_m / (0.5 * res_))));
  motions_.assign(static_cast<size_t>(bins_), {});
  for (int k = 0; k < bins_; ++k) {
    const double theta = theta0_ + k * bin_rad_;
    if (options_.turn_in_place) {
      for (int dk : {-1, 1}) {
        Motion motion;
        motion.dk = dk;
        motion.rotate = true;
        motion.offsets.emplace_back(0.0, 0.0, theta + dk * bin_rad_);
        motions_[size_t(k)].push_back(std::move(motion));
      }
    }
    for (int dir : {1, -1}) {
      if (dir < 0 && !options_.allow_reverse) continue;
      for (int dk = -m; dk <= m; ++dk) {
        Motion motion;
        motion.dk = dk;
        motion.reverse = dir < 0;
        const double s_total = dir * options_.step_m;
        const double kappa = dk * bin_rad_ / s_total;  // signed curvature over the signed length
        for (int i = 1; i <= samples; ++i) {
          const double s = s_total * i / samples;
          double dx, dy;
          if (dk == 0) {
            dx = s * std::cos(theta), dy = s * std::sin(theta);
          } else {
            dx = (std::sin(theta + kappa * s) - std::sin(theta)) / kappa;
            dy = -(std::cos(theta + kappa * s) - std::cos(theta)) / kappa;
          }
          motion.offsets.emplace_back(dx, dy, theta + kappa * s);
        }
        motions_[size_t(k)].push_back(std::move(motion));
      }
    }
  }
}

int Planner::Search::StrideCells(double resolution_m) const {
  return std::max(1, int(std::lround(options_.state_cell_m / resolution_m)));
}

int64_t Planner::Search::KeyOf(double x, double y, int k) const {
  const Eigen::Array2i c = grid_.CellOf(Eigen::Vector2d(x, y));
  const int bin = cspace_->kernels().BinOf(theta0_ + k * bin_rad_);
  return ((int64_t(c.y() / stride_) * sw_) + c.x() / stride_) * bins_ + bin;
}

namespace {

int64_t CellKey(int64_t cx, int64_t cy) { return (cy << 32) ^ int64_t(uint32_t(cx)); }

}  // namespace

void Planner::Search::IndexPreviousPath() {
  const std::optional<Previous>& previous = planner_->previous_;
  splice_into_ =
      previous && previous->version == cspace_->version() && previous->goal_m == request_.goal_m &&
              previous->goal_theta_rad == request_.goal_theta_rad &&
              previous->g.size() == previous->result.path.size() &&
              previous->result.path.size() >= 2
          ? &*previous
          : nullptr;
  join_m_ = options_.step_m;
  stride_m_ = StrideCells(res_) * res_;
  if (splice_into_ != nullptr) {
    const std::vector<PathPose>& path = splice_into_->result.path;
    for (size_t j = 1; j < path.size(); ++j) {
      const int64_t x0 = int64_t(std::floor((path[j].x_m - join_m_) / stride_m_));
      const int64_t x1 = int64_t(std::floor((path[j].x_m + join_m_) / stride_m_));
      const int64_t y0 = int64_t(std::floor((path[j].y_m - join_m_) / stride_m_));
      const int64_t y1 = int64_t(std::floor((path[j].y_m + join_m_) / stride_m_));
      for (int64_t cy = y0; cy <= y1; ++cy) {
        for (int64_t cx = x0; cx <= x1; ++cx) splice_cells_[CellKey(cx, cy)].push_back(int(j));
      }
    }
  }
}

// The cheapest join of the state (x, y, heading index k) at cost g into the previous path.
Join Planner::Search::BestJoin(double x, double y, int k, double g, bool node_reverse,
                               bool first) const {
  Join join;
  const auto it = splice_cells_.find(
      CellKey(int64_t(std::floor(x / stride_m_)), int64_t(std::floor(y / stride_m_))));
  if (it == splice_cells_.end()) return join;
  const std::vector<PathPose>& path = splice_into_->result.path;
  const double theta = theta0_ + k * bin_rad_;
  const double rest_base = splice_into_->g.back();
  for (int j : it->second) {
    const PathPose& p = path[size_t(j)];
    const double d = std::hypot(p.x_m - x, p.y_m - y);
    if (d > join_m_ || std::abs(AngleDiff(p.theta_rad, theta)) > bin_rad_) continue;
    bool reverse = node_reverse;
    if (d > 0.5 * res_) {
      const double direction = std::atan2(p.y_m - y, p.x_m - x);
      if (std::abs(AngleDiff(direction, theta)) <= 2 * bin_rad_) {
        reverse = false;
      } else if (std::abs(AngleDiff(direction, theta + std::numbers::pi)) <= 2 * bin_rad_) {
        reverse = true;
      } else {
        continue;  // not along the heading: a sideways jump
      }
    }
    const uint8_t c = cspace_->CostAt(p.x_m, p.y_m, p.theta_rad);
    double total = g + d * (1.0 + options_.cost_weight * c / 254.0) *
                           (reverse ? options_.reverse_factor : 1.0);
    if (!first && reverse != node_reverse && d > 0.5 * res_) total += options_.switch_penalty_m;
    const bool next_reverse = size_t(j) + 1 < path.size() ? path[size_t(j) + 1].reverse : reverse;
    if (size_t(j) + 1 < path.size() && next_reverse != reverse) total += options_.switch_penalty_m;
    total += rest_base - splice_into_->g[size_t(j)];
    if (join.index >= 0 && total >= join.total) continue;
    if (!planner_->SegmentFree({x, y, theta, false}, p)) continue;
    join = {total, j, reverse};
  }
  return join;
}

void Planner::Search::PushJoin(Frontier* frontier, int ni, const Join& join) const {
  if (join.index < 0) return;
  std::vector<Node>& nodes = frontier->nodes;
  const PathPose& p = splice_into_->result.path[size_t(join.index)];
  Node terminal{p.x_m, p.y_m, nodes[size_t(ni)].k, join.total, ni, join.reverse, join.index};
  nodes.push_back(terminal);
  frontier->open.emplace(join.total, int(nodes.size()) - 1);  // exact cost to the goal: f = total
}

std::string Planner::Search::FieldProblem(const Field* field, float h_start, double radius) const {
  if (field->seeds == 0) {
    return absl::StrFormat(
        "no pose within %.2f m of the goal (%.2f, %.2f) fits the footprint: obstacles or unknown "
        "space",
        radius, request_.goal_m.x(), request_.goal_m.y());
  }
  if (!std::isfinite(h_start)) {
    return absl::StrFormat(
        "no corridor wide enough for the footprint joins the start to within %.2f m of the goal",
        radius);
  }
  return "";
}

void Planner::Search::Run(PlanResult* result) {
  BuildMotions();
  stride_ = StrideCells(res_);
  sw_ = grid_.width() / stride_ + 1;
  IndexPreviousPath();
  double radius = options_.goal_radius_m;
  std::string reason;
  while (!stopper_->Check()) {
    Field* field = planner_->FieldFor(request_.goal_m, radius, stopper_);
    const float h_start =
        field->seeds == 0 ? kInf : Heuristic(field, request_.start.x(), request_.start.y(), radius);
    if (stopper_->stopped()) break;
    reason = FieldProblem(field, h_start, radius);
    if (reason.empty()) {
      Frontier frontier;
      int64_t expansions = 0;
      const int goal_node = SearchTo(field, h_start, radius, &frontier, &expansions);
      result->expansions += expansions;
      if (goal_node >= 0) {
        TakePath(frontier, goal_node, radius, result);
        const PathPose& end = result->path.back();
        result->start_in_margin = soft_start_;
        result->goal_in_margin = cspace_->CostAt(end.x_m, end.y_m, end.theta_rad) >= threshold_;
        return;
      }
      if (stopper_->stopped()) break;
      reason = expansions >= options_.max_expansions
                   ? absl::StrCat("the search limit of ", options_.max_expansions,
                                  " expansions was reached")
                   : absl::StrFormat(
                         "no motion sequence fits the footprint through the corridor to within "
                         "%.2f m of the goal (too narrow to pass or to turn%s)",
                         radius, request_.goal_theta_rad ? " to the goal heading" : "");
    }
    if (radius >= options_.max_goal_radius_m) {
      result->reason = absl::StrCat("unnavigable: ", reason);
      result->goal_radius_m = radius;
      return;
    }
    radius = std::min(options_.max_goal_radius_m, std::max(radius * options_.goal_growth, res_));
  }
  // Stopped: out of time (cancellation is the caller's error, Plan() answers it).
  result->reason = absl::StrFormat(
      "out of time: the search stopped at the planner's time budget of %g s (max_plan_s) after "
      "%d expansions, at a goal radius of %.2f m; no path was found within it",
      options_.max_plan_s, result->expansions, radius);
  result->goal_radius_m = radius;
}

int Planner::Search::SearchTo(Field* field, float h_start, double radius, Frontier* frontier,
                              int64_t* expansions) {
  std::vector<Node>& nodes = frontier->nodes;
  nodes.push_back({request_.start.x(), request_.start.y(), 0, 0.0, -1, false});
  frontier->best[KeyOf(request_.start.x(), request_.start.y(), 0)] = 0;
  frontier->open.emplace(kHeuristicScale * options_.heuristic_weight * h_start, 0);
  const bool may_splice = splice_into_ != nullptr && radius >= splice_into_->result.goal_radius_m;
  if (may_splice) {
    PushJoin(frontier, 0, BestJoin(request_.start.x(), request_.start.y(), 0, 0.0, false, true));
  }
  while (!frontier->open.empty() && *expansions < options_.max_expansions && !stopper_->Poll()) {
    const auto [f, ni] = frontier->open.top();
    frontier->open.pop();
    const Node node = nodes[size_t(ni)];
    if (node.splice >= 0) return ni;
    auto found = frontier->best.find(KeyOf(node.x, node.y, node.k));
    if (found != frontier->best.end() && found->second != ni) continue;  // superseded
    ++*expansions;
    const double theta = theta0_ + node.k * bin_rad_;
    if (std::hypot(node.x - request_.goal_m.x(), node.y - request_.goal_m.y()) <= radius &&
        (!request_.goal_theta_rad ||
         std::abs(AngleDiff(theta, *request_.goal_theta_rad)) <= options_.goal_heading_tolerance_rad)) {
      return ni;
    }
    Expand(field, radius, ni, may_splice, frontier);
  }
  return -1;
}

// Pushes the states the motions_ from node `ni` reach clear of the C-space threshold_.
void Planner::Search::Expand(Field* field, double radius, int ni, bool may_splice,
                             Frontier* frontier) {
  std::vector<Node>& nodes = frontier->nodes;
  const Node node = nodes[size_t(ni)];
  for (const Motion& motion : motions_[size_t(node.k)]) {
    double cost_sum = 0;
    bool free = true;
    for (const Eigen::Vector3d& o : motion.offsets) {
      const uint8_t c = SampleCost(node.x + o.x(), node.y + o.y(), o.z(), field);
      if (c >= threshold_) {
        free = false;
        break;
      }
      cost_sum += c;
    }
    if (!free) continue;
    const Eigen::Vector3d& end = motion.offsets.back();
    const double x = node.x + end.x(), y = node.y + end.y();
    const int k = ((node.k + motion.dk) % bins_ + bins_) % bins_;
    const double cost_factor =
        1.0 + options_.cost_weight * cost_sum / (254.0 * double(motion.offsets.size()));
    double g = node.g;
    bool reverse = motion.reverse;
    if (motion.rotate) {
      g += options_.rotate_cost_m * cost_factor;
      reverse = node.reverse;
    } else {
      g += options_.step_m * cost_factor * (motion.reverse ? options_.reverse_factor : 1.0);
      if (node.parent >= 0 && motion.reverse != node.reverse) g += options_.switch_penalty_m;
    }
    const int64_t key = KeyOf(x, y, k);
    auto it = frontier->best.find(key);
    if (it != frontier->best.end() && nodes[size_t(it->second)].g <= g) continue;
    const float h = Heuristic(field, x, y, radius);
    if (!std::isfinite(h)) continue;
    const int index = int(nodes.size());
    nodes.push_back({x, y, k, g, ni, reverse});
    frontier->best[key] = index;
    // Slightly prefer deeper nodes among equal f (fewer plateau expansions).
    frontier->open.emplace(g + kHeuristicScale * options_.heuristic_weight * h - 1e-9 * g, index);
    if (may_splice) PushJoin(frontier, index, BestJoin(x, y, k, g, reverse, false));
  }
}

void Planner::Search::TakePath(const Frontier& frontier, int goal_node, double radius,
                               PlanResult* result) {
  const std::vector<Node>& nodes = frontier.nodes;
  std::vector<PathPose> path;
  std::vector<double> g_along;
  for (int i = goal_node; i >= 0; i = nodes[size_t(i)].parent) {
    const Node& n = nodes[size_t(i)];
    const double theta = n.splice >= 0 ? splice_into_->result.path[size_t(n.splice)].theta_rad
                                       : theta0_ + n.k * bin_rad_;
    path.push_back({n.x, n.y, std::remainder(theta, 2 * std::numbers::pi), n.reverse});
    g_along.push_back(n.g);
  }
  std::reverse(path.begin(), path.end());
  std::reverse(g_along.begin(), g_along.end());
  path[0].theta_rad = request_.start.theta();
  const Node& last = nodes[size_t(goal_node)];
  result->cost = last.g;
  size_t movable_end = SIZE_MAX;
  if (last.splice >= 0) {
    // The joined pose's g is the total less the rest; then the rest of the previous path.
    const std::vector<PathPose>& old_path = splice_into_->result.path;
    const std::vector<double>& old_g = splice_into_->g;
    const size_t joined_at = path.size() - 1;
    g_along.back() = last.g - (old_g.back() - old_g[size_t(last.splice)]);
    for (size_t j = size_t(last.splice) + 1; j < old_path.size(); ++j) {
      path.push_back(old_path[j]);
      g_along.push_back(last.g - (old_g.back() - old_g[j]));
    }
    // Smooth the new part and the joint; the rest was smoothed already.
    movable_end = std::min(path.size(), joined_at + 8);
    result->spliced = true;
  }
  planner_->Smooth(&path, movable_end);
  result->found = true;
  result->path = std::move(path);
  result->length_m = PathLength(result->path);
  result->goal_radius_m = last.splice >= 0 ? splice_into_->result.goal_radius_m : radius;
  planner_->previous_ = Previous{cspace_->version(), request_.goal_m, request_.goal_theta_rad,
                                 *result, std::move(g_along)};
}

absl::StatusOr<PlanResult> Planner::Plan(const PlanRequest& request, const PlanControl& control) {
  const auto t0 = std::chrono::steady_clock::now();
  if (absl::Status s = options_.Validate(); !s.ok()) return s;
  if (absl::Status s = CheckRequest(request); !s.ok()) return s;
  auto finish = [&](PlanResult r) {
    r.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return r;
  };
  if (std::optional<PlanResult> reused = Reuse(request)) return finish(*reused);

  PlanResult result;
  Stopper stopper(t0 + std::chrono::duration_cast<Stopper::Clock::duration>(
                           std::chrono::duration<double>(options_.max_plan_s)),
                  control.cancelled);
  // A start overlapping an occupied cell: plan from the end of its straight escape.
  const std::optional<std::pair<core::Pose2, double>> escape = Escape(request.start);
  PlanRequest from = request;
  if (escape) from.start = escape->first;
  Search search(this, from, &stopper);
  if (std::optional<std::string> problem = search.StartProblem()) {
    result.reason = *std::move(problem);
    return finish(result);
  }
  search.Run(&result);
  if (stopper.cancelled()) {
    return absl::CancelledError(absl::StrCat("the plan was cancelled by the caller after ",
                                             result.expansions, " expansions"));
  }
  if (escape && result.found) {
    const core::Pose2& s = request.start;
    result.path.front().reverse = escape->second < 0;
    result.path.insert(result.path.begin(), PathPose{s.x(), s.y(), s.theta(), false});
    result.escape_m = std::abs(escape->second);
    result.length_m = PathLength(result.path);
    result.cost += result.escape_m * (1.0 + options_.cost_weight);
  }
  return finish(result);
}

std::optional<std::pair<core::Pose2, double>> Planner::Escape(const core::Pose2& start) const {
  const CostGrid& grid = cspace_->grid();
  const double res = grid.geometry.resolution_m;
  const FootprintOptions& footprint = cspace_->footprint();
  const Eigen::Array2i cell = grid.CellOf(Eigen::Vector2d(start.x(), start.y()));
  // Not from inside a wall: the robot's centre on a lethal cell is refused (StartProblem).
  if (options_.max_escape_m <= 0 || grid.At(cell.x(), cell.y()) >= kLethalCost ||
      !ContactAt(grid, footprint, start.x(), start.y(), start.theta()).Overlaps(res)) {
    return std::nullopt;
  }
  const uint8_t threshold = ThresholdByte(options_.cost_threshold);
  const double c = std::cos(start.theta()), s = std::sin(start.theta());
  const double step = 0.5 * res;
  for (double d = step; d <= options_.max_escape_m + 1e-9; d += step) {
    for (double signed_d : {d, -d}) {
      if (signed_d < 0 && !options_.allow_reverse) continue;
      const double x = start.x() + signed_d * c, y = start.y() + signed_d * s;
      if (cspace_->MarginCost(x, y, start.theta()) < threshold) {
        return std::make_pair(core::Pose2(x, y, start.theta()), signed_d);
      }
    }
  }
  return std::nullopt;
}

double PathClearance(const CostGrid& grid, const FootprintOptions& footprint,
                     const std::vector<PathPose>& path) {
  const double res = grid.geometry.resolution_m;
  double best = std::numeric_limits<double>::infinity();
  auto check = [&](double x, double y, double theta) {
    best = std::min(best, ContactAt(grid, footprint, x, y, theta).distance_m);
  };
  for (size_t i = 0; i < path.size(); ++i) {
    if (i == 0) {
      check(path[0].x_m, path[0].y_m, path[0].theta_rad);
      continue;
    }
    const PathPose& a = path[i - 1];
    const PathPose& b = path[i];
    const double len = std::hypot(b.x_m - a.x_m, b.y_m - a.y_m);
    const double turn = AngleDiff(b.theta_rad, a.theta_rad);
    const int n = std::max(1, int(std::ceil(len / (0.5 * res))));
    for (int j = 1; j <= n; ++j) {
      const double t = double(j) / n;
      check(a.x_m + t * (b.x_m - a.x_m), a.y_m + t * (b.y_m - a.y_m), a.theta_rad + t * turn);
    }
  }
  return best;
}

absl::StatusOr<core::Pose2> GoAheadGoal(const std::vector<Eigen::Vector2d>& recent_positions_m,
                                        double distance_m) {
  if (!std::isfinite(distance_m) || distance_m <= 0) {
    return absl::InvalidArgumentError("distance_m: must be > 0");
  }
  if (recent_positions_m.size() < 2) {
    return absl::InvalidArgumentError("recent_positions: need at least 2 positions");
  }
  Eigen::Vector2d mean = Eigen::Vector2d::Zero();
  for (const Eigen::Vector2d& p : recent_positions_m) {
    if (!p.allFinite()) return absl::InvalidArgumentError("recent_positions: not finite");
    mean += p;
  }
  mean /= double(recent_positions_m.size());
  Eigen::Matrix2d scatter = Eigen::Matrix2d::Zero();
  for (const Eigen::Vector2d& p : recent_positions_m) scatter += (p - mean) * (p - mean).transpose();
  if (scatter.trace() < 1e-12) {
    return absl::InvalidArgumentError("recent_positions: all positions are the same");
  }
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> eig(scatter);
  Eigen::Vector2d direction = eig.eigenvectors().col(1);  // largest eigenvalue
  if (direction.dot(recent_positions_m.back() - recent_positions_m.front()) < 0) direction = -direction;
  // From the last position projected on the fitted line.
  const Eigen::Vector2d last =
      mean + direction * direction.dot(recent_positions_m.back() - mean);
  const Eigen::Vector2d goal = last + distance_m * direction;
  return core::Pose2(goal.x(), goal.y(), std::atan2(direction.y(), direction.x()));
}

}  // namespace adit::backend::planning
