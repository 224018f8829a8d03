#include "backend/graph_optimize.h"

#include <chrono>
#include <map>
#include <optional>

#include "absl/strings/str_cat.h"
#include "backend/ceres_optimizer.h"
#include "backend/chordal_initializer.h"

namespace adit::backend {
namespace {

using Clock = std::chrono::steady_clock;
double SecondsSince(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

}  // namespace

absl::StatusOr<InitMethod> ParseInitMethod(const std::string& name) {
  if (name == "chordal") return InitMethod::kChordal;
  if (name == "odometry") return InitMethod::kOdometry;
  if (name == "given") return InitMethod::kGiven;
  return absl::InvalidArgumentError(
      absl::StrCat("unknown init '", name, "' (expected chordal, odometry or given)"));
}

absl::StatusOr<RobustMode> ParseRobustMode(const std::string& name) {
  if (name == "none") return RobustMode::kNone;
  if (name == "huber") return RobustMode::kHuber;
  if (name == "cauchy") return RobustMode::kCauchy;
  if (name == "lazy") return RobustMode::kLazy;
  if (name == "dcs") return RobustMode::kDcs;
  if (name == "gnc") return RobustMode::kGnc;
  return absl::InvalidArgumentError(absl::StrCat(
      "unknown robust mode '", name, "' (expected none, huber, cauchy, lazy, dcs or gnc)"));
}

const char* ToString(InitMethod method) {
  switch (method) {
    case InitMethod::kChordal: return "chordal";
    case InitMethod::kOdometry: return "odometry";
    case InitMethod::kGiven: return "given";
  }
  return "unknown";
}

const char* ToString(RobustMode mode) {
  switch (mode) {
    case RobustMode::kNone: return "none";
    case RobustMode::kHuber: return "huber";
    case RobustMode::kCauchy: return "cauchy";
    case RobustMode::kLazy: return "lazy";
    case RobustMode::kDcs: return "dcs";
    case RobustMode::kGnc: return "gnc";
  }
  return "unknown";
}

absl::Status InitializeGraph(InitMethod method, PoseGraph* graph) {
  switch (method) {
    case InitMethod::kChordal: return ChordalInitialize(graph);
    case InitMethod::kOdometry: return SpanningTreeInitialize(graph);
    case InitMethod::kGiven:
      for (const auto& [id, node] : graph->nodes) {
        if (!node.has_pose) {
          return absl::FailedPreconditionError(absl::StrCat(
              "--init given needs a vertex for every node; node ", id.index, " has none"));
        }
      }
      return absl::OkStatus();
  }
  return absl::InvalidArgumentError("unknown init method");
}

namespace {

// The fields every method reports the same way: before (vertices, χ² at the given poses) and
// after the solve.
GraphOptimizeResult StartResult(const PoseGraph& graph, const GraphOptimizeOptions& options) {
  GraphOptimizeResult result;
  result.init = options.init;
  result.vertices = static_cast<int>(graph.nodes.size());
  bool all_given = !graph.nodes.empty();
  for (const auto& [id, node] : graph.nodes) all_given = all_given && node.has_pose;
  if (all_given) result.given_chi2 = graph.Chi2();
  return result;
}

void FinishResult(const SolveSummary& summary, PoseGraph graph, GraphOptimizeResult* result) {
  for (const Constraint& c : graph.constraints) {
    if (c.status == ConstraintStatus::kActive) ++result->edges;
  }
  result->initial_chi2 = summary.initial_chi2;
  result->final_chi2 = summary.final_chi2;
  result->iterations = summary.iterations;
  result->converged = summary.converged;
  result->solver_message = summary.message;
  result->seconds_total = result->seconds_init + result->seconds_solve;
  result->graph = std::move(graph);
}

// kLazy: the graph grown vertex by vertex as a robot would build it. Each vertex is placed by its
// sequential edge from the previous one (or at its file pose), its sequential edges are added,
// and the edges whose newer vertex it is are decided by the data-association search; at the end
// a full solve from the incremental estimate.
absl::StatusOr<GraphOptimizeResult> OptimizeGraphLazy(PoseGraph graph, const GraphOptimizeOptions& options) {
  GraphOptimizeResult result = StartResult(graph, options);
  const auto t0 = Clock::now();
  // Edges by their newer vertex; sequential ones are always kept.
  std::map<core::SubmapId, std::vector<size_t>> by_newer;
  for (size_t k = 0; k < graph.constraints.size(); ++k) {
    const Constraint& c = graph.constraints[k];
    if (c.status != ConstraintStatus::kActive) continue;
    by_newer[std::max(c.from, c.to)].push_back(k);
  }
  CeresOptimizer optimizer;
  DataAssociation search(&optimizer, options.association);
  for (const auto& [id, node] : graph.nodes) {
    if (node.fixed) {
      search.AddNode(id, node.pose);
      if (absl::Status s = search.SetFixed(id, true); !s.ok()) return s;
    }
  }
  std::optional<core::Pose2> previous_pose;
  core::SubmapId previous;
  for (const auto& [id, node] : graph.nodes) {
    const auto edges = by_newer.find(id);
    // Placement: chained from the previous vertex by a sequential edge, else the file's pose.
    core::Pose2 pose = node.has_pose ? node.pose : core::Pose2();
    if (previous_pose && edges != by_newer.end()) {
      for (size_t k : edges->second) {
        const Constraint& c = graph.constraints[k];
        if (c.type != ConstraintType::kSequential) continue;
        if (c.from == previous && c.to == id) { pose = *previous_pose * c.from_to; break; }
        if (c.to == previous && c.from == id) { pose = *previous_pose * c.from_to.inverse(); break; }
      }
    }
    search.AddNode(id, pose);
    std::vector<std::vector<Hypothesis>> groups;
    if (edges != by_newer.end()) {
      for (size_t k : edges->second) {
        const Constraint& c = graph.constraints[k];
        if (c.type == ConstraintType::kSequential) {
          if (absl::Status s = search.AddFixedConstraint(c); !s.ok()) return s;
        } else {
          groups.push_back({Hypothesis{c, 0.0}});
        }
      }
    }
    if (!groups.empty()) {
      absl::StatusOr<DecideReport> report = search.Decide(std::move(groups));
      if (!report.ok()) return report.status();
    }
    previous = id;
    previous_pose = *optimizer.Pose(id);
  }
  if (absl::StatusOr<DecideReport> report = search.DecideWaiting(); !report.ok()) {
    return report.status();
  }
  result.seconds_search = SecondsSince(t0);
  absl::StatusOr<SolveSummary> summary = optimizer.Solve(options.solve);
  if (!summary.ok()) return summary.status();
  for (const auto& [id, pose] : optimizer.Poses()) {
    graph.nodes[id].pose = pose;
    graph.nodes[id].has_pose = true;
  }
  const auto& hypotheses = search.hypotheses();
  for (Constraint& c : graph.constraints) {
    const auto it = hypotheses.find(c.id);
    if (it == hypotheses.end()) continue;
    c.status = it->second.constraint.status;
    if (c.status == ConstraintStatus::kActive) ++result.loop_closures_accepted;
    else ++result.loop_closures_rejected;
  }
  result.seconds_solve = SecondsSince(t0);
  result.association = search.stats();
  FinishResult(*summary, std::move(graph), &result);
  return result;
}

// none, huber, cauchy, dcs: every active constraint with the mode's loss (dcs: loop closures
// only; the odometry stays plain, as in Agarwal et al.), one solve.
absl::StatusOr<SolveSummary> SolveWithLoss(const GraphOptimizeOptions& options,
                                           const PoseGraph& graph, Optimizer* optimizer) {
  RobustLoss loss;
  loss.scale = options.robust_scale;
  if (options.robust == RobustMode::kHuber) loss.kind = RobustLoss::Kind::kHuber;
  if (options.robust == RobustMode::kCauchy) loss.kind = RobustLoss::Kind::kCauchy;
  if (options.robust == RobustMode::kDcs) {
    loss.kind = RobustLoss::Kind::kDcs;
    loss.scale = options.dcs_phi;
  }
  for (const Constraint& c : graph.constraints) {
    if (c.status != ConstraintStatus::kActive) continue;
    const bool plain = options.robust == RobustMode::kDcs &&
                       (c.type == ConstraintType::kSequential || c.type == ConstraintType::kPrior);
    if (absl::Status s = optimizer->AddConstraint(c, plain ? RobustLoss{} : loss); !s.ok()) {
      return s;
    }
  }
  return optimizer->Solve(options.solve);
}

// gnc: GNC-TLS over the active constraints; loop closures whose final weight is 0 become
// kRejected (its decisions, counted as the lazy search's are).
absl::StatusOr<SolveSummary> SolveGnc(const GraphOptimizeOptions& options, Optimizer* optimizer,
                                      PoseGraph* graph, GraphOptimizeResult* result) {
  std::vector<Constraint> active;
  std::vector<size_t> index;
  for (size_t k = 0; k < graph->constraints.size(); ++k) {
    if (graph->constraints[k].status != ConstraintStatus::kActive) continue;
    active.push_back(graph->constraints[k]);
    index.push_back(k);
  }
  absl::StatusOr<GncResult> gnc = SolveGncTls(active, options.gnc, options.solve, optimizer);
  if (!gnc.ok()) return gnc.status();
  for (size_t i = 0; i < active.size(); ++i) {
    Constraint& c = graph->constraints[index[i]];
    if (c.type == ConstraintType::kSequential || c.type == ConstraintType::kPrior) continue;
    if (gnc->weights[i] > 0.5) {
      ++result->loop_closures_accepted;
    } else {
      c.status = ConstraintStatus::kRejected;
      ++result->loop_closures_rejected;
    }
  }
  result->gnc_rounds = gnc->rounds;
  result->gnc_converged = gnc->converged;
  SolveSummary summary = gnc->last;
  summary.initial_chi2 = gnc->first.initial_chi2;
  return summary;
}

}  // namespace

absl::StatusOr<GraphOptimizeResult> OptimizeGraph(PoseGraph graph, const GraphOptimizeOptions& options) {
  if (options.robust == RobustMode::kLazy) return OptimizeGraphLazy(std::move(graph), options);
  GraphOptimizeResult result = StartResult(graph, options);
  auto t0 = Clock::now();
  if (absl::Status s = InitializeGraph(options.init, &graph); !s.ok()) return s;
  result.seconds_init = SecondsSince(t0);

  t0 = Clock::now();
  // One-shot: nothing is removed, except by GNC's reweighting.
  CeresOptimizer optimizer(
      CeresOptimizerOptions{.fast_removal = options.robust == RobustMode::kGnc});
  for (const auto& [id, node] : graph.nodes) {
    optimizer.SetPose(id, node.pose);
    if (node.fixed) {
      if (absl::Status s = optimizer.SetFixed(id, true); !s.ok()) return s;
    }
  }
  absl::StatusOr<SolveSummary> summary = options.robust == RobustMode::kGnc
                                              ? SolveGnc(options, &optimizer, &graph, &result)
                                              : SolveWithLoss(options, graph, &optimizer);
  if (!summary.ok()) return summary.status();
  for (const auto& [id, pose] : optimizer.Poses()) graph.nodes[id].pose = pose;
  result.seconds_solve = SecondsSince(t0);
  FinishResult(*summary, std::move(graph), &result);
  return result;
}

absl::StatusOr<GraphOptimizeResult> OptimizeGraphFile(const std::string& path,
                                                      const GraphOptimizeOptions& options) {
  const auto t0 = Clock::now();
  absl::StatusOr<core::PoseGraphFile> file = core::ReadPoseGraphFile(path, options.format);
  if (!file.ok()) return file.status();
  absl::StatusOr<PoseGraph> graph = PoseGraphFromFile(*file);
  if (!graph.ok()) return graph.status();
  const double seconds_read = SecondsSince(t0);
  absl::StatusOr<GraphOptimizeResult> result = OptimizeGraph(std::move(*graph), options);
  if (!result.ok()) {  // e.g. a χ² that is not finite: named with the file it came from
    return absl::Status(result.status().code(),
                        absl::StrCat(path, ": ", result.status().message()));
  }
  result->seconds_read = seconds_read;
  result->seconds_total += seconds_read;
  return result;
}

}  // namespace adit::backend
