// data_association_bench: the data-association issue's benchmark. How well do loop-closure
// decisions (the lazy search of backend/data_association/) and robust back-ends (Huber, Cauchy,
// DCS, GNC-TLS: backend/robust_baselines.h) cope with false loop closures, against the plain
// least-squares solve?
//
// For each graph × outlier count × outlier mode × seed, the graph is corrupted in memory with
// backend/graph_corrupt.h (false loop closures after Vertigo's generateDataset.py, appended after
// the file's edges; N is the number of false EDGES, so N = 500 in groups of 10 is 50 groups,
// Vertigo's -n 50 -g 10):
//   * random: both vertices uniform;
//   * local: the second vertex d after the first, d uniform in [0, --local-window] (20), 0 drawn
//     again, 1 → 2 (Vertigo's --local);
//   * group: groups of --group-size (10) consecutive pairs (a+k, b+k), anchors as random;
//   * local-group: such groups with anchors as local (Vertigo's --local --groupsize).
// Every group's first edge gets Vertigo's small wrong transform (x, y ~ N(0, 0.3 m), θ ~ N(0, 10°)),
// its later edges the same false alignment carried along the odometry, so a group is mutually
// consistent (Vertigo repeats the first measurement, which is consistent only on straight
// stretches); information: the file's median loop-closure matrix. Then optimised with each
// method by backend/graph_optimize.h: none, huber, cauchy, dcs and gnc from the chordal initial
// guess (as `adit graph optimize --robust ...` does), lazy by growing the graph vertex by vertex
// and deciding every non-sequential edge (as OptimizeGraph does). Measured per run:
//   * false_accepted: the false edges the method accepts. Acceptance rule (run.acceptance):
//       - "decision" (lazy, gnc): lazy's status kActive at the end; gnc's final TLS weight > 0.5
//         (the weights end binary);
//       - "chi2_gate" (none, huber, cauchy, dcs: they weigh but decide nothing): the edge's
//         whitened residual eᵀΩe at the final poses is below the 3-dof χ² gate 16.27
//         (p = 0.999), i.e. the solution agrees with it. (DCS's own scale s = 2Φ/(Φ + χ²) is
//         0.11 there with Φ = 1.)
//   * false_fitting: the false edges below that gate, every method;
//   * true_kept / true_total: the file's non-sequential edges accepted by the same rule, of all
//     of them, and true_kept_fraction;
//   * chi2_true: Σ eᵀΩe over ALL the file's edges (the true ones) at the method's final poses, and
//     chi2_ratio = chi2_true / the outlier-free optimum (the clean file solved once per graph with
//     none from the chordal guess);
//   * seconds: wall time of OptimizeGraph (initial guess + solve, or search + final solve), and
//     time_ratio = seconds / the outlier-free solve's seconds measured in the same run.
// The summary has, per graph × outliers × mode × method, the mean and max false_accepted, the
// mean false_fitting, the min true_kept_fraction, the max chi2_ratio, the mean seconds and
// goal_met = false_accepted == 0 in every seed && true_kept_fraction ≥ 0.99 && chi2_ratio ≤ 1.01
// (false for configurations with skipped or failed seeds: not every seed was checked).
// Prints one JSON document on stdout (machine, config, graphs, runs, summary); progress on stderr.
//
// Usage: data_association_bench [--data DIR] [--graphs a.g2o.gz,b.g2o.gz,...]
//            [--outliers 10,100,500,1000,2000] [--modes random,local,group,local-group]
//            [--group-size 10] [--local-window 20] [--seeds 5]
//            [--methods none,huber,cauchy,dcs,gnc,lazy] [--robust-scale 1] [--dcs-phi 1]
//            [--reject-cost 25] [--judge-clusters true|false] [--first-seed 1]
//            [--max-seconds-per-run S] [--out FILE]
// --judge-clusters (default true here, off in the library): the lazy search's group judgement
// (backend/data_association/clusters.h) at the end of the batch.
// Default graphs: DATA/posegraph/sesync/{manhattan,intel,city10000}.g2o.gz, DATA = ../shared/data
// beside the source tree. none/huber/cauchy take tens of seconds per run on manhattan with 1000+
// outliers; --max-seconds-per-run skips a configuration's remaining seeds after a slower run.
// A benchmark, not a test: not registered with ctest.
#include <algorithm>
#include <chrono>
#include <cstdint>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <limits>
#include <map>
#include <sstream>
#include <string>
#include <thread>
#include <tuple>
#include <vector>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "backend/graph_corrupt.h"
#include "backend/graph_optimize.h"
#include "backend/stats_json.h"
#include "backend/pose_graph.h"
#include "core/g2o_io.h"
#include "testing/source_dir.h"

