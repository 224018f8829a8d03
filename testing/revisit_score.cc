#include "testing/revisit_score.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <optional>
#include <set>

namespace adit::bench {

namespace {

using backend::ConstraintStatus;
using backend::ConstraintType;
using backend::MapSnapshot;
using core::SubmapId;
using core::TimedPose2;

// Poses sorted by time, looked up by the nearest time within a tolerance.
class ByTime {
 public:
  ByTime(const std::vector<TimedPose2>& poses, double tolerance_s)
      : poses_(poses), tolerance_s_(tolerance_s) {
    std::sort(poses_.begin(), poses_.end(),
              [](const TimedPose2& a, const TimedPose2& b) { return a.time_s < b.time_s; });
    path_.resize(poses_.size(), 0.0);
    for (size_t i = 1; i < poses_.size(); ++i) {
      path_[i] = path_[i - 1] + (poses_[i].pose.translation() - poses_[i - 1].pose.translation()).norm();
    }
  }
  // Index of the pose nearest to t, if within the tolerance.
  std::optional<size_t> Find(double t) const {
    const auto it = std::lower_bound(poses_.begin(), poses_.end(), t,
                                     [](const TimedPose2& p, double v) { return p.time_s < v; });
    std::optional<size_t> best;
    double best_dt = tolerance_s_;
    for (auto c : {it, it == poses_.begin() ? it : it - 1}) {
      if (c == poses_.end()) continue;
      const double dt = std::abs(c->time_s - t);
      if (dt <= best_dt) {
        best_dt = dt;
        best = size_t(c - poses_.begin());
      }
    }
    return best;
  }
  const core::Pose2& pose(size_t i) const { return poses_[i].pose; }
  double path(size_t i) const { return path_[i]; }

