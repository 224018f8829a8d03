#include "frontend/exploration/frontier_explorer.h"

#include <cmath>
#include <cstdlib>
#include <tuple>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace adit::exploration {

const char* ToString(StopReason reason) {
  switch (reason) {
    case StopReason::kNone:
      return "";
    case StopReason::kNoFrontiers:
      return "no_frontiers";
    case StopReason::kUnreachable:
      return "unreachable";
    case StopReason::kReturnedHome:
      return "returned_home";
  }
  return "";
}

absl::Status ExplorerOptions::Validate() const {
  if (absl::Status s = frontiers.Validate(); !s.ok()) return s;
  auto bad = [](const char* name, const std::string& range, double v) {
    return absl::InvalidArgumentError(absl::StrCat(name, ": must be in ", range, ", got ", v));
  };
  if (!(switch_margin >= 0 && switch_margin <= 10))
    return bad("switch_margin", "[0, 10]", switch_margin);
  if (!(switch_margin_m2 >= 0 && switch_margin_m2 <= 1e4))
    return bad("switch_margin_m2", "[0, 1e4] m²", switch_margin_m2);
  if (!(goal_reached_m > 0 && goal_reached_m <= 10))
    return bad("goal_reached_m", "(0, 10] m", goal_reached_m);
  if (!(no_progress_s > 0 && no_progress_s <= 1e5))
    return bad("no_progress_s", "(0, 1e5] s", no_progress_s);
  if (!(progress_m > 0 && progress_m <= 100)) return bad("progress_m", "(0, 100] m", progress_m);
  if (!(same_goal_m > 0 && same_goal_m <= 20)) return bad("same_goal_m", "(0, 20] m", same_goal_m);
  if (!(retry_changed_m2 > 0 && retry_changed_m2 <= 1e4))
    return bad("retry_changed_m2", "(0, 1e4] m²", retry_changed_m2);
  if (!(max_retries >= 0 && max_retries <= 100)) return bad("max_retries", "[0, 100]", max_retries);
  if (!(missing_grace >= 0 && missing_grace <= 100))
    return bad("missing_grace", "[0, 100]", missing_grace);
  return absl::OkStatus();
}

FrontierExplorer::FrontierExplorer(const ExplorerOptions& options) : options_(options) {}

std::pair<int64_t, int64_t> FrontierExplorer::CellsAround(const ExplorationGrid& grid,
                                                          const Eigen::Vector2d& p_m) const {
  const Eigen::Array2i c = grid.CellOf(p_m);
  const int r =
      std::max(1, int(std::lround(options_.frontiers.sensor_range_m / grid.resolution_m())));
  std::pair<int64_t, int64_t> counts{0, 0};
  for (int y = c.y() - r; y <= c.y() + r; ++y) {
    for (int x = c.x() - r; x <= c.x() + r; ++x) {
      const CellState s = grid.At(x, y);
      counts.first += s == CellState::kFree;
      counts.second += s == CellState::kOccupied;
    }
  }
  return counts;
}

void FrontierExplorer::Blacklist(const ExplorationGrid& grid, const Eigen::Vector2d& goal_m,
                                 const char* reason, double time_s) {
  BlacklistEntry* entry = nullptr;
  for (BlacklistEntry& e : blacklist_) {
    if ((e.goal_m - goal_m).norm() <= options_.same_goal_m) entry = &e;
  }
  if (entry == nullptr) entry = &blacklist_.emplace_back();
  entry->goal_m = goal_m;
  entry->reason = reason;
  entry->time_s = time_s;
  std::tie(entry->free_cells, entry->occupied_cells) = CellsAround(grid, goal_m);
  entry->active = true;
  if (current_ && !current_->home &&
      (current_->position_m - goal_m).norm() <= options_.same_goal_m) {
    current_.reset();
  }
}

// Blacklisted now; an entry whose surroundings changed enough is released to be tried again. A
// `reached` goal only once the robot is more than sensor_range_m away: what changes while it
// still stands there and turns is what it sees from there, and that did not show the frontier's
// unknown (retrying it then only sends the robot back to the same spot, again and again).
bool FrontierExplorer::Blacklisted(const ExplorationGrid& grid, const Eigen::Vector2d& goal_m,
                                   const Eigen::Vector2d& robot_m) {
  const double cell_m2 = grid.resolution_m() * grid.resolution_m();
  bool listed = false;
  for (BlacklistEntry& e : blacklist_) {
    if (!e.active || (e.goal_m - goal_m).norm() > options_.same_goal_m) continue;
    if (e.reason == "reached" &&
        (robot_m - e.goal_m).norm() <= options_.frontiers.sensor_range_m) {
      listed = true;
      continue;
    }
    const auto [free, occupied] = CellsAround(grid, e.goal_m);
    const int64_t changed = std::abs(free - e.free_cells) + std::abs(occupied - e.occupied_cells);
    if (double(changed) * cell_m2 >= options_.retry_changed_m2) {
      e.active = false;  // the map around it changed: try again
      ++e.retries;
      continue;
    }
    listed = true;
  }
  return listed;
}