namespace {

using adit::backend::ConstraintStatus;
using adit::backend::ConstraintType;
using adit::backend::GraphOptimizeOptions;
using adit::backend::GraphOptimizeResult;
using adit::backend::OutlierMode;
using adit::backend::PoseGraph;
using adit::backend::RobustMode;
using Json = nlohmann::ordered_json;
using Clock = std::chrono::steady_clock;

// χ²₃ at p = 0.999: a false edge below it is one the solution fits.
constexpr double kChi2Gate3Dof = 16.27;

double SecondsSince(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

std::vector<std::string> SplitComma(const std::string& text) {
  std::vector<std::string> out;
  std::stringstream ss(text);
  for (std::string item; std::getline(ss, item, ',');) {
    if (!item.empty()) out.push_back(item);
  }
  return out;
}

// "…/manhattan.g2o.gz" → "manhattan".
std::string GraphName(const std::string& path) {
  std::string name = path.substr(path.find_last_of('/') + 1);
  for (const char* ext : {".gz", ".g2o", ".txt", ".graph"}) {
    if (name.ends_with(ext)) name.resize(name.size() - std::string(ext).size());
  }
  return name;
}

Json MachineJson() {
  int processors = 0;
  std::string model;
  std::ifstream cpuinfo("/proc/cpuinfo");
  for (std::string line; std::getline(cpuinfo, line);) {
    if (line.starts_with("processor")) ++processors;
    if (model.empty() && line.starts_with("model name")) {
      const size_t colon = line.find(':');
      if (colon != std::string::npos) {
        model = line.substr(line.find_first_not_of(" \t", colon + 1));
      }
    }
  }
  if (processors == 0) processors = static_cast<int>(std::thread::hardware_concurrency());
  return Json{{"cores", processors}, {"model", model}};
}

std::string Fixed(double value, int digits) {
  std::ostringstream os;
  os << std::fixed << std::setprecision(digits) << value;
  return os.str();
}

struct CleanGraph {
  std::string path;
  std::string name;
  adit::core::PoseGraphFile file;
  int vertices = 0;
  int loop_closures = 0;  // the file's non-sequential edges (|from − to| ≠ 1)
  double outlier_free_chi2 = 0;
  double outlier_free_seconds = 0;
};

// What one solved graph says about its true and false edges. The solved graph's constraints are
// index-aligned with the corrupted file's edges: the file's first, then the false ones.
struct Evaluation {
  double chi2_true = 0;
  int false_active = 0;
  int false_fitting = 0;
  int true_kept = 0;     // non-sequential file edges still kActive
  int true_fitting = 0;  // non-sequential file edges below the gate
};

Evaluation Evaluate(const PoseGraph& solved, size_t original_edges,
                    const std::vector<size_t>& false_edge_indices) {
  Evaluation ev;
  auto residual = [&](const adit::backend::Constraint& c) {
    const Eigen::Vector3d e = adit::backend::ConstraintError(solved.nodes.at(c.from).pose,
                                                             solved.nodes.at(c.to).pose, c.from_to);
    return e.dot(c.information * e);
  };
  for (size_t k = 0; k < original_edges; ++k) {
    const adit::backend::Constraint& c = solved.constraints[k];
    const double chi2 = residual(c);
    ev.chi2_true += chi2;
    if (c.type == ConstraintType::kSequential) continue;
    if (c.status == ConstraintStatus::kActive) ++ev.true_kept;
    if (chi2 < kChi2Gate3Dof) ++ev.true_fitting;
  }
  for (size_t k : false_edge_indices) {
    const adit::backend::Constraint& c = solved.constraints[k];
    if (c.status == ConstraintStatus::kActive) ++ev.false_active;
    if (residual(c) < kChi2Gate3Dof) ++ev.false_fitting;
  }
  return ev;
}

Json SearchJson(const GraphOptimizeResult& r, double reject_cost) {
  Json j = adit::backend::AssociationStatsToJson(r.association);
  j["loop_closures_accepted"] = r.loop_closures_accepted;
  j["loop_closures_rejected"] = r.loop_closures_rejected;
  j["seconds_search"] = r.seconds_search;
  j["reject_cost"] = reject_cost;
  return j;
}

// Per graph × outliers × mode × method: the runs of its seeds.
struct Aggregate {
  int runs = 0;
  int errors = 0;
  bool skipped = false;
  double sum_false_accepted = 0;
  int max_false_accepted = 0;
  double sum_false_fitting = 0;
  double min_true_kept_fraction = std::numeric_limits<double>::infinity();
  double max_chi2_ratio = 0;
  double sum_seconds = 0;
  double sum_time_ratio = 0;
  bool every_seed_meets_goal = true;
};

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"data-association benchmark: false loop closures vs lazy search and robust losses "
               "(prints JSON)"};
  std::string data_dir = std::string(ADIT_SOURCE_DIR) + "/../shared/data";
  std::string graphs_arg;
  std::vector<int> outlier_counts = {10, 100, 500, 1000, 2000};
  std::string modes_arg = "random,group";
  std::string methods_arg = "none,huber,cauchy,dcs,gnc,lazy";
  double dcs_phi = GraphOptimizeOptions().dcs_phi;
  int first_seed = 1;
  bool judge_clusters = true;
  int group_size = 10;
  int local_window = 20;
  int seeds = 5;
  double robust_scale = GraphOptimizeOptions().robust_scale;
  double reject_cost = adit::backend::DataAssociationOptions().reject_cost;
  double max_seconds_per_run = 0;
  std::string out_path;
  app.add_option("--data", data_dir, "data folder holding posegraph/ (default ../shared/data)");
  app.add_option("--graphs", graphs_arg,
                 "comma-separated graph paths (default DATA/posegraph/sesync/{manhattan,intel,"
                 "city10000}.g2o.gz)");
  app.add_option("--outliers", outlier_counts, "comma-separated false-edge counts")
      ->delimiter(',');
  app.add_option("--modes", modes_arg,
                 "comma-separated outlier modes: random, local, group, local-group");
  app.add_option("--group-size", group_size,
                 "false edges per group in group and local-group mode (default 10)");
  app.add_option("--local-window", local_window, "local mode's window (default 20)");
  app.add_option("--seeds", seeds, "seeds per configuration, from --first-seed (default 5)");
  app.add_option("--first-seed", first_seed, "the first seed (default 1)");
  app.add_option("--methods", methods_arg,
                 "comma-separated: none, huber, cauchy, dcs, gnc, lazy");
  app.add_option("--robust-scale", robust_scale, "huber/cauchy scale in standard deviations");
  app.add_option("--dcs-phi", dcs_phi, "dcs: Φ in χ² units (default 1)");
  app.add_option("--judge-clusters", judge_clusters,
                 "lazy: judge accepted clusters as a whole at the end (default true)");
  app.add_option("--reject-cost", reject_cost, "lazy: -log prior of rejecting a loop closure");
  app.add_option("--max-seconds-per-run", max_seconds_per_run,
                 "skip a configuration's remaining seeds after a run slower than this (0: never)");
  app.add_option("--out", out_path, "also write the JSON document to this file");
  CLI11_PARSE(app, argc, argv);

