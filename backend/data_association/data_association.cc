// The facade of the lazy data association: DataAssociation's calls, each handed to the part that
// owns its concern (see the list in data_association.h).
#include "backend/data_association/data_association.h"

#include <algorithm>
#include <utility>

#include "absl/strings/str_cat.h"
#include "backend/data_association/backtracking.h"
#include "backend/data_association/bounds.h"
#include "backend/data_association/clusters.h"
#include "backend/data_association/components.h"
#include "backend/data_association/estimate.h"
#include "backend/data_association/hypothesis_graph.h"
#include "backend/data_association/joins.h"
#include "backend/data_association/support.h"
#include "backend/data_association/tree_search.h"

namespace adit::backend {

using association::Clock;

struct DataAssociation::Impl {
  Impl(Optimizer* o, const DataAssociationOptions& opt)
      : options(opt),
        estimate(o, options, graph, stats),
        components(graph, estimate, stats),
        bounds(options, graph, estimate),
        support(options, graph, hypotheses, estimate, components, bounds, stats),
        backtracking(options, hypotheses, estimate, stats),
        clusters(options, graph, hypotheses, estimate, stats),
        joins(options, graph, hypotheses, estimate, components, backtracking, stats),
        search(options, graph, hypotheses, estimate, components, bounds, support, backtracking,
               stats) {}

  // A new level for `group` (not empty); its hypotheses' ids. Nothing of a malformed group is
  // kept.
  absl::StatusOr<std::vector<core::ConstraintId>> AddLevel(const std::vector<Hypothesis>& group);

  // Per-update bookkeeping around Decide / DecideWaiting.
  void BeginUpdate(Clock::time_point start) { estimate.BeginUpdate(start); }
  void EndUpdate(DecideReport* report, Clock::time_point start) {
    report->solves = estimate.update_solves;
    report->seconds = association::SecondsSince(start);
    stats.seconds += report->seconds;
    stats.leaf_score = association::LeafScore(estimate, hypotheses);
  }

