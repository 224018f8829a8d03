// The loop-closure search's global search (internal to backend/loop_closure): the local search's
// windows cover a bounded drift only; when the estimate is off by more (heading errors of tens
// of degrees, metres of position), a revisit lies outside every window. So every
// global_search_every-th new submap is compared with every older submap of its component (but
// the always_match_previous preceding ones) by a rotation-invariant place descriptor
// (submap_descriptor.h: ring-key pre-selection, then the full comparison over circular shifts),
// independently of the estimate, and the best alignments are verified like any candidate, in a
// window around the descriptor's guess. What the local search covered, or would have searched,
// is left to it. The verified alignments are hypotheses of where the new submap is, decided
// together (against aliasing): one that contradicts the local search's closures is dropped; the
// best must pass stricter thresholds, have no contradicting rival within a margin, and be
// confirmed by the new submap's preceding submaps (Supported). The join search (join_search.h)
// shares the ranking, the verification and the support matches.
// DescriptorCache: the descriptors, computed once per submap and kept (~1 KB each).
// See docs/design.md, section "Global loop-closure search".
// Thread-safety: one thread at a time (the graph worker).
#pragma once

#include <cstdint>
#include <unordered_map>
#include <utility>
#include <vector>

#include "backend/loop_closure/local_search.h"
#include "backend/loop_closure/loop_closure_finder.h"
#include "backend/loop_closure/submap_descriptor.h"

namespace adit::backend::loop_closure {

struct MatchPoints;
struct MatchTask;
class MatchRunner;

class DescriptorCache {
 public:
  // `options` and `stats` (descriptors_built) must outlive the cache.
  DescriptorCache(const LoopClosureOptions& options, LoopClosureStats* stats);

  // The descriptor of `submap`, computed and kept on first use.
  const SubmapDescriptor& DescriptorFor(const core::Submap& submap);
  // The kept descriptor of `id`, or null.
  const SubmapDescriptor* Kept(const core::SubmapId& id) const;
  // A descriptor computed without keeping it; Keep keeps it later (and counts it).
  SubmapDescriptor Compute(const core::Submap& submap) const;
  void Keep(const core::SubmapId& id, SubmapDescriptor descriptor);

 private:
  const LoopClosureOptions& options_;
  LoopClosureStats& stats_;
  SubmapDescriptorOptions descriptor_options_;
  std::unordered_map<core::SubmapId, SubmapDescriptor> descriptors_;
};

// A verified alignment: its match and the pose of the new submap it implies (map_from_new).
struct VerifiedAlignment {
  ConstraintProposal proposal;
  core::Pose2 pose;  // implied map_from_new
};

// The proposals of one global or join search, each counted in proposals and global_proposals.
class GlobalProposals {
 public:
  explicit GlobalProposals(LoopClosureStats* stats) : stats_(*stats) {}
  // One proposal per pair (the new submap and `from`): a second one for a pair is dropped.
  void Propose(const ConstraintProposal& p);
  // Without that check.
  void Add(ConstraintProposal p);
  std::vector<ConstraintProposal> Take() { return std::move(out_); }

 private:
  LoopClosureStats& stats_;
  std::vector<ConstraintProposal> out_;
  std::vector<core::SubmapId> proposed_;
};

class GlobalSearch {
 public:
  // Everything passed must outlive the search.
  GlobalSearch(const LoopClosureOptions& options, MatchRunner* runner, DescriptorCache* descriptors,
               LoopClosureStats* stats);

  // The global search for `new_submap` within its component, given the local search's reach per
  // older submap and its proposals (`local`).
  std::vector<ConstraintProposal> Run(const core::Submap& new_submap, const MatchPoints& new_points,
                                      const MapSnapshot& estimate, const ReachMap& reach,
                                      const std::vector<ConstraintProposal>& local);

  // The steps shared with the join search.
  // The alignments of `new_submap` with the older submaps of its component (other_frames false)
  // or with the other components' submaps (true), ranked by descriptor and verified, without
  // those the local search covers or that contradict its closures; best score first.
  std::vector<VerifiedAlignment> Alignments(const core::Submap& new_submap,
                                            const MatchPoints& new_points,
                                            const MapSnapshot& estimate, const ReachMap& reach,
                                            const std::vector<ConstraintProposal>& local,
                                            bool other_frames);
  // Whether two alignments put the new submap at the same place (implied poses of different
  // components are in unrelated frames: never consistent).
  bool Consistent(const MapSnapshot& estimate, const VerifiedAlignment& a,
                  const VerifiedAlignment& b) const;
  // Whether the new submap's preceding submaps (global_support of them) also match the old
  // map around `hypothesis.constraint.from` where the hypothesis and the chain put them.
  // With `matched` (a join's): every step runs, without the overlap-mean threshold, and the
  // matches found are appended to it.
  bool Supported(const core::Submap& new_submap, const MapSnapshot& estimate,
                 const ConstraintProposal& hypothesis,
                 std::vector<ConstraintProposal>* matched = nullptr);

 private:
  struct Hypothesis {
    const core::Submap* from;
    DescriptorAlignment alignment;
  };
  struct SupportSteps;
  // The best descriptor alignments with the candidates (global_max_candidates of them).
  std::vector<Hypothesis> Rank(const core::Submap& new_submap, const SubmapDescriptor& query,
                               const MapSnapshot& estimate, bool other_frames);
  // The matches that verify the hypotheses the local search did not cover, with its reach for
  // each (or null).
  void VerificationTasks(const std::vector<Hypothesis>& hypotheses, const core::Submap& new_submap,
                         const MatchPoints& new_points, const ReachMap& reach, bool other_frames,
                         std::vector<MatchTask>* tasks, std::vector<const LocalReach*>* task_reach);
  // Decides on the verified alignments within the component (the thresholds, the ambiguity
  // margin, the support).
  std::vector<ConstraintProposal> Decide(const core::Submap& new_submap,
                                         const MapSnapshot& estimate,
                                         const std::vector<VerifiedAlignment>& verified);
  bool ConsistentPoses(const core::Pose2& a, const core::Pose2& b) const;
  // One support step (the `back`-th preceding submap against the old submap nearest to where it
  // falls); false when it cannot be prepared.
  bool PrepareSupportStep(const core::Submap& new_submap, const MapSnapshot& estimate,
                          const ConstraintProposal& hypothesis, int back, bool joined,
                          SupportSteps* steps);
  const SubmapDescriptor& AsideDescriptor(const core::Submap& s, SupportSteps* steps) const;

  const LoopClosureOptions& options_;
  MatchRunner& runner_;
  DescriptorCache& descriptors_;
  LoopClosureStats& stats_;
};

}  // namespace adit::backend::loop_closure
