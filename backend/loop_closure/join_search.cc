#include "backend/loop_closure/join_search.h"

#include <algorithm>
#include <chrono>
#include <utility>

#include "backend/loop_closure/global_search.h"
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
      for (const VerifiedAlignment& v : passing) proposals.Propose(v.proposal);
      // The preceding submaps matched against the other map where the best alignment and the
      // chain put them (small windows): independent scans of the same stretch, so the join's
      // partner (data_association.h) when they match. Proposed as well.
      std::vector<ConstraintProposal> support;
      global_.Supported(new_submap, estimate, best.proposal, &support);
      for (ConstraintProposal& p : support) proposals.Add(std::move(p));
    }
  }
  stats_.seconds_global += SecondsSince(t0);
  return proposals.Take();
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
