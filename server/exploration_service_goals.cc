#include "server/exploration_service_goals.h"

#include <algorithm>
#include <cmath>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace adit::server {

absl::Status GoalAssignerOptions::Validate() const {
  auto bad = [](const char* name, const char* range, double v) {
    return absl::InvalidArgumentError(absl::StrCat(name, ": must be in ", range, ", got ", v));
  };
  if (!(beta_m2_per_m >= 0 && beta_m2_per_m <= 1e3)) {
    return bad("beta_m2_per_m", "[0, 1e3]", beta_m2_per_m);
  }
  if (!(discount_radius_m > 0 && discount_radius_m <= 100)) {
    return bad("discount_radius_m", "(0, 100] m", discount_radius_m);
  }
  if (!(same_goal_m > 0 && same_goal_m <= 20)) return bad("same_goal_m", "(0, 20] m", same_goal_m);
  if (!(cover_m >= 0 && cover_m <= 100)) return bad("cover_m", "[0, 100] m", cover_m);
  if (!(goal_lease_s > 0 && goal_lease_s <= 86400)) {
    return bad("goal_lease_s", "(0, 86400] s", goal_lease_s);
  }
  if (!(route_candidates >= 1 && route_candidates <= 50)) {
    return bad("route_candidates", "[1, 50]", route_candidates);
  }
  return absl::OkStatus();
}

GoalAssigner::GoalAssigner(const GoalAssignerOptions& options, std::function<double()> now_s)
    : options_(options), now_s_(std::move(now_s)) {}

std::vector<int32_t> GoalAssigner::Expire() {
  const double now = now_s_();
  std::vector<int32_t> freed;
  for (auto it = held_.begin(); it != held_.end();) {
    if (now - it->second.last_asked_s > options_.goal_lease_s) {
      freed.push_back(it->first);
      it = held_.erase(it);
    } else {
      ++it;
    }
  }
  return freed;
}

std::string GoalAssigner::Withdraw(int32_t robot, int32_t component) {
  const double now = now_s_();
  auto it = held_.find(robot);
  if (it == held_.end()) return "";
  HeldGoal& mine = it->second;
  mine.last_asked_s = now;
  std::string why;
  if (mine.component != component) {
    why = absl::StrFormat(
        "withdrawn: the robot's component changed from %d to %d (a join); goals are given anew on "
        "the joint map",
        mine.component, component);
    blacklist_.erase(robot);  // in the old map frame
  } else {
    for (const auto& [other, held] : held_) {
      if (other == robot || held.component != component) continue;
      const double d = (held.candidate.goal_m - mine.candidate.goal_m).norm();
      const bool earlier = held.given_s < mine.given_s ||
                           (held.given_s == mine.given_s && other < robot);
      if (d < options_.cover_m && earlier) {
        why = absl::StrFormat("withdrawn: robot %d's goal, given earlier, is %.2f m from it", other,
                              d);
        break;
      }
    }
  }
  if (!why.empty()) held_.erase(it);
  return why;
}

std::optional<HeldGoal> GoalAssigner::Keep(int32_t robot,
                                           const std::vector<GoalCandidate>& candidates) {
  auto it = held_.find(robot);
  if (it == held_.end()) return std::nullopt;
  const GoalCandidate* nearest = nullptr;
  double best = options_.same_goal_m;
  for (const GoalCandidate& c : candidates) {
    const double d = (c.goal_m - it->second.candidate.goal_m).norm();
    if (d <= best) best = d, nearest = &c;
  }
  if (nearest == nullptr) {  // explored: the frontier is gone
    held_.erase(it);
    return std::nullopt;
  }
  // The frontier moves a little as the map grows: follow it.
  it->second.candidate = *nearest;
  return it->second;
}

bool GoalAssigner::IsBlacklisted(int32_t robot, const Eigen::Vector2d& goal_m) const {
  const auto it = blacklist_.find(robot);
  if (it == blacklist_.end()) return false;
  return std::any_of(it->second.begin(), it->second.end(), [&](const Eigen::Vector2d& g) {
    return (g - goal_m).norm() <= options_.same_goal_m;
  });
}

std::vector<ScoredCandidate> GoalAssigner::Rank(int32_t robot, int32_t component,
                                                const std::vector<GoalCandidate>& candidates) const {
  std::vector<const HeldGoal*> others;
  for (const auto& [other, held] : held_) {
    if (other != robot && held.component == component) others.push_back(&held);
  }
  std::vector<ScoredCandidate> out;
  for (const GoalCandidate& c : candidates) {
    if (!std::isfinite(c.path_cost_m) || IsBlacklisted(robot, c.goal_m)) continue;
    ScoredCandidate scored{c, 1.0, 0.0};
    bool taken = false;
    for (const HeldGoal* held : others) {
      const double d = (held->candidate.goal_m - c.goal_m).norm();
      if (d <= options_.same_goal_m) taken = true;
      scored.discount *= 1.0 - std::max(0.0, 1.0 - d / options_.discount_radius_m);
    }
    if (taken) continue;
    out.push_back(Rescore(scored, c.path_cost_m));
  }
  std::stable_sort(out.begin(), out.end(), [](const ScoredCandidate& a, const ScoredCandidate& b) {
    return a.utility > b.utility;
  });
  return out;
}

ScoredCandidate GoalAssigner::Rescore(const ScoredCandidate& scored, double path_cost) const {
  ScoredCandidate out = scored;
  out.candidate.path_cost_m = path_cost;
  out.utility = out.discount * out.candidate.gain_m2 - options_.beta_m2_per_m * path_cost;
  return out;
}

void GoalAssigner::Assign(int32_t robot, int32_t component, const ScoredCandidate& chosen) {
  const double now = now_s_();
  held_[robot] = HeldGoal{robot, component, chosen.candidate, chosen.utility, now, now};
}

void GoalAssigner::Blacklist(int32_t robot, const Eigen::Vector2d& goal_m) {
  blacklist_[robot].push_back(goal_m);
  auto it = held_.find(robot);
  if (it != held_.end() && (it->second.candidate.goal_m - goal_m).norm() <= options_.same_goal_m) {
    held_.erase(it);
  }
}

std::optional<HeldGoal> GoalAssigner::HeldBy(int32_t robot) const {
  const auto it = held_.find(robot);
  if (it == held_.end()) return std::nullopt;
  return it->second;
}

}  // namespace adit::server