  std::vector<std::string> graph_paths = SplitComma(graphs_arg);
  if (graph_paths.empty()) {
    for (const char* name : {"manhattan", "intel", "city10000"}) {
      graph_paths.push_back(data_dir + "/posegraph/sesync/" + name + ".g2o.gz");
    }
  }
  std::vector<OutlierMode> modes;
  for (const std::string& name : SplitComma(modes_arg)) {
    absl::StatusOr<OutlierMode> mode = adit::backend::ParseOutlierMode(name);
    if (!mode.ok()) {
      std::cerr << "data_association_bench: " << mode.status().message() << "\n";
      return 2;
    }
    modes.push_back(*mode);
  }
  std::vector<RobustMode> methods;
  for (const std::string& name : SplitComma(methods_arg)) {
    absl::StatusOr<RobustMode> method = adit::backend::ParseRobustMode(name);
    if (!method.ok()) {
      std::cerr << "data_association_bench: " << method.status().message() << "\n";
      return 2;
    }
    methods.push_back(*method);
  }
  if (modes.empty() || methods.empty() || outlier_counts.empty() || seeds < 1) {
    std::cerr << "data_association_bench: need at least one mode, method, outlier count and seed\n";
    return 2;
  }

  Json doc;
  doc["machine"] = MachineJson();
  doc["config"] = {{"outliers", outlier_counts},
                   {"modes", SplitComma(modes_arg)},
                   {"group_size", group_size},
                   {"local_window", local_window},
                   {"seeds", seeds},
                   {"methods", SplitComma(methods_arg)},
                   {"first_seed", first_seed},
                   {"robust_scale", robust_scale},
                   {"dcs_phi", dcs_phi},
                   {"judge_clusters", judge_clusters},
                   {"reject_cost", reject_cost},
                   {"chi2_gate", kChi2Gate3Dof},
                   {"max_seconds_per_run", max_seconds_per_run}};
  doc["graphs"] = Json::object();
  doc["runs"] = Json::array();
  doc["summary"] = Json::array();
  int failures = 0;

