#include "backend/graph_optimize.h"

#include <chrono>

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
  return absl::InvalidArgumentError(
      absl::StrCat("unknown robust mode '", name, "' (expected none, huber, cauchy or lazy)"));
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

absl::StatusOr<GraphOptimizeResult> OptimizeGraph(PoseGraph graph, const GraphOptimizeOptions& options) {
  if (options.robust == RobustMode::kLazy) {
    return absl::UnimplementedError(
        "--robust lazy (data-association search over loop closures) is not implemented yet");
  }
  GraphOptimizeResult result;
  result.init = options.init;
  result.vertices = static_cast<int>(graph.nodes.size());
  for (const Constraint& c : graph.constraints) {
    if (c.status == ConstraintStatus::kActive) ++result.edges;
  }
  bool all_given = !graph.nodes.empty();
  for (const auto& [id, node] : graph.nodes) all_given = all_given && node.has_pose;
  if (all_given) result.given_chi2 = graph.Chi2();

  auto t0 = Clock::now();
  if (absl::Status s = InitializeGraph(options.init, &graph); !s.ok()) return s;
  result.seconds_init = SecondsSince(t0);

  t0 = Clock::now();
  CeresOptimizer optimizer(CeresOptimizerOptions{.fast_removal = false});  // one-shot: nothing is removed
  for (const auto& [id, node] : graph.nodes) {
    optimizer.SetPose(id, node.pose);
    if (node.fixed) {
      if (absl::Status s = optimizer.SetFixed(id, true); !s.ok()) return s;
    }
  }
  RobustLoss loss;
  loss.scale = options.robust_scale;
  if (options.robust == RobustMode::kHuber) loss.kind = RobustLoss::Kind::kHuber;
  if (options.robust == RobustMode::kCauchy) loss.kind = RobustLoss::Kind::kCauchy;
  for (const Constraint& c : graph.constraints) {
    if (c.status != ConstraintStatus::kActive) continue;
    if (absl::Status s = optimizer.AddConstraint(c, loss); !s.ok()) return s;
  }
  absl::StatusOr<SolveSummary> summary = optimizer.Solve(options.solve);
  if (!summary.ok()) return summary.status();
  for (const auto& [id, pose] : optimizer.Poses()) graph.nodes[id].pose = pose;
  result.seconds_solve = SecondsSince(t0);

  result.initial_chi2 = summary->initial_chi2;
  result.final_chi2 = summary->final_chi2;
  result.iterations = summary->iterations;
  result.converged = summary->converged;
  result.solver_message = summary->message;
  result.seconds_total = result.seconds_init + result.seconds_solve;
  result.graph = std::move(graph);
  return result;
}

absl::StatusOr<GraphOptimizeResult> OptimizeGraphFile(const std::string& path,
                                                      const GraphOptimizeOptions& options) {
  if (options.robust == RobustMode::kLazy) {
    return absl::UnimplementedError(
        "--robust lazy (data-association search over loop closures) is not implemented yet");
  }
  const auto t0 = Clock::now();
  absl::StatusOr<core::PoseGraphFile> file = core::ReadPoseGraphFile(path, options.format);
  if (!file.ok()) return file.status();
  absl::StatusOr<PoseGraph> graph = PoseGraphFromFile(*file);
  if (!graph.ok()) return graph.status();
  const double seconds_read = SecondsSince(t0);
  absl::StatusOr<GraphOptimizeResult> result = OptimizeGraph(std::move(*graph), options);
  if (!result.ok()) return result.status();
  result->seconds_read = seconds_read;
  result->seconds_total += seconds_read;
  return result;
}

}  // namespace adit::backend