  DataAssociationOptions options;
  AssociationStats stats;
  association::HypothesisGraph graph;
  association::Hypotheses hypotheses;
  association::Estimate estimate;
  association::Components components;
  association::BoundEvaluator bounds;
  association::Support support;
  association::Backtracking backtracking;
  association::ClusterJudge clusters;
  association::JoinReview joins;
  association::TreeSearch search;
};

absl::StatusOr<std::vector<core::ConstraintId>> DataAssociation::Impl::AddLevel(
    const std::vector<Hypothesis>& group) {
  const int64_t level = static_cast<int64_t>(hypotheses.level_active.size());
  std::vector<core::ConstraintId> ids;
  std::vector<int> added;
  for (const Hypothesis& h : group) {
    absl::StatusOr<int> edge = graph.AddEdge(h.constraint);
    if (!edge.ok()) {
      graph.Forget(added);
      return edge.status();
    }
    added.push_back(*edge);
    ids.push_back(h.constraint.id);
  }
  hypotheses.AddLevel(&stats);
  for (const Hypothesis& h : group) {
    HypothesisRecord r;
    r.constraint = h.constraint;
    r.level = level;
    r.log_likelihood = std::min(0.0, h.log_likelihood);
    hypotheses.Add(std::move(r), &stats);
  }
  return ids;
}

DataAssociation::DataAssociation(Optimizer* optimizer, const DataAssociationOptions& options)
    : impl_(std::make_unique<Impl>(optimizer, options)) {}
DataAssociation::~DataAssociation() = default;

void DataAssociation::AddNode(const core::SubmapId& id, const core::Pose2& map_from_node) {
  impl_->estimate.optimizer->SetPose(id, map_from_node);
  impl_->graph.AddNode(id);
}

absl::Status DataAssociation::AddNode(const core::SubmapId& id, const core::Pose2& map_from_node,
                                      const Constraint& sequential) {
  AddNode(id, map_from_node);
  return AddFixedConstraint(sequential);
}

absl::Status DataAssociation::SetFixed(const core::SubmapId& id, bool fixed) {
  association::HypothesisGraph& graph = impl_->graph;
  if (absl::Status s = impl_->estimate.optimizer->SetFixed(id, fixed); !s.ok()) return s;
  const auto it = graph.node_index.find(id);
  if (it == graph.node_index.end()) {
    return absl::NotFoundError(absl::StrCat("no node ", id.ToString()));
  }
  if (fixed) graph.fixed_nodes.insert(it->second);
  else graph.fixed_nodes.erase(it->second);
  return absl::OkStatus();
}

absl::Status DataAssociation::AddFixedConstraint(const Constraint& constraint) {
  association::HypothesisGraph& graph = impl_->graph;
  absl::StatusOr<int> edge = graph.AddEdge(constraint);
  if (!edge.ok()) return edge.status();
  const absl::Status s = impl_->components.ActivateJoining(*edge);
  if (!s.ok()) {
    graph.edge_of.erase(constraint.id);  // keep the edge list consistent with the problem
    graph.edges[*edge].active = false;
    return s;
  }
  Constraint acting = constraint;
  acting.status = ConstraintStatus::kActive;
  graph.fixed.emplace(acting.id, std::move(acting));
  return s;
}

void DataAssociation::KeepConstraint(const Constraint& constraint) {
  impl_->graph.fixed.emplace(constraint.id, constraint);
}

absl::Status DataAssociation::RemoveFixedConstraint(const core::ConstraintId& id) {
  association::HypothesisGraph& graph = impl_->graph;
  const auto it = graph.fixed.find(id);
  if (it == graph.fixed.end() || impl_->hypotheses.records.count(id)) {
    return absl::NotFoundError(absl::StrCat("no fixed constraint ", id.value));
  }
  if (const auto edge = graph.edge_of.find(id); edge != graph.edge_of.end()) {
    if (absl::Status s = impl_->estimate.Deactivate(edge->second); !s.ok()) return s;
  }
  it->second.status = ConstraintStatus::kRejected;
  return absl::OkStatus();
}

absl::StatusOr<DecideReport> DataAssociation::Decide(std::vector<std::vector<Hypothesis>> groups) {
  Impl& m = *impl_;
  const auto start = Clock::now();
  m.BeginUpdate(start);
  const int64_t conflicts_before = m.stats.conflicts;
  m.support.BeginUpdate();
  DecideReport report;
  for (const std::vector<Hypothesis>& group : groups) {
    if (group.empty()) continue;
    absl::StatusOr<std::vector<core::ConstraintId>> ids = m.AddLevel(group);
    if (!ids.ok()) return ids.status();
    ++report.levels;
    m.support.Touch(*ids);
    if (absl::Status s = m.search.DecideLevel(*ids, &report); !s.ok()) return s;
    if (absl::Status s = m.search.DecideSupported(&report); !s.ok()) return s;
  }
  if (m.options.backtracking) {
    // Residuals change only when the estimate moved by a solve or a conflict appeared.
    // Waiting levels may have become checkable when the map changed.
    const int update_solves = m.estimate.update_solves;
    if ((update_solves > 0 || report.changed_active_set) && !m.support.waiting.empty()) {
      if (absl::Status s = m.search.DecideSupported(&report, /*recheck_map=*/true); !s.ok()) {
        return s;
      }
    }
    const bool moved = m.estimate.update_solves > 0 || m.stats.conflicts > conflicts_before;
    // Joins are reviewed after every update: evidence against one may have been rejected by a
    // bound without moving anything (JoinReview remembers what it already upheld).
    if (absl::StatusOr<int> r = m.joins.Review(&report); !r.ok()) return r.status();
    if (absl::Status s = m.backtracking.Backtrack(&report, moved); !s.ok()) return s;
  }
  m.EndUpdate(&report, start);
  return report;
}

absl::Status DataAssociation::Restore(const HypothesisRecord& record) {
  Impl& m = *impl_;
  absl::StatusOr<int> edge = m.graph.AddEdge(record.constraint);
  if (!edge.ok()) return edge.status();
  std::vector<int>& level_active = m.hypotheses.level_active;
  const int64_t level =
      record.level >= 0 ? record.level : static_cast<int64_t>(level_active.size());
  while (static_cast<int64_t>(level_active.size()) <= level) m.hypotheses.AddLevel(&m.stats);
  HypothesisRecord r = record;
  r.level = level;
  const bool active = record.constraint.status == ConstraintStatus::kActive;
  m.hypotheses.Add(r, &m.stats);
  if (active) {
    if (absl::Status s = m.components.ActivateJoining(*edge); !s.ok()) return s;
    m.hypotheses.SetActive(m.hypotheses.records[record.constraint.id], true, &m.stats);
  }
  return absl::OkStatus();
}

absl::Status DataAssociation::Override(const core::ConstraintId& id, bool active) {
  Impl& m = *impl_;
  const auto it = m.hypotheses.records.find(id);
  if (it == m.hypotheses.records.end()) {
    return absl::NotFoundError(absl::StrCat("no hypothesis ", id.value));
  }
  const int edge = m.graph.edge_of.at(id);
  if (absl::Status s = active ? m.components.ActivateJoining(edge) : m.estimate.Deactivate(edge);
      !s.ok()) {
    return s;
  }
  m.hypotheses.SetActive(it->second, active, &m.stats);
  return absl::OkStatus();
}

absl::Status DataAssociation::Settle(int max_iterations) {
  return impl_->estimate.Settle(max_iterations);
}

absl::StatusOr<DecideReport> DataAssociation::DecideWaiting() {
  Impl& m = *impl_;
  const auto start = Clock::now();
  m.BeginUpdate(start);
  DecideReport report;
  if (absl::Status s = m.estimate.Settle(m.options.solve_max_iterations); !s.ok()) return s;
  if (absl::Status s = m.search.DecideSupported(&report, false, /*all=*/true); !s.ok()) return s;
  if (m.options.judge_clusters) {
    absl::StatusOr<int> rejected = m.clusters.Judge(m.options.cluster_max_tests, &report);
    if (!rejected.ok()) return rejected.status();
  }
  if (m.options.backtracking) {
    if (absl::StatusOr<int> r = m.joins.Review(&report); !r.ok()) return r.status();
    if (absl::Status s = m.backtracking.Backtrack(&report, true); !s.ok()) return s;
  }
  m.EndUpdate(&report, start);
  return report;
}

void DataAssociation::set_local_solve_nodes(int nodes) {
  impl_->search.local_solve_nodes = std::max(0, nodes);
}

void DataAssociation::NoteSolved(double final_chi2, bool converged) {
  impl_->estimate.NoteSolved(final_chi2, converged);
}

bool DataAssociation::settled() const { return impl_->estimate.settled(); }

const std::map<core::ConstraintId, HypothesisRecord>& DataAssociation::hypotheses() const {
  return impl_->hypotheses.records;
}
const std::map<core::ConstraintId, Constraint>& DataAssociation::fixed_constraints() const {
  return impl_->graph.fixed;
}
const AssociationStats& DataAssociation::stats() const { return impl_->stats; }
double DataAssociation::LeafScore() const {
  return association::LeafScore(impl_->estimate, impl_->hypotheses);
}

}  // namespace adit::backend
