#include "frontend/exploration/active_loop_closer.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include <Eigen/Eigenvalues>

#include "absl/strings/str_cat.h"

namespace adit::exploration {

const char* ToString(LoopStopRule rule) {
  return rule == LoopStopRule::kThreshold ? "threshold" : "te";
}

absl::Status LoopClosingOptions::Validate() const {
  auto bad = [](const char* name, const char* range, double v) {
    return absl::InvalidArgumentError(absl::StrCat(name, ": must be in ", range, ", got ", v));
  };
  if (!(node_spacing_m > 0 && node_spacing_m <= 100))
    return bad("node_spacing_m", "(0, 100] m", node_spacing_m);
  if (!(visibility_range_m > 0 && visibility_range_m <= 100))
    return bad("visibility_range_m", "(0, 100] m", visibility_range_m);
  if (!(entry_grid_m > 0 && entry_grid_m <= 1e3))
    return bad("entry_grid_m", "(0, 1e3] m", entry_grid_m);
  if (!(loop_topo_m > entry_grid_m && loop_topo_m <= 1e4))
    return bad("loop_topo_m", "(entry_grid_m, 1e4] m", loop_topo_m);
  if (!(threshold_m2 >= 0 && threshold_m2 <= 1e6))
    return bad("threshold_m2", "[0, 1e6] m²", threshold_m2);
  if (!(waypoint_reached_m > 0 && waypoint_reached_m <= 10))
    return bad("waypoint_reached_m", "(0, 10] m", waypoint_reached_m);
  if (!(max_rounds >= 1 && max_rounds <= 100)) return bad("max_rounds", "[1, 100]", max_rounds);
  if (!(max_duration_s > 0 && max_duration_s <= 1e6))
    return bad("max_duration_s", "(0, 1e6] s", max_duration_s);
  if (!(uncertainty_window >= 1 && uncertainty_window <= 1000))
    return bad("uncertainty_window", "[1, 1000]", uncertainty_window);
  if (!(robot_radius_m >= 0 && robot_radius_m <= 5))
    return bad("robot_radius_m", "[0, 5] m", robot_radius_m);
  return absl::OkStatus();
}

double PoseCloudUncertainty(const std::vector<core::Pose2>& poses,
                            const std::vector<double>& log_weights) {
  constexpr double kFloor = 1e-3;
  if (poses.empty()) return kFloor * kFloor;
  const size_t n = poses.size();
  double max_log = -std::numeric_limits<double>::infinity();
  for (size_t i = 0; i < n; ++i) max_log = std::max(max_log, i < log_weights.size() ? log_weights[i] : 0.0);
  std::vector<double> w(n);
  double sum = 0;
  for (size_t i = 0; i < n; ++i) sum += w[i] = std::exp((i < log_weights.size() ? log_weights[i] : 0.0) - max_log);
  Eigen::Vector2d mean = Eigen::Vector2d::Zero();
  for (size_t i = 0; i < n; ++i) mean += (w[i] /= sum) * poses[i].translation();
  Eigen::Matrix2d cov = Eigen::Matrix2d::Zero();
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector2d d = poses[i].translation() - mean;
    cov += w[i] * d * d.transpose();
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> eig(cov);
  const Eigen::Matrix2d axes = eig.eigenvectors();
  Eigen::Vector2d lo = Eigen::Vector2d::Constant(std::numeric_limits<double>::infinity());
  Eigen::Vector2d hi = -lo;
  for (size_t i = 0; i < n; ++i) {
    if (w[i] < 0.01 / double(n)) continue;
    const Eigen::Vector2d p = axes.transpose() * poses[i].translation();
    lo = lo.cwiseMin(p), hi = hi.cwiseMax(p);
  }
  const Eigen::Vector2d extent = (hi - lo).cwiseMax(Eigen::Vector2d::Constant(kFloor));
  return extent.x() * extent.y();
}

bool ContinueLoopClosing(LoopStopRule rule, double h, double h_entry, double threshold) {
  if (h <= threshold) return false;
  return rule == LoopStopRule::kThreshold || h > h_entry;
}

std::optional<LoopOpportunity> FindLoopOpportunity(const TopologicalMap& topo,
                                                   const ExplorationGrid& grid,
                                                   const Eigen::Vector2d& robot_m,
                                                   const LoopClosingOptions& options) {
  if (topo.current() < 0) return std::nullopt;
  const std::vector<double> topo_m = topo.Distances(topo.current());
  // Candidates first (cheap): nodes within the grid bound in a straight line, far in the graph.
  std::vector<int> candidates;
  for (size_t i = 0; i < topo.nodes().size(); ++i) {
    if (topo_m[i] > options.loop_topo_m &&
        (topo.nodes()[i].position_m - robot_m).norm() < options.entry_grid_m) {
      candidates.push_back(int(i));
    }
  }
  if (candidates.empty()) return std::nullopt;
  const std::vector<float> clearance = Clearance(grid, options.robot_radius_m + 0.05);
  const PathField field = ComputePathField(grid, clearance, robot_m, options.robot_radius_m, 1.0,
                                           options.entry_grid_m);
  std::optional<LoopOpportunity> best;
  const int snap = int(std::ceil(0.5 / grid.resolution_m()));
  for (int i : candidates) {
    const Eigen::Vector2d node = topo.nodes()[size_t(i)].position_m;
    const Eigen::Array2i c = grid.CellOf(node);
    double cost = std::numeric_limits<double>::infinity();
    for (int y = c.y() - snap; y <= c.y() + snap; ++y) {
      for (int x = c.x() - snap; x <= c.x() + snap; ++x) {
        if (!grid.Contains(x, y) || !field.reachable(grid.Index(x, y))) continue;
        if ((grid.CellCenter(x, y) - node).norm() > 0.5) continue;
        cost = std::min(cost, double(field.cost_m[grid.Index(x, y)]) +
                                  (grid.CellCenter(x, y) - node).norm());
      }
    }
    if (!(cost < options.entry_grid_m) || (best && cost >= best->grid_m)) continue;
    best = LoopOpportunity{i, node, cost, topo_m[size_t(i)]};
  }
  return best;
}

ActiveLoopCloser::ActiveLoopCloser(const LoopClosingOptions& options) : options_(options) {}

void ActiveLoopCloser::OnFilterStep(const std::vector<core::Pose2>& poses,
                                    const std::vector<double>& log_weights,
                                    const std::vector<int>& parents,
                                    const ParticleVisibility& visible, double time_s) {
  (void)time_s;
  if (maps_.empty()) {
    maps_.assign(poses.size(), TopologicalMap(options_.node_spacing_m, options_.visibility_range_m));
  } else if (!parents.empty()) {
    std::vector<TopologicalMap> next;
    next.reserve(parents.size());
    for (int k : parents) next.push_back(maps_[size_t(k)]);
    maps_ = std::move(next);
  }
  const int64_t step = int64_t(history_.size());
  for (size_t i = 0; i < poses.size() && i < maps_.size(); ++i) {
    maps_[i].Update(poses[i].translation(), step,
                    [&](const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
                      return visible(int(i), a, b);
                    });
  }
  raw_.push_back(PoseCloudUncertainty(poses, log_weights));
  const size_t w = std::min(raw_.size(), size_t(options_.uncertainty_window));
  double sum = 0;
  for (size_t k = raw_.size() - w; k < raw_.size(); ++k) sum += raw_[k];
  history_.push_back(sum / double(w));
}

void ActiveLoopCloser::Start(const LoopOpportunity& o, const TopologicalMap& topo, double time_s) {
  Active a;
  a.record.entry_m = o.entry_m;
  a.record.start_s = time_s;
  a.record.h_start = uncertainty();
  const int64_t visit = topo.nodes()[size_t(o.entry)].last_visit_step;
  a.record.h_entry_last = history_[size_t(std::clamp<int64_t>(visit, 0, int64_t(history_.size()) - 1))];
  a.record.topo_m = o.topo_m;
  for (int i : topo.ShortestPath(o.entry, topo.current())) {
    a.path.push_back(topo.nodes()[size_t(i)].position_m);
  }
  a.record.path_nodes = int(a.path.size());
  active_ = std::move(a);
}

void ActiveLoopCloser::Stop(const Eigen::Vector2d& robot_m, double time_s, const char* reason) {
  active_->record.exit_m = robot_m;
  active_->record.end_s = time_s;
  active_->record.h_end = uncertainty();
  active_->record.reason = reason;
  records_.push_back(active_->record);
  active_.reset();
}

std::optional<Eigen::Vector2d> ActiveLoopCloser::Decide(int best, const ExplorationGrid& grid,
                                                        const Eigen::Vector2d& robot_m,
                                                        double time_s) {
  if (history_.empty() || best < 0 || size_t(best) >= maps_.size()) return std::nullopt;
  const double h = uncertainty();
  if (!active_) {
    const std::optional<LoopOpportunity> o =
        FindLoopOpportunity(maps_[size_t(best)], grid, robot_m, options_);
    if (!o) return std::nullopt;
    ++opportunities_;
    if (h <= options_.threshold_m2) return std::nullopt;
    Start(*o, maps_[size_t(best)], time_s);
  }
  Active& a = *active_;
  while ((a.path[a.next] - robot_m).norm() < options_.waypoint_reached_m) {
    if (a.next == 0 && a.record.entry_s == 0) a.record.entry_s = time_s;
    a.failures = 0;
    if (++a.next < a.path.size()) continue;
    if (++a.record.rounds >= options_.max_rounds) {
      Stop(robot_m, time_s, "max_rounds");
      return std::nullopt;
    }
    a.next = 0;  // round again: back to the entry point (near the loop's end)
    break;
  }
  // Algorithm 1's condition holds from the entry point on; on the way to it, only the threshold.
  const bool following = a.record.entry_s > 0;
  if (!ContinueLoopClosing(following ? options_.stop : LoopStopRule::kThreshold, h,
                           a.record.h_entry_last, options_.threshold_m2)) {
    Stop(robot_m, time_s, "uncertainty");
    return std::nullopt;
  }
  if (time_s - a.record.start_s > options_.max_duration_s) {
    Stop(robot_m, time_s, "max_duration");
    return std::nullopt;
  }
  return a.path[a.next];
}

void ActiveLoopCloser::ReportUnreachable(const Eigen::Vector2d& robot_m, double time_s) {
  if (!active_) return;
  if (++active_->failures >= 3) {
    Stop(robot_m, time_s, "unreachable");
    return;
  }
  active_->next = (active_->next + 1) % active_->path.size();
}

}  // namespace adit::exploration
