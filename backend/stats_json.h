// JSON views of the back-end's counters, shared by `adit graph optimize`, `adit run`'s
// report.json and the benchmarks so every tool prints the same keys: the loop-closure search
// (backend/loop_closure) and the data-association search (backend/data_association/).
// Header-only (nlohmann/json); thread-safety: pure functions.
#pragma once

#include <nlohmann/json.hpp>

#include "backend/loop_closure/loop_closure_finder.h"
#include "backend/types/map_snapshot.h"

namespace adit::backend {

inline nlohmann::json AssociationStatsToJson(const AssociationStats& a) {
  return {{"levels", a.levels},
          {"hypotheses", a.hypotheses},
          {"accepted", a.accepted},
          {"rejected", a.rejected},
          {"accepted_by_upper_bound", a.accepted_by_upper_bound},
          {"rejected_by_lower_bound", a.rejected_by_lower_bound},
          {"exact_evaluations", a.exact_evaluations},
          {"local_solves", a.local_solves},
          {"accepted_by_local_solve", a.accepted_by_local_solve},
          {"solves", a.solves},
          {"conflicts", a.conflicts},
          {"expansions", a.expansions},
          {"switches", a.switches},
          {"reaccepted", a.reaccepted},
          {"cluster_tests", a.cluster_tests},
          {"clusters_rejected", a.clusters_rejected},
          {"join_reviews", a.join_reviews},
          {"joins_revised", a.joins_revised},
          {"rejoins", a.rejoins},
          {"waiting", a.waiting},
          {"supported", a.supported},
          {"bound_cuts", a.bound_cuts},
          {"joins", a.joins},
          {"seconds", a.seconds},
          {"leaf_score", a.leaf_score},
          {"variance_factor", a.variance_factor}};
}

inline nlohmann::json LoopClosureStatsToJson(const LoopClosureStats& ls) {
  return {{"searches", ls.searches},
          {"candidates", ls.candidates},
          {"proposals", ls.proposals},
          {"rejected_overlap", ls.rejected_overlap},
          {"budget_exhausted", ls.budget_exhausted},
          {"grids_built", ls.grids_built},
          {"global_searches", ls.global_searches},
          {"join_searches", ls.join_searches},
          {"global_candidates", ls.global_candidates},
          {"global_proposals", ls.global_proposals},
          {"global_ambiguous", ls.global_ambiguous},
          {"global_unsupported", ls.global_unsupported},
          {"join_disagreed", ls.join_disagreed},
          {"join_pending", ls.join_pending},
          {"join_corroborated", ls.join_corroborated},
          {"join_uncorroborated", ls.join_uncorroborated},
          {"descriptors_built", ls.descriptors_built},
          {"seconds", ls.seconds},
          {"seconds_grids", ls.seconds_grids},
          {"seconds_search", ls.seconds_search},
          {"seconds_refine", ls.seconds_refine},
          {"seconds_global", ls.seconds_global}};
}

}  // namespace adit::backend
