#include "backend/loop_closure/global_search.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <utility>

#include "backend/loop_closure/loop_closure_finder.h"
#include "backend/loop_closure/match_runner.h"

namespace adit::backend::loop_closure {

namespace {

// Where a proposal puts the new submap in the map frame.
core::Pose2 Implied(const MapSnapshot& estimate, const ConstraintProposal& p) {
  return estimate.submap_poses.at(p.constraint.from) * p.constraint.from_to;
}

}  // namespace

DescriptorCache::DescriptorCache(const LoopClosureOptions& options, LoopClosureStats* stats)
    : options_(options), stats_(*stats) {
  descriptor_options_ = options_.descriptor;
}

const SubmapDescriptor& DescriptorCache::DescriptorFor(const core::Submap& submap) {
  auto it = descriptors_.find(submap.id);
  if (it == descriptors_.end()) {
    it = descriptors_.emplace(submap.id, SubmapDescriptor::Compute(submap, descriptor_options_)).first;
    ++stats_.descriptors_built;
  }
  return it->second;
}

const SubmapDescriptor* DescriptorCache::Kept(const core::SubmapId& id) const {
  const auto it = descriptors_.find(id);
  return it != descriptors_.end() ? &it->second : nullptr;
}

SubmapDescriptor DescriptorCache::Compute(const core::Submap& submap) const {
  return SubmapDescriptor::Compute(submap, descriptor_options_);
}

void DescriptorCache::Keep(const core::SubmapId& id, SubmapDescriptor descriptor) {
  descriptors_.emplace(id, std::move(descriptor));
  ++stats_.descriptors_built;
}

void GlobalProposals::Propose(const ConstraintProposal& p) {
  if (std::find(proposed_.begin(), proposed_.end(), p.constraint.from) != proposed_.end()) return;
  proposed_.push_back(p.constraint.from);
  Add(p);
}

void GlobalProposals::Add(ConstraintProposal p) {
  out_.push_back(std::move(p));
  ++stats_.proposals;
  ++stats_.global_proposals;
}

GlobalSearch::GlobalSearch(const LoopClosureOptions& options, MatchRunner* runner,
                           DescriptorCache* descriptors, LoopClosureStats* stats)
    : options_(options), runner_(*runner), descriptors_(*descriptors), stats_(*stats) {}

std::vector<ConstraintProposal> GlobalSearch::Run(const core::Submap& new_submap,
                                                  const MatchPoints& new_points,
                                                  const MapSnapshot& estimate,
                                                  const ReachMap& reach,
                                                  const std::vector<ConstraintProposal>& local) {
  const auto t0 = std::chrono::steady_clock::now();
  ++stats_.global_searches;
  const std::vector<VerifiedAlignment> verified =
      Alignments(new_submap, new_points, estimate, reach, local, /*other_frames=*/false);
  std::vector<ConstraintProposal> out = Decide(new_submap, estimate, verified);
  stats_.seconds_global += SecondsSince(t0);
  return out;
}

std::vector<GlobalSearch::Hypothesis> GlobalSearch::Rank(const core::Submap& new_submap,
                                                         const SubmapDescriptor& query,
                                                         const MapSnapshot& estimate,
                                                         bool other_frames) {
  const core::SubmapId& new_id = new_submap.id;
  // Pre-selection by the ring key (rotation-invariant), then the full comparison.
  std::vector<std::pair<double, const core::Submap*>> ranked;
  for (const auto& [id, submap] : estimate.submaps) {
    if (submap == nullptr || id == new_id || !estimate.submap_poses.count(id)) continue;
    if (id.robot == new_id.robot &&
        (id.index >= new_id.index || new_id.index - id.index <= options_.candidates.always_match_previous)) {
      continue;
    }
    if (estimate.SameFrame(id.robot, new_id.robot) == other_frames) continue;
    const SubmapDescriptor& d = descriptors_.DescriptorFor(*submap);
    if (!d.valid()) continue;
    ranked.push_back({RingKeyDistance(d, query), submap.get()});
  }
  const size_t keep = std::min(ranked.size(), size_t(std::max(0, options_.global.preselect)));
  std::partial_sort(ranked.begin(), ranked.begin() + keep, ranked.end(),
                    [](const auto& a, const auto& b) {
                      return a.first < b.first || (a.first == b.first && a.second->id < b.second->id);
                    });
  ranked.resize(keep);
  std::vector<Hypothesis> hypotheses;
  const int separation = std::max(1, options_.descriptor.num_sectors / 6);  // 60°
  for (const auto& [distance, submap] : ranked) {
    for (const DescriptorAlignment& a :
         AlignDescriptors(descriptors_.DescriptorFor(*submap), query,
                          std::max(1, options_.global.alignments_per_candidate), separation)) {
      if (a.similarity >= options_.global.min_similarity) hypotheses.push_back({submap, a});
    }
  }
  std::sort(hypotheses.begin(), hypotheses.end(), [](const Hypothesis& a, const Hypothesis& b) {
    if (a.alignment.similarity != b.alignment.similarity) {
      return a.alignment.similarity > b.alignment.similarity;
    }
    if (a.from->id != b.from->id) return a.from->id < b.from->id;
    return a.alignment.from_to.theta() < b.alignment.from_to.theta();
  });
  if (int(hypotheses.size()) > options_.global.max_candidates) {
    hypotheses.resize(size_t(std::max(0, options_.global.max_candidates)));
  }
  return hypotheses;
}

bool GlobalSearch::ConsistentPoses(const core::Pose2& a, const core::Pose2& b) const {
  const core::Pose2 d = a.between(b);
  return d.translation().norm() <= options_.global.consistency_m &&
         std::abs(d.theta()) <= options_.global.consistency_rad;
}

bool GlobalSearch::Consistent(const MapSnapshot& estimate, const VerifiedAlignment& a,
                              const VerifiedAlignment& b) const {
  return estimate.ComponentOf(a.proposal.constraint.from.robot) ==
             estimate.ComponentOf(b.proposal.constraint.from.robot) &&
         ConsistentPoses(a.pose, b.pose);
}

std::vector<VerifiedAlignment> GlobalSearch::Alignments(
    const core::Submap& new_submap, const MatchPoints& new_points, const MapSnapshot& estimate,
    const ReachMap& reach, const std::vector<ConstraintProposal>& local, bool other_frames) {
  const core::SubmapId& new_id = new_submap.id;
  const SubmapDescriptor& query = descriptors_.DescriptorFor(new_submap);
  if (!query.valid()) return {};
  const std::vector<Hypothesis> hypotheses = Rank(new_submap, query, estimate, other_frames);
  // Loop closures of the local search (not the preceding submaps, which only restate the
  // chain), and below the verified alignments within the local search's reach.
  std::vector<core::Pose2> anchors;
  for (const ConstraintProposal& p : local) {
    const core::SubmapId& f = p.constraint.from;
    if (f.robot == new_id.robot && new_id.index - f.index <= options_.candidates.always_match_previous) continue;
    anchors.push_back(Implied(estimate, p));
  }
  // The alignments to verify, matched together, then taken in rank order.
  std::vector<MatchTask> tasks;
  std::vector<const LocalReach*> task_reach;  // the local search's reach for each (or null)
  VerificationTasks(hypotheses, new_submap, new_points, reach, other_frames, &tasks, &task_reach);
  runner_.RunMatches(&tasks);
  runner_.CommitMatches(tasks, tasks.size());
  std::vector<VerifiedAlignment> verified;
  for (size_t k = 0; k < tasks.size(); ++k) {
    if (!tasks[k].matched) continue;
    VerifiedAlignment v;
    v.proposal = tasks[k].proposal;
    v.pose = Implied(estimate, v.proposal);
    const LocalReach* r = task_reach[k];
    if (r != nullptr && r->Contains(v.proposal.constraint.from_to)) {
      // Within the local search's reach around the estimate: its business (its candidate
      // selection passed this one over); not a global proposal, but it tells where the new
      // submap is.
      anchors.push_back(v.pose);
      continue;
    }
    verified.push_back(std::move(v));
  }
  verified.erase(std::remove_if(verified.begin(), verified.end(),
                                [&](const VerifiedAlignment& v) {
                                  return std::any_of(anchors.begin(), anchors.end(),
                                                     [&](const core::Pose2& a) {
                                                       return !ConsistentPoses(a, v.pose);
                                                     });
                                }),
                 verified.end());
  std::stable_sort(verified.begin(), verified.end(),
                   [](const VerifiedAlignment& a, const VerifiedAlignment& b) {
                     return a.proposal.match_score > b.proposal.match_score;
                   });
  return verified;
}

void GlobalSearch::VerificationTasks(const std::vector<Hypothesis>& hypotheses,
                                     const core::Submap& new_submap, const MatchPoints& new_points,
                                     const ReachMap& reach, bool other_frames,
                                     std::vector<MatchTask>* tasks,
                                     std::vector<const LocalReach*>* task_reach) {
  // Verification: every alignment with the ordinary overlap threshold and a score that could
  // matter (a rival counts within the margin of a best one that passes global_min_score), so
  // that the alternatives to the best one are known; the best one must then pass the strict
  // thresholds. (The search is exact: a lower bound would find the same poses above it, only
  // slower.)
  const double verify_min_score = std::max(
      options_.verification.min_score, options_.global.min_score - options_.global.ambiguity_margin);
  for (const Hypothesis& h : hypotheses) {
    const auto r = reach.find(h.from->id);
    // The local search found this pair, or searched the window this guess falls in.
    if (r != reach.end() && (r->second.proposed ||
                             (r->second.attempted && r->second.Contains(h.alignment.from_to)))) {
      continue;
    }
    ++stats_.global_candidates;
    MatchTask& t = tasks->emplace_back();
    t.from = h.from;
    t.to = &new_submap;
    t.points = &new_points;
    t.guess = h.alignment.from_to;
    t.linear_window_m = options_.global.linear_window_m;
    t.angular_window_rad = options_.global.angular_window_rad;
    if (other_frames) {  // decided on the neighbourhood (join_search.h), not the pair
      t.min_score = options_.verification.min_score;
      t.min_overlap_mean = 0;
      t.min_overlap_fraction = 0;
    } else {
      t.min_score = verify_min_score;
      t.min_overlap_mean = options_.verification.min_overlap_mean;
      t.min_overlap_fraction = options_.verification.min_overlap_fraction;
    }
    task_reach->push_back(r != reach.end() ? &r->second : nullptr);
  }
}

std::vector<ConstraintProposal> GlobalSearch::Decide(
    const core::Submap& new_submap, const MapSnapshot& estimate,
    const std::vector<VerifiedAlignment>& verified) {
  GlobalProposals proposals(&stats_);
  const auto strict = [&](const VerifiedAlignment& v) {
    return v.proposal.match_score >= options_.global.min_score &&
           v.proposal.overlap_mean >= options_.global.min_overlap_mean;
  };
  if (verified.empty() || !strict(verified.front())) return proposals.Take();
  const VerifiedAlignment& best = verified.front();
  const bool ambiguous = std::any_of(verified.begin(), verified.end(), [&](const auto& v) {
    return !Consistent(estimate, best, v) &&
           v.proposal.match_score >= best.proposal.match_score - options_.global.ambiguity_margin;
  });
  if (ambiguous) {
    ++stats_.global_ambiguous;
  } else if (!Supported(new_submap, estimate, best.proposal)) {
    ++stats_.global_unsupported;
  } else {
    for (const VerifiedAlignment& v : verified) {
      if (strict(v) && Consistent(estimate, best, v)) proposals.Propose(v.proposal);
    }
  }
  return proposals.Take();
}

// One step per preceding submap: choose the old submap and the guess, then match. The serial
// search takes the steps in order and stops at the first that fails; here every step is
// prepared, all matches run together, and then only the steps up to the first failure are
// accounted: their descriptors (computed aside until then), cache accesses and counters.
struct GlobalSearch::SupportSteps {
  std::unordered_map<core::SubmapId, SubmapDescriptor> aside;  // descriptors not yet kept
  std::vector<std::vector<core::SubmapId>> step_descriptors;   // computed aside by each step
  std::vector<MatchPoints> points;
  std::vector<MatchTask> tasks;  // one per step that got as far as its match
};

bool GlobalSearch::Supported(const core::Submap& new_submap, const MapSnapshot& estimate,
                             const ConstraintProposal& hypothesis,
                             std::vector<ConstraintProposal>* matched) {
  const auto new_pose = estimate.submap_poses.find(new_submap.id);
  const auto from_pose = estimate.submap_poses.find(hypothesis.constraint.from);
  if (new_pose == estimate.submap_poses.end() || from_pose == estimate.submap_poses.end()) {
    return false;
  }
  const int num_steps = std::max(0, options_.global.support);
  SupportSteps steps;
  steps.points.reserve(size_t(num_steps));  // the tasks point into it
  for (int back = 1; back <= num_steps; ++back) {
    if (!PrepareSupportStep(new_submap, estimate, hypothesis, back, matched != nullptr, &steps)) {
      break;
    }
  }
  std::vector<MatchTask>& tasks = steps.tasks;
  runner_.RunMatches(&tasks);
  bool supported = true;
  size_t accounted = 0;  // matches the serial search would have run
  for (size_t step = 0; step < steps.step_descriptors.size(); ++step) {
    for (const core::SubmapId& id : steps.step_descriptors[step]) {
      descriptors_.Keep(id, std::move(steps.aside.at(id)));
    }
    if (step >= tasks.size() || !tasks[step].matched) {
      accounted = std::min(tasks.size(), step + 1);
      supported = false;
      if (matched == nullptr) break;  // else every step runs: all matches are wanted
      continue;
    }
    accounted = step + 1;
    if (matched != nullptr) matched->push_back(tasks[step].proposal);
  }
  if (matched != nullptr) accounted = tasks.size();
  runner_.CommitMatches(tasks, accounted);
  return supported;
}

const SubmapDescriptor& GlobalSearch::AsideDescriptor(const core::Submap& s,
                                                      SupportSteps* steps) const {
  if (const SubmapDescriptor* kept = descriptors_.Kept(s.id)) return *kept;
  auto [it, inserted] = steps->aside.try_emplace(s.id);
  if (inserted) {
    it->second = descriptors_.Compute(s);
    steps->step_descriptors.back().push_back(s.id);
  }
  return it->second;
}

bool GlobalSearch::PrepareSupportStep(const core::Submap& new_submap, const MapSnapshot& estimate,
                                      const ConstraintProposal& hypothesis, int back, bool joined,
                                      SupportSteps* steps) {
  steps->step_descriptors.emplace_back();
  const core::SubmapId& new_id = new_submap.id;
  const core::SubmapId& from_id = hypothesis.constraint.from;
  const core::Pose2& map_from_new = estimate.submap_poses.at(new_id);
  const core::Pose2& map_from_from = estimate.submap_poses.at(from_id);
  // The preceding submap, placed in `from`'s frame by the hypothesis and the chain (accurate
  // over a few submaps, however drifted the estimate is as a whole).
  const core::SubmapId prev_id{new_id.robot, new_id.index - back};
  const auto prev_it = estimate.submaps.find(prev_id);
  const auto prev_pose = estimate.submap_poses.find(prev_id);
  if (prev_it == estimate.submaps.end() || prev_it->second == nullptr ||
      prev_pose == estimate.submap_poses.end()) {
    return false;
  }
  const core::Submap& prev = *prev_it->second;
  const core::Pose2 from_prev =
      hypothesis.constraint.from_to * map_from_new.between(prev_pose->second);
  const Eigen::Vector2d prev_center = from_prev * AsideDescriptor(prev, steps).center();
  // Against the old submap near `from` (its own chain) nearest to where it falls.
  const core::Submap* best = nullptr;
  core::Pose2 best_guess;
  double best_distance = 1e18;
  for (int64_t index = from_id.index - 2; index <= from_id.index + 2; ++index) {
    const core::SubmapId id{from_id.robot, index};
    if (id.robot == prev_id.robot && prev_id.index - id.index <= options_.candidates.always_match_previous) {
      continue;  // not an old submap for `prev`
    }
    const auto it = estimate.submaps.find(id);
    const auto pose = estimate.submap_poses.find(id);
    if (it == estimate.submaps.end() || it->second == nullptr || pose == estimate.submap_poses.end()) {
      continue;
    }
    const core::Pose2 from_old = map_from_from.between(pose->second);
    const double distance =
        (from_old * AsideDescriptor(*it->second, steps).center() - prev_center).norm();
    if (distance < best_distance) {
      best_distance = distance;
      best = it->second.get();
      best_guess = from_old.between(from_prev);
    }
  }
  if (best == nullptr) return false;
  MatchTask& t = steps->tasks.emplace_back();
  t.from = best;
  t.to = &prev;
  t.points = &steps->points.emplace_back(runner_.PointsFor(prev));
  t.guess = best_guess;
  t.linear_window_m = options_.windows.previous_linear_m;
  t.angular_window_rad = options_.windows.previous_angular_rad;
  t.min_score = options_.verification.min_score;
  // A join's (its neighbourhood already checked, map_agreement.h): the overlap mean of blurred
  // maps is low for true pairs (aces); the fraction still applies.
  t.min_overlap_mean = joined ? 0.0 : options_.verification.min_overlap_mean;
  t.min_overlap_fraction = options_.verification.min_overlap_fraction;
  return true;
}

}  // namespace adit::backend::loop_closure