  for (const std::string& path : graph_paths) {
    CleanGraph clean;
    clean.path = path;
    clean.name = GraphName(path);
    if (doc["graphs"].contains(clean.name)) clean.name = path;  // two files of one name
    // The outlier-free optimum, timed like the runs.
    absl::Status status;
    absl::StatusOr<adit::core::PoseGraphFile> file = adit::core::ReadPoseGraphFile(path);
    absl::StatusOr<PoseGraph> graph = absl::UnknownError("not read");
    absl::StatusOr<GraphOptimizeResult> optimum = absl::UnknownError("not solved");
    double seconds = 0;
    if (!file.ok()) {
      status = file.status();
    } else if (graph = adit::backend::PoseGraphFromFile(*file); !graph.ok()) {
      status = graph.status();
    } else {
      GraphOptimizeOptions options;
      options.robust = RobustMode::kNone;
      const auto t0 = Clock::now();
      optimum = adit::backend::OptimizeGraph(*graph, options);
      seconds = SecondsSince(t0);
      status = optimum.status();
    }
    if (!status.ok()) {
      std::cerr << clean.name << ": " << status.message() << "\n";
      doc["graphs"][clean.name] = {{"path", path}, {"error", std::string(status.message())}};
      ++failures;
      continue;
    }
    clean.file = std::move(*file);
    clean.vertices = static_cast<int>(graph->nodes.size());
    for (const auto& e : clean.file.edges) {
      if (e.to - e.from != 1 && e.from - e.to != 1) ++clean.loop_closures;
    }
    clean.outlier_free_chi2 = optimum->final_chi2;
    clean.outlier_free_seconds = seconds;
    doc["graphs"][clean.name] = {{"path", path},
                                 {"vertices", clean.vertices},
                                 {"edges", clean.file.edges.size()},
                                 {"loop_closures", clean.loop_closures},
                                 {"outlier_free_chi2", clean.outlier_free_chi2},
                                 {"outlier_free_seconds", clean.outlier_free_seconds}};
    std::cerr << clean.name << " outlier-free: " << Fixed(seconds, 2) << " s, chi2 "
              << clean.outlier_free_chi2 << " (" << clean.vertices << " vertices, "
              << clean.file.edges.size() << " edges, " << clean.loop_closures
              << " loop closures)\n";

    for (int outliers : outlier_counts) {
      for (OutlierMode mode : modes) {
        std::map<RobustMode, Aggregate> aggregates;
        for (int seed = first_seed; seed < first_seed + seeds; ++seed) {
          const std::string label = clean.name + " " + adit::backend::ToString(mode) + " " +
                                    std::to_string(outliers) + " seed " + std::to_string(seed);
          Json base = {{"graph", clean.name},
                       {"outliers", outliers},
                       {"mode", adit::backend::ToString(mode)},
                       {"seed", seed}};
          adit::backend::CorruptOptions corrupt;
          corrupt.outliers = outliers;
          corrupt.mode = mode;
          corrupt.group_size = group_size;
          corrupt.local_window = local_window;
          corrupt.seed = static_cast<uint64_t>(seed);
          absl::StatusOr<adit::backend::CorruptResult> corrupted =
              adit::backend::CorruptGraph(clean.file, corrupt);
          absl::StatusOr<PoseGraph> corrupted_graph =
              corrupted.ok() ? adit::backend::PoseGraphFromFile(corrupted->graph)
                             : absl::StatusOr<PoseGraph>(corrupted.status());
          for (RobustMode method : methods) {
            Aggregate& agg = aggregates[method];
            Json run = base;
            run["method"] = adit::backend::ToString(method);
            if (agg.skipped) {
              run["skipped"] = true;
              doc["runs"].push_back(run);
              continue;
            }
            if (!corrupted_graph.ok()) {
              std::cerr << label << ": " << corrupted_graph.status().message() << "\n";
              run["error"] = std::string(corrupted_graph.status().message());
              doc["runs"].push_back(run);
              ++agg.errors;
              ++failures;
              continue;
            }
            GraphOptimizeOptions options;
            options.robust = method;
            options.robust_scale = robust_scale;
            options.dcs_phi = dcs_phi;
            options.association.reject_cost = reject_cost;
            options.association.judge_clusters = judge_clusters;
            PoseGraph input = *corrupted_graph;
            const auto t0 = Clock::now();
            absl::StatusOr<GraphOptimizeResult> result =
                adit::backend::OptimizeGraph(std::move(input), options);
            const double run_seconds = SecondsSince(t0);
            if (!result.ok()) {
              std::cerr << label << " " << adit::backend::ToString(method) << ": "
                        << result.status().message() << "\n";
              run["error"] = std::string(result.status().message());
              doc["runs"].push_back(run);
              ++agg.errors;
              ++failures;
              continue;
            }
            const Evaluation ev = Evaluate(result->graph, clean.file.edges.size(),
                                           corrupted->false_edge_indices);
            const bool decides = method == RobustMode::kLazy || method == RobustMode::kGnc;
            const int false_accepted = decides ? ev.false_active : ev.false_fitting;
            const int true_kept = decides ? ev.true_kept : ev.true_fitting;
            const double kept_fraction =
                clean.loop_closures > 0 ? static_cast<double>(true_kept) / clean.loop_closures
                                        : 1.0;
            const double chi2_ratio = ev.chi2_true / clean.outlier_free_chi2;
            const double time_ratio = run_seconds / clean.outlier_free_seconds;
            run["acceptance"] = decides ? "decision" : "chi2_gate";
            run["false_accepted"] = false_accepted;
            run["false_fitting"] = ev.false_fitting;
            run["true_kept"] = true_kept;
            run["true_total"] = clean.loop_closures;
            run["true_kept_fraction"] = kept_fraction;
            run["chi2_true"] = ev.chi2_true;
            run["chi2_ratio"] = chi2_ratio;
            run["final_chi2"] = result->final_chi2;
            run["iterations"] = result->iterations;
            run["converged"] = result->converged;
            run["seconds"] = run_seconds;
            run["time_ratio"] = time_ratio;
            run["search"] =
                method == RobustMode::kLazy ? SearchJson(*result, reject_cost) : Json(nullptr);
            if (method == RobustMode::kGnc) {
              run["gnc"] = {{"rounds", result->gnc_rounds}, {"converged", result->gnc_converged}};
            }
            doc["runs"].push_back(run);

            ++agg.runs;
            agg.sum_false_accepted += false_accepted;
            agg.max_false_accepted = std::max(agg.max_false_accepted, false_accepted);
            agg.sum_false_fitting += ev.false_fitting;
            agg.min_true_kept_fraction = std::min(agg.min_true_kept_fraction, kept_fraction);
            agg.max_chi2_ratio = std::max(agg.max_chi2_ratio, chi2_ratio);
            agg.sum_seconds += run_seconds;
            agg.sum_time_ratio += time_ratio;
            if (!(false_accepted == 0 && kept_fraction >= 0.99 && chi2_ratio <= 1.01)) {
              agg.every_seed_meets_goal = false;
            }

            std::cerr << label << " " << adit::backend::ToString(method) << ": "
                      << Fixed(run_seconds, 1) << " s, ";
            std::cerr << "false " << false_accepted << ", kept " << Fixed(100.0 * kept_fraction, 1)
                      << "%, chi2 x" << Fixed(chi2_ratio, 3) << "\n";
            if (max_seconds_per_run > 0 && run_seconds > max_seconds_per_run &&
                seed + 1 < first_seed + seeds) {
              agg.skipped = true;
              std::cerr << label << " " << adit::backend::ToString(method) << ": slower than "
                        << max_seconds_per_run << " s, skipping the remaining seeds\n";
            }
          }
        }
        for (RobustMode method : methods) {
          const Aggregate& agg = aggregates[method];
          Json s = {{"graph", clean.name},
                    {"outliers", outliers},
                    {"mode", adit::backend::ToString(mode)},
                    {"method", adit::backend::ToString(method)},
                    {"seeds_run", agg.runs},
                    {"errors", agg.errors},
                    {"skipped", agg.skipped}};
          if (agg.runs > 0) {
            s["acceptance"] = method == RobustMode::kLazy || method == RobustMode::kGnc
                                  ? "decision"
                                  : "chi2_gate";
            s["mean_false_accepted"] = agg.sum_false_accepted / agg.runs;
            s["max_false_accepted"] = agg.max_false_accepted;
            s["mean_false_fitting"] = agg.sum_false_fitting / agg.runs;
            s["min_true_kept_fraction"] = agg.min_true_kept_fraction;
            s["max_chi2_ratio"] = agg.max_chi2_ratio;
            s["mean_seconds"] = agg.sum_seconds / agg.runs;
            s["mean_time_ratio"] = agg.sum_time_ratio / agg.runs;
          }
          s["goal_met"] = agg.runs == seeds && agg.errors == 0 && !agg.skipped &&
                          agg.every_seed_meets_goal;
          doc["summary"].push_back(s);
        }
      }
    }
  }

  const std::string text = doc.dump(2);
  std::cout << text << std::endl;
  if (!out_path.empty()) {
    std::ofstream out(out_path);
    out << text << "\n";
    if (!out) {
      std::cerr << "data_association_bench: cannot write " << out_path << "\n";
      return 1;
    }
  }
  return failures == 0 ? 0 : 1;
}
