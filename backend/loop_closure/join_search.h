// The loop-closure search's join search (internal to backend/loop_closure): while other robots'
// submaps are in other components (unrelated frames, unknown relative start), only a search
// independent of the estimate can place the new submap among them. For every
// join_search_every-th new submap, the global search's ranking and verification (global_search.h)
// run against the other components' submaps, with the ordinary min_score and no overlap
// thresholds, and the alignments are decided on the neighbourhood, not the pair
// (map_agreement.h): the new submap and its join_neighbourhood_preceding preceding submaps,
// placed by the chain, against the other component's submaps near where the alignment puts the
// new submap. The best passing alignment (JoinAlignmentPasses, by score), unless a passing one
// contradicts it (ambiguous), is a join match: with the passing ones consistent with it and the
// matches of the preceding submaps where it puts them (the join's partner,
// backend/data_association/data_association.h), it is kept pending until the pending matches
// between the two components hold a corroborated group (join_evidence.h: join.min_matches
// pairwise-consistent matches at distinct places, with structure in both directions); then the
// group's proposals are all proposed (with join.min_matches <= 1 each match at once).
// The other components' submaps' cells are kept for that check
// (bounded by join_cells_cache_mb, least recently used evicted).
// See docs/design.md, section "Several robots".
// Thread-safety: one thread at a time (the graph worker).
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <unordered_map>
#include <vector>

#include "backend/loop_closure/loop_closure_finder.h"
#include "backend/loop_closure/map_agreement.h"
#include "core/laser_scan.h"

namespace adit::backend::loop_closure {

struct MatchPoints;
struct VerifiedAlignment;
class DescriptorCache;
class GlobalSearch;

class JoinSearch {
 public:
  // Everything passed must outlive the search.
  JoinSearch(const LoopClosureOptions& options, GlobalSearch* global, DescriptorCache* descriptors,
             LoopClosureStats* stats);

  // Whether the join search runs for the new submap `new_id`: robots of other components are in
  // `estimate` and its index is due.
  bool Due(const core::SubmapId& new_id, const MapSnapshot& estimate) const;
  std::vector<ConstraintProposal> Run(const core::Submap& new_submap, const MatchPoints& new_points,
                                      const MapSnapshot& estimate);

 private:
  // The verified alignments whose neighbourhood lies on the other map.
  std::vector<VerifiedAlignment> Passing(const core::Submap& new_submap, const MatchPoints& new_points,
                                         const MapSnapshot& estimate,
                                         std::vector<VerifiedAlignment>* verified);
  // The new side of the join's check: the new submap and its preceding ones (their voxel-filtered
  // points kept in `clouds`), in the new submap's frame; empty when the new submap has no pose.
  std::vector<PlacedPoints> NewNeighbourhood(const core::Submap& new_submap, const MatchPoints& new_points,
                                             const MapSnapshot& estimate,
                                             std::vector<core::PointCloud2>* clouds) const;
  // How the new side `news` lies on the other component's map under `alignment` (a verified
  // join alignment; map_agreement.h).
  MapAgreement NeighbourhoodAgreement(const core::Submap& new_submap, const std::vector<PlacedPoints>& news,
                                      const MapSnapshot& estimate, const ConstraintProposal& alignment);
  // One join match kept until corroborated: the best alignment of its search and everything it
  // proposes (the passing alignments consistent with it and the support matches).
  struct Pending {
    ConstraintProposal best;
    std::vector<ConstraintProposal> proposals;
  };
  // The pending matches' proposals of a corroborated join between the components of the
  // `trigger`'s two ends (join_evidence.h; removed from pending_), or none.
  std::vector<ConstraintProposal> Corroborated(const MapSnapshot& estimate, const Constraint& trigger);

  // The other components' submaps' decoded cells for the join's neighbourhood check, least
  // recently used evicted beyond join.cells_cache_mb.
  std::shared_ptr<const std::vector<uint8_t>> JoinCellsFor(const std::shared_ptr<const core::Submap>& submap);

  struct JoinCells {
    std::weak_ptr<const core::Submap> source;  // a replaced submap is not served stale cells
    std::shared_ptr<const std::vector<uint8_t>> cells;
    uint64_t last_use = 0;
  };
  const LoopClosureOptions& options_;
  GlobalSearch& global_;
  DescriptorCache& descriptors_;
  LoopClosureStats& stats_;
  std::vector<Pending> pending_;  // in arrival order
  std::unordered_map<core::SubmapId, JoinCells> join_cells_;
  size_t join_cells_bytes_ = 0;
  uint64_t join_cells_tick_ = 0;
};

}  // namespace adit::backend::loop_closure
