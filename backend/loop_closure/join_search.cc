#include "backend/loop_closure/join_search.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>
#include <utility>

#include "backend/loop_closure/global_search.h"
#include "backend/loop_closure/join_evidence.h"
#include "backend/loop_closure/loop_closure_finder.h"
#include "backend/loop_closure/match_runner.h"
#include "core/matching/point_cloud_filter.h"

namespace adit::backend {

bool JoinAlignmentPasses(const LoopClosureOptions& o, double score, const MapAgreement& a) {
  if (score < o.join.min_score) return false;
  const bool clean = a.known_fraction() >= o.join.min_known_fraction &&
                     a.contradicted_fraction() <= o.join.max_contradicted;
  const bool sharp = a.known_fraction() >= o.join.sharp_min_known_fraction &&
                     a.contradicted_fraction() <= o.join.sharp_max_contradicted &&
                     a.mean() >= o.join.sharp_min_mean;
  return clean || sharp;
}

}  // namespace adit::backend

namespace adit::backend::loop_closure {

JoinSearch::JoinSearch(const LoopClosureOptions& options, GlobalSearch* global,
                       DescriptorCache* descriptors, LoopClosureStats* stats)
    : options_(options), global_(*global), descriptors_(*descriptors), stats_(*stats) {}

bool JoinSearch::Due(const core::SubmapId& new_id, const MapSnapshot& estimate) const {
  // Robots of other components (unrelated frames, unknown relative start): only the global
  // search can place the new submap among their submaps; it runs more often, since joining
  // needs a consistent pair of matches (backend/data_association/data_association.h, joins).
  bool others_apart = false;
  for (auto it = estimate.submaps.begin(); it != estimate.submaps.end() && !others_apart;
       it = estimate.submaps.lower_bound(core::SubmapId{it->first.robot + 1, 0})) {
    others_apart = !estimate.SameFrame(it->first.robot, new_id.robot);
  }
  return others_apart && options_.join.every > 0 &&
         new_id.index % options_.join.every == 0 && new_id.index >= options_.global.support;
}

std::vector<ConstraintProposal> JoinSearch::Run(const core::Submap& new_submap,
                                                const MatchPoints& new_points,
                                                const MapSnapshot& estimate) {
  const auto t0 = std::chrono::steady_clock::now();
  ++stats_.join_searches;
  std::vector<VerifiedAlignment> verified =
      global_.Alignments(new_submap, new_points, estimate, {}, {}, /*other_frames=*/true);
  // The alignments whose neighbourhood lies on the other map (see the header).
  const std::vector<VerifiedAlignment> passing =
      Passing(new_submap, new_points, estimate, &verified);
  GlobalProposals proposals(&stats_);
  if (!passing.empty()) {
    const VerifiedAlignment& best = passing.front();  // by score (verified is sorted)
    const bool ambiguous = std::any_of(passing.begin(), passing.end(), [&](const auto& v) {
      return !global_.Consistent(estimate, best, v);
    });
    if (ambiguous) {
      ++stats_.global_ambiguous;
    } else {
      Pending match{best.proposal, {}};
      for (const VerifiedAlignment& v : passing) {
        const bool seen = std::any_of(match.proposals.begin(), match.proposals.end(), [&](const auto& p) {
          return p.constraint.from == v.proposal.constraint.from;
        });
        if (!seen) match.proposals.push_back(v.proposal);
      }
      // The preceding submaps matched against the other map where the best alignment and the
      // chain put them (small windows): independent scans of the same stretch, so the join's
      // partner (data_association.h) when they match. Proposed as well.
      global_.Supported(new_submap, estimate, best.proposal, &match.proposals);
      if (options_.join.min_matches <= 1) {
        for (ConstraintProposal& p : match.proposals) proposals.Add(std::move(p));
      } else {
        ++stats_.join_pending;
        pending_.push_back(std::move(match));
        for (ConstraintProposal& p : Corroborated(estimate, best.proposal.constraint)) {
          proposals.Add(std::move(p));
        }
      }
    }
  }
  stats_.seconds_global += SecondsSince(t0);
  return proposals.Take();
}

namespace {

// Path length along each robot's submaps up to each index, in the estimate (lazily per robot).
class PathLengths {
 public:
  explicit PathLengths(const MapSnapshot& estimate) : estimate_(estimate) {}
  // Between two submaps of one component: along the path for one robot, in the plane for two.
  double Between(const core::SubmapId& a, const core::SubmapId& b) {
    if (a.robot != b.robot) {
      return (estimate_.submap_poses.at(a).translation() - estimate_.submap_poses.at(b).translation()).norm();
    }
    const std::vector<double>& cum = Of(a.robot);
    const auto at = [&](int64_t i) { return cum[size_t(std::clamp<int64_t>(i, 0, int64_t(cum.size()) - 1))]; };
    return std::abs(at(a.index) - at(b.index));
  }