 private:
  std::vector<TimedPose2> poses_;
  std::vector<double> path_;  // travelled up to each pose
  double tolerance_s_;
};

struct SubmapTruth {
  Eigen::Vector2d center = Eigen::Vector2d::Zero();
  core::Pose2 pose;  // true map_from_submap
  double path_first = 0, path_last = 0;
};

// Per submap with every scan matched: its true centre, pose and path at its first / last scan.
std::map<SubmapId, SubmapTruth> TruthPerSubmap(const MapSnapshot& snapshot, const ByTime& truth) {
  std::map<SubmapId, SubmapTruth> out;
  for (const auto& [id, submap] : snapshot.submaps) {
    if (submap == nullptr || submap->scan_poses.empty()) continue;
    SubmapTruth t;
    double first_t = 1e300, last_t = -1e300;
    bool complete = true;
    for (const TimedPose2& s : submap->scan_poses) {
      const auto i = truth.Find(s.time_s);
      if (!i) {
        complete = false;
        break;
      }
      t.center += truth.pose(*i).translation();
      if (s.time_s < first_t) {
        first_t = s.time_s;
        t.path_first = truth.path(*i);
        t.pose = truth.pose(*i) * s.pose.inverse();
      }
      if (s.time_s > last_t) {
        last_t = s.time_s;
        t.path_last = truth.path(*i);
      }
    }
    if (!complete) continue;
    t.center /= double(submap->scan_poses.size());
    out[id] = t;
  }
  return out;
}

}  // namespace

std::vector<RevisitPair> RevisitsFromTruth(const MapSnapshot& snapshot,
                                           const std::vector<TimedPose2>& truth,
                                           const RevisitOptions& options) {
  const ByTime by_time(truth, options.time_tolerance_s);
  const std::map<SubmapId, SubmapTruth> t = TruthPerSubmap(snapshot, by_time);
  std::vector<RevisitPair> out;
  for (const auto& [later, tl] : t) {
    for (const auto& [earlier, te] : t) {
      if (earlier.robot != later.robot || earlier.index >= later.index) continue;
      if (tl.path_first - te.path_last < options.min_path_m) continue;
      if ((tl.center - te.center).norm() <= options.near_m) out.push_back({earlier, later});
    }
  }
  return out;
}

std::vector<RevisitPair> RevisitsFromRelations(const MapSnapshot& snapshot,
                                               const std::vector<core::Relation>& relations,
                                               const std::vector<TimedPose2>& trajectory,
                                               const RevisitOptions& options) {
  const ByTime path(trajectory, options.time_tolerance_s);
  std::vector<std::pair<double, SubmapId>> owner;  // scan time → owning submap
  for (const auto& [id, submap] : snapshot.submaps) {
    if (submap == nullptr) continue;
    for (const TimedPose2& s : submap->scan_poses) owner.push_back({s.time_s, id});
  }
  std::sort(owner.begin(), owner.end());
  const auto owner_of = [&](double t) -> std::optional<SubmapId> {
    const auto it = std::lower_bound(owner.begin(), owner.end(), t,
                                     [](const auto& o, double v) { return o.first < v; });
    for (auto c : {it, it == owner.begin() ? it : it - 1}) {
      if (c != owner.end() && std::abs(c->first - t) <= options.time_tolerance_s) return c->second;
    }
    return std::nullopt;
  };
  std::set<std::pair<SubmapId, SubmapId>> seen;
  std::vector<RevisitPair> out;
  for (const core::Relation& r : relations) {
    if (r.delta.translation().norm() > options.near_m) continue;
    const auto a = path.Find(std::min(r.t1_s, r.t2_s)), b = path.Find(std::max(r.t1_s, r.t2_s));
    if (!a || !b || path.path(*b) - path.path(*a) < options.min_path_m) continue;
    const auto sa = owner_of(std::min(r.t1_s, r.t2_s)), sb = owner_of(std::max(r.t1_s, r.t2_s));
    if (!sa || !sb || sa->robot != sb->robot || sa->index >= sb->index) continue;
    if (seen.insert({*sa, *sb}).second) out.push_back({*sa, *sb});
  }
  return out;
}

RevisitScore ScoreRevisits(const MapSnapshot& snapshot, const std::vector<RevisitPair>& pairs,
                           const std::vector<TimedPose2>& truth, const RevisitOptions& options) {
  RevisitScore score;
  std::set<std::pair<SubmapId, SubmapId>> closures;  // active loop closures, both orders
  for (const backend::Constraint& c : snapshot.constraints) {
    if (c.type != ConstraintType::kLoopClosure) continue;
    if (c.status == ConstraintStatus::kRejected) ++score.rejected_loop_closures;
    if (c.status != ConstraintStatus::kActive) continue;
    ++score.loop_closures;
    closures.insert({c.from, c.to});
    closures.insert({c.to, c.from});
  }
  std::map<SubmapId, Revisit> by_later;
  for (const RevisitPair& p : pairs) {
    Revisit& r = by_later[p.later];
    r.later = p.later;
    if (std::find(r.earlier.begin(), r.earlier.end(), p.earlier) == r.earlier.end()) {
      r.earlier.push_back(p.earlier);
    }
  }
  for (auto& [later, r] : by_later) {
    for (int dl = -options.later_neighbours; dl <= options.later_neighbours && !r.closed; ++dl) {
      for (const SubmapId& e : r.earlier) {
        for (int de = -options.earlier_neighbours; de <= options.earlier_neighbours; ++de) {
          if (closures.count({SubmapId{later.robot, later.index + dl}, SubmapId{e.robot, e.index + de}})) {
            r.closed = true;
          }
        }
      }
    }
    score.closed += r.closed;
    score.revisits.push_back(r);
  }
  // Events: runs of revisits with index gaps <= 2.
  for (size_t i = 0; i < score.revisits.size();) {
    size_t j = i;
    bool closed = score.revisits[i].closed;
    while (j + 1 < score.revisits.size() &&
           score.revisits[j + 1].later.robot == score.revisits[j].later.robot &&
           score.revisits[j + 1].later.index - score.revisits[j].later.index <= 2) {
      ++j;
      closed = closed || score.revisits[j].closed;
    }
    ++score.events;
    score.events_closed += closed;
    i = j + 1;
  }
  if (!truth.empty()) {
    const ByTime by_time(truth, options.time_tolerance_s);
    const std::map<SubmapId, SubmapTruth> t = TruthPerSubmap(snapshot, by_time);
    score.wrong_loop_closures = 0;
    for (const backend::Constraint& c : snapshot.constraints) {
      if (c.type != ConstraintType::kLoopClosure || c.status != ConstraintStatus::kActive) continue;
      const auto f = t.find(c.from), to = t.find(c.to);
      if (f == t.end() || to == t.end()) continue;
      const core::Pose2 e = f->second.pose.between(to->second.pose).between(c.from_to);
      if (e.translation().norm() > options.wrong_m ||
          std::abs(e.theta()) * 180.0 / M_PI > options.wrong_deg) {
        ++score.wrong_loop_closures;
      }
    }
  }
  return score;
}

}  // namespace adit::bench
