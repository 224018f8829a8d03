// The scoring of bench/revisit_bench (issue 28, item 3): did the map close the revisits after
// long traversals? A revisit is a pair of submaps of one robot, an earlier one and a later one,
// that lie within near_m of each other in truth while the robot travelled at least min_path_m
// between them (the path from the earlier submap's last scan to the later one's first). The truth
// comes either from per-scan true poses (a corrected log: each submap's centre is the mean true
// position of its scans) or from a relations file (Kümmerle et al. 2009; raw logs): a relation
// whose true translation is within near_m, between scans min_path_m apart along the estimated
// trajectory (accurate over the path length, whatever its global error), names the submaps that
// own its two scans. A later submap with a revisit pair is a revisit; it is closed when the final
// graph holds an active loop closure between it or a neighbour (±later_neighbours) and one of its
// earlier submaps or their neighbours (±earlier_neighbours). Runs of consecutive revisits (index
// gaps <= 2) are events (one pass through a place seen before); an event is closed when one of its
// revisits is. With per-scan truth, each active loop closure is also checked: wrong when its
// relative pose is off the true one by more than wrong_m or wrong_deg (the true pose of a submap:
// truth at its first scan ∘ that scan's submap_from_scan⁻¹).
// Thread-safety: pure functions.
#pragma once

#include <cstdint>
#include <vector>

#include "backend/types/map_snapshot.h"
#include "core/ids.h"
#include "core/pose2.h"
#include "core/relations.h"

namespace adit::bench {

struct RevisitOptions {
  double near_m = 3.0;
  double min_path_m = 100.0;
  int later_neighbours = 1;
  int earlier_neighbours = 2;
  double wrong_m = 1.0;
  double wrong_deg = 5.0;
  double time_tolerance_s = 1e-3;  // a truth pose or a relation's time matches a scan this close
};

struct RevisitPair {
  core::SubmapId earlier, later;
  bool operator==(const RevisitPair&) const = default;
};

struct Revisit {
  core::SubmapId later;
  std::vector<core::SubmapId> earlier;
  bool closed = false;
};

struct RevisitScore {
  std::vector<Revisit> revisits;  // by later submap
  int64_t closed = 0;
  int64_t events = 0, events_closed = 0;
  int64_t loop_closures = 0;           // active in the final graph
  int64_t rejected_loop_closures = 0;  // rejected in the final graph
  int64_t wrong_loop_closures = -1;    // active and off the truth (-1: no per-scan truth)
  double closed_fraction() const {
    return revisits.empty() ? 1.0 : double(closed) / double(revisits.size());
  }
  double events_closed_fraction() const {
    return events == 0 ? 1.0 : double(events_closed) / double(events);
  }
};

// The revisit pairs by per-scan truth (`truth`: the true laser pose of each scan by time).
std::vector<RevisitPair> RevisitsFromTruth(const backend::MapSnapshot& snapshot,
                                           const std::vector<core::TimedPose2>& truth,
                                           const RevisitOptions& options = {});

// The revisit pairs by relations, the path measured along `trajectory` (per scan, by time).
std::vector<RevisitPair> RevisitsFromRelations(const backend::MapSnapshot& snapshot,
                                               const std::vector<core::Relation>& relations,
                                               const std::vector<core::TimedPose2>& trajectory,
                                               const RevisitOptions& options = {});

// Which revisits the final graph closed; `truth` (may be empty) judges its loop closures.
RevisitScore ScoreRevisits(const backend::MapSnapshot& snapshot,
                           const std::vector<RevisitPair>& pairs,
                           const std::vector<core::TimedPose2>& truth,
                           const RevisitOptions& options = {});

}  // namespace adit::bench