 private:
  const std::vector<double>& Of(int32_t robot) {
    auto [it, added] = cum_.try_emplace(robot);
    if (!added) return it->second;
    const core::Pose2* last = nullptr;
    for (auto p = estimate_.submap_poses.lower_bound(core::SubmapId{robot, 0});
         p != estimate_.submap_poses.end() && p->first.robot == robot; ++p) {
      const double step = last == nullptr ? 0 : (p->second.translation() - last->translation()).norm();
      it->second.resize(size_t(p->first.index) + 1, it->second.empty() ? 0 : it->second.back());
      it->second.back() += step;
      last = &p->second;
    }
    if (it->second.empty()) it->second.push_back(0);
    return it->second;
  }
  const MapSnapshot& estimate_;
  std::map<int32_t, std::vector<double>> cum_;
};

}  // namespace

std::vector<ConstraintProposal> JoinSearch::Corroborated(const MapSnapshot& estimate,
                                                         const Constraint& trigger) {
  const int a_component = estimate.ComponentOf(trigger.from.robot);
  const int b_component = estimate.ComponentOf(trigger.to.robot);
  // The pending matches between the two components, oriented from A to B; the others stay,
  // but those now within one component (joined since) or without their submaps are dropped.
  struct Oriented {
    size_t index;
    core::SubmapId a, b;
    JoinMatch match;
    double score;
  };
  std::vector<Oriented> between;
  std::vector<Pending> kept;
  for (size_t i = 0; i < pending_.size(); ++i) {
    const Constraint& c = pending_[i].best.constraint;
    const auto from_pose = estimate.submap_poses.find(c.from);
    const auto to_pose = estimate.submap_poses.find(c.to);
    const int from_component = estimate.ComponentOf(c.from.robot);
    const int to_component = estimate.ComponentOf(c.to.robot);
    if (from_pose == estimate.submap_poses.end() || to_pose == estimate.submap_poses.end() ||
        from_component == to_component) {
      continue;
    }
    kept.push_back(std::move(pending_[i]));
    const bool forward = from_component == a_component && to_component == b_component;
    const bool backward = from_component == b_component && to_component == a_component;
    if (!forward && !backward) continue;
    Oriented o{kept.size() - 1, forward ? c.from : c.to, forward ? c.to : c.from, {}, kept.back().best.match_score};
    o.match = OrientedJoinMatch(c, o.a.robot, estimate.submap_poses.at(o.a));
    between.push_back(o);
  }
  pending_ = std::move(kept);
  // Bounded: the oldest of the pair dropped.
  const size_t max_pending = size_t(std::max(1, options_.join.max_pending));
  if (between.size() > max_pending) {
    const size_t drop = between.size() - max_pending;
    std::vector<bool> dropped(pending_.size(), false);
    for (size_t i = 0; i < drop; ++i) dropped[between[i].index] = true;
    between.erase(between.begin(), between.begin() + std::ptrdiff_t(drop));
    std::vector<Pending> rest;
    std::vector<size_t> remap(pending_.size());
    for (size_t i = 0; i < pending_.size(); ++i) {
      remap[i] = rest.size();
      if (!dropped[i]) rest.push_back(std::move(pending_[i]));
    }
    pending_ = std::move(rest);
    for (Oriented& o : between) o.index = remap[o.index];
  }
  // The consistency graph and its maximum clique.
  PathLengths paths(estimate);
  const size_t n = between.size();
  std::vector<std::vector<bool>> adjacent(n, std::vector<bool>(n, false));
  for (size_t i = 0; i < n; ++i) {
    for (size_t j = i + 1; j < n; ++j) {
      const JoinChain chain_a{estimate.submap_poses.at(between[i].a).between(estimate.submap_poses.at(between[j].a)),
                              paths.Between(between[i].a, between[j].a)};
      const JoinChain chain_b{estimate.submap_poses.at(between[i].b).between(estimate.submap_poses.at(between[j].b)),
                              paths.Between(between[i].b, between[j].b)};
      const double chi2 = JoinCycleChi2(options_.join, between[i].match, between[j].match, chain_a, chain_b);
      adjacent[i][j] = adjacent[j][i] = chi2 <= options_.join.consistency_chi2;
    }
  }
  const std::vector<int> clique = MaximumClique(adjacent);
  // Its matches at distinct places (greedily by score), and their structure.
  std::vector<int> by_score = clique;
  std::stable_sort(by_score.begin(), by_score.end(),
                   [&](int x, int y) { return between[size_t(x)].score > between[size_t(y)].score; });
  std::vector<int> distinct;
  std::vector<JoinMatch> group;
  for (int c : by_score) {
    const Oriented& o = between[size_t(c)];
    const bool apart = std::all_of(distinct.begin(), distinct.end(), [&](int d) {
      const Oriented& p = between[size_t(d)];
      return paths.Between(o.a, p.a) >= options_.join.distinct_m && paths.Between(o.b, p.b) >= options_.join.distinct_m;
    });
    if (!apart) continue;
    distinct.push_back(c);
    group.push_back(o.match);
  }
  if (int(distinct.size()) < options_.join.min_matches || !JoinGroupHasStructure(options_.join, group)) {
    ++stats_.join_uncorroborated;
    return {};
  }
  ++stats_.join_corroborated;
  std::vector<ConstraintProposal> out;
  std::vector<bool> proposed(pending_.size(), false);
  for (int c : clique) proposed[between[size_t(c)].index] = true;
  std::vector<Pending> rest;
  for (size_t i = 0; i < pending_.size(); ++i) {
    if (!proposed[i]) {
      rest.push_back(std::move(pending_[i]));
      continue;
    }
    for (ConstraintProposal& p : pending_[i].proposals) out.push_back(std::move(p));
  }
  pending_ = std::move(rest);
  return out;
}

std::vector<VerifiedAlignment> JoinSearch::Passing(const core::Submap& new_submap,
                                                   const MatchPoints& new_points,
                                                   const MapSnapshot& estimate,
                                                   std::vector<VerifiedAlignment>* verified) {
  std::vector<VerifiedAlignment> passing;
  std::vector<core::PointCloud2> clouds;  // the new side, placed once for every alignment
  std::vector<PlacedPoints> news;
  for (VerifiedAlignment& v : *verified) {
    if (v.proposal.match_score < options_.join.min_score) continue;
    if (news.empty()) news = NewNeighbourhood(new_submap, new_points, estimate, &clouds);
    const MapAgreement a = NeighbourhoodAgreement(new_submap, news, estimate, v.proposal);
    if (JoinAlignmentPasses(options_, v.proposal.match_score, a)) {
      passing.push_back(std::move(v));
    } else {
      ++stats_.join_disagreed;
    }
  }
  return passing;
}

std::vector<PlacedPoints> JoinSearch::NewNeighbourhood(const core::Submap& new_submap,
                                                       const MatchPoints& new_points,
                                                       const MapSnapshot& estimate,
                                                       std::vector<core::PointCloud2>* clouds) const {
  const core::SubmapId& new_id = new_submap.id;
  const auto new_pose = estimate.submap_poses.find(new_id);
  if (new_pose == estimate.submap_poses.end()) return {};
  clouds->clear();
  clouds->reserve(size_t(std::max(0, options_.join.neighbourhood_preceding)));  // `news` points into it
  std::vector<PlacedPoints> news{{core::Pose2(), &new_points.refine}};
  for (int back = 1; back <= options_.join.neighbourhood_preceding; ++back) {
    const core::SubmapId id{new_id.robot, new_id.index - back};
    const auto it = estimate.submaps.find(id);
    const auto pose = estimate.submap_poses.find(id);
    if (it == estimate.submaps.end() || it->second == nullptr || pose == estimate.submap_poses.end()) break;
    core::VoxelFilter(it->second->points, options_.matching.refine_points_voxel_m, &clouds->emplace_back());
    news.push_back({new_pose->second.between(pose->second), &clouds->back()});
  }
  return news;
}

MapAgreement JoinSearch::NeighbourhoodAgreement(const core::Submap& new_submap,
                                                const std::vector<PlacedPoints>& news,
                                                const MapSnapshot& estimate,
                                                const ConstraintProposal& alignment) {
  const core::SubmapId& from_id = alignment.constraint.from;
  const auto from_pose = estimate.submap_poses.find(from_id);
  if (news.empty() || from_pose == estimate.submap_poses.end()) return {};
  // The old side: the other component's submaps nearest to where the alignment puts the new
  // submap's centre (by their descriptors' centres, all computed by the ranking of this search).
  const core::Pose2 old_from_new = from_pose->second * alignment.constraint.from_to;
  const Eigen::Vector2d centre = old_from_new * descriptors_.DescriptorFor(new_submap).center();
  const int component = estimate.ComponentOf(from_id.robot);
  std::vector<std::pair<double, const std::shared_ptr<const core::Submap>*>> near;
  for (const auto& [id, submap] : estimate.submaps) {
    if (submap == nullptr || estimate.ComponentOf(id.robot) != component) continue;
    const SubmapDescriptor* d = descriptors_.Kept(id);
    const auto pose = estimate.submap_poses.find(id);
    if (d == nullptr || !d->valid() || pose == estimate.submap_poses.end()) continue;
    const double distance = (pose->second * d->center() - centre).norm();
    if (distance <= options_.join.neighbourhood_radius_m) near.push_back({distance, &submap});
  }
  std::sort(near.begin(), near.end(), [](const auto& a, const auto& b) {
    return a.first < b.first || (a.first == b.first && (*a.second)->id < (*b.second)->id);
  });
  if (int(near.size()) > options_.join.neighbourhood_max_submaps) {
    near.resize(size_t(std::max(0, options_.join.neighbourhood_max_submaps)));
  }
  std::vector<std::shared_ptr<const std::vector<uint8_t>>> held;  // the cells, while in use
  std::vector<PlacedCells> olds;
  for (const auto& [distance, submap] : near) {
    auto cells = JoinCellsFor(*submap);
    if (cells == nullptr || cells->size() != size_t((*submap)->grid_geometry.width) *
                                                  size_t((*submap)->grid_geometry.height)) {
      continue;
    }
    olds.push_back({estimate.submap_poses.at((*submap)->id), &(*submap)->grid_geometry, cells->data()});
    held.push_back(std::move(cells));
  }
  return EvaluateMapAgreement(old_from_new, news, olds, options_.join.free_probability);
}

std::shared_ptr<const std::vector<uint8_t>> JoinSearch::JoinCellsFor(
    const std::shared_ptr<const core::Submap>& submap) {
  const auto it = join_cells_.find(submap->id);
  if (it != join_cells_.end() && it->second.source.lock() == submap) {
    it->second.last_use = ++join_cells_tick_;
    return it->second.cells;
  }
  if (it != join_cells_.end()) {
    join_cells_bytes_ -= it->second.cells->size();
    join_cells_.erase(it);
  }
  auto cells = std::make_shared<const std::vector<uint8_t>>(submap->grid_cells.Decode());
  const size_t max_bytes = size_t(std::max(0.0, options_.join.cells_cache_mb) * 1024.0 * 1024.0);
  while (!join_cells_.empty() && join_cells_bytes_ + cells->size() > max_bytes) {
    auto victim = join_cells_.begin();
    for (auto e = join_cells_.begin(); e != join_cells_.end(); ++e) {
      if (e->second.last_use < victim->second.last_use) victim = e;
    }
    join_cells_bytes_ -= victim->second.cells->size();
    join_cells_.erase(victim);
  }
  if (cells->size() <= max_bytes) {
    join_cells_bytes_ += cells->size();
    join_cells_[submap->id] = JoinCells{submap, cells, ++join_cells_tick_};
  }
  return cells;
}

}  // namespace adit::backend::loop_closure