void FrontierExplorer::ReportUnreachable(const ExplorationGrid& grid, double time_s) {
  if (current_ && !current_->home) Blacklist(grid, current_->position_m, "unreachable", time_s);
}

ExplorerDecision FrontierExplorer::Done(FrontierSearch search) {
  ExplorerDecision d;
  bool planner_refused = false;
  for (const Frontier& f : search.frontiers) {
    if (!f.reachable) continue;
    for (const BlacklistEntry& e : blacklist_) {
      if (e.active && e.reason == "unreachable" &&
          (e.goal_m - f.goal_m).norm() <= options_.same_goal_m) {
        planner_refused = true;
      }
    }
  }
  d.stop = planner_refused ? StopReason::kUnreachable : StopReason::kNoFrontiers;
  d.search = std::move(search);
  current_.reset();
  return d;
}

ExplorerDecision FrontierExplorer::Decide(const ExplorationGrid& grid,
                                          const Eigen::Vector2d& robot_m, double time_s) {
  ExplorerDecision d;
  d.search = FindFrontiers(grid, robot_m, options_.frontiers);
  if (home_) {
    if ((robot_m - *home_).norm() <= options_.goal_reached_m) {
      d.stop = StopReason::kReturnedHome;
      current_.reset();
      return d;
    }
    d.switched = !current_ || !current_->home;
    current_ = ExplorationGoal{*home_, 0.0, true, {}, "home: asked to return"};
    d.goal = current_;
    return d;
  }
  // The current goal: still a frontier there? reached? progressing?
  if (current_) {
    const Frontier* same = nullptr;
    for (const Frontier& f : d.search.frontiers) {
      if (f.reachable && (f.goal_m - current_->position_m).norm() <= options_.same_goal_m) {
        same = &f;
        break;
      }
    }
    if (same == nullptr && ++missing_ > options_.missing_grace) {
      current_.reset();  // explored (or cut off): choose anew
    } else if (same == nullptr) {
      // Gone from one map update: often the map flickering (a frontier below min_cells for a
      // moment, a path closed by a passing cell); keep driving to it for missing_grace decisions.
      d.goal = current_;
      return d;
    } else if (arrived_s_ || (robot_m - current_->position_m).norm() <= options_.goal_reached_m) {
      if (!arrived_s_) arrived_s_ = time_s;
      if (time_s - *arrived_s_ >= options_.reached_dwell_s) {
        Blacklist(grid, current_->position_m, "reached", time_s);
      }
    } else {
      missing_ = 0;
      arrived_s_.reset();
      current_->frontier = *same;
      current_->position_m = same->goal_m;
      if (same->path_cost_m < best_cost_m_ - options_.progress_m) {
        best_cost_m_ = same->path_cost_m;
        progress_time_s_ = time_s;
      } else if (time_s - progress_time_s_ > options_.no_progress_s) {
        Blacklist(grid, current_->position_m, "no_progress", time_s);
      }
    }
  }
  // The best frontier that is reachable and not blacklisted; before giving up, the goals
  // blacklisted for lack of progress are tried again (up to max_retries each).
  const Frontier* best = nullptr;
  for (int pass = 0; pass < 2 && best == nullptr; ++pass) {
    for (const Frontier& f : d.search.frontiers) {
      if (f.reachable && !Blacklisted(grid, f.goal_m, robot_m)) {
        best = &f;
        break;
      }
    }
    if (best != nullptr || pass == 1) break;
    bool released = false;
    for (BlacklistEntry& e : blacklist_) {
      if (e.active && e.reason == "no_progress" && e.retries < options_.max_retries) {
        e.active = false;
        ++e.retries;
        released = true;
      }
    }
    if (!released) break;
  }
  if (best == nullptr) return Done(std::move(d.search));
  const bool same_as_current =
      current_ && (best->goal_m - current_->position_m).norm() <= options_.same_goal_m;
  if (current_ && !same_as_current) {
    const double u = current_->frontier.utility;
    const double needed =
        u + std::max(options_.switch_margin * std::abs(u), options_.switch_margin_m2);
    if (best->utility <= needed) {  // not worth switching
      d.goal = current_;
      return d;
    }
  }
  if (!current_ || !same_as_current) {
    arrived_s_.reset();
    missing_ = 0;
    current_ = ExplorationGoal{
        best->goal_m, best->facing_rad, false, *best,
        absl::StrFormat("frontier: gain %.1f m², path %.1f m", best->gain_m2, best->path_cost_m)};
    best_cost_m_ = best->path_cost_m;
    progress_time_s_ = time_s;
    d.switched = true;
    ++switches_;
  }
  d.goal = current_;
  return d;
}

}  // namespace adit::exploration
