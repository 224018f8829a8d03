// posegraph_bench: every 2-D pose graph in DATA/posegraph (sesync/*.g2o.gz, vertigo/*.g2o.gz,
// isam/*.txt.gz) with each initialisation (chordal, odometry, and given where the file has
// vertices for every node); prints one JSON object per graph × init and a summary line with the
// summed time per init and how many graphs reached the best known χ² (to 1e-5 relative).
// Usage: posegraph_bench [--data DIR] [--init chordal,odometry,given] [--filter SUBSTRING]
//                        [--repeat N]
#include <algorithm>
#include <filesystem>
#include <iostream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "backend/graph_optimize.h"
#include "core/g2o_io.h"
#include "testing/source_dir.h"

namespace {

namespace fs = std::filesystem;
using adit::backend::GraphOptimizeOptions;
using adit::backend::GraphOptimizeResult;
using adit::backend::InitMethod;

// Lowest g2o χ² any solver reached on these files (issue 3).
const std::map<std::string, double>& BestKnownChi2() {
  static const std::map<std::string, double> best = {
      {"sesync/intel.g2o.gz", 45.0047},       {"sesync/CSAIL.g2o.gz", 40.5551},
      {"sesync/manhattan.g2o.gz", 3549.04},   {"sesync/city10000.g2o.gz", 511.985},
      {"sesync/kitti_00.g2o.gz", 98.322},     {"sesync/kitti_02.g2o.gz", 78.7643},
      {"sesync/kitti_05.g2o.gz", 157.104},
  };
  return best;
}

std::vector<std::string> GraphFiles(const fs::path& posegraph_dir) {
  std::vector<std::string> out;
  for (const char* sub : {"sesync", "vertigo", "isam"}) {
    const fs::path dir = posegraph_dir / sub;
    if (!fs::is_directory(dir)) continue;
    std::vector<std::string> names;
    for (const auto& entry : fs::directory_iterator(dir)) {
      const std::string name = entry.path().filename().string();
      const bool g2o = name.ends_with(".g2o.gz") || name.ends_with(".g2o");
      const bool isam = name.ends_with(".txt.gz") || name.ends_with(".txt");
      if (g2o || isam) names.push_back(std::string(sub) + "/" + name);
    }
    std::sort(names.begin(), names.end());
    out.insert(out.end(), names.begin(), names.end());
  }
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"pose-graph optimisation benchmark (prints JSON)"};
  std::string data_dir = std::string(ADIT_SOURCE_DIR) + "/../shared/data";
  std::string inits = "chordal,odometry,given";
  std::string filter;
  int repeat = 1;
  std::string sparse = "eigen";
  app.add_option("--data", data_dir, "data folder holding posegraph/ (default ../shared/data)");
  app.add_option("--init", inits, "comma-separated initialisations");
  app.add_option("--filter", filter, "only graphs whose path contains this");
  app.add_option("--repeat", repeat, "runs per graph x init; the fastest is reported");
  app.add_option("--sparse", sparse, "sparse Cholesky: eigen (default) or suitesparse")
      ->check(CLI::IsMember({"eigen", "suitesparse"}));
  CLI11_PARSE(app, argc, argv);

  std::vector<InitMethod> methods;
  std::stringstream ss(inits);
  for (std::string name; std::getline(ss, name, ',');) {
    absl::StatusOr<InitMethod> m = adit::backend::ParseInitMethod(name);
    if (!m.ok()) {
      std::cerr << "posegraph_bench: " << m.status().message() << "\n";
      return 2;
    }
    methods.push_back(*m);
  }
  const fs::path posegraph_dir = fs::path(data_dir) / "posegraph";
  const std::vector<std::string> files = GraphFiles(posegraph_dir);
  if (files.empty()) {
    std::cerr << "posegraph_bench: no graphs under " << posegraph_dir << "\n";
    return 1;
  }
  std::map<std::string, double> seconds_by_init;
  std::map<std::string, int> reached_by_init, known_by_init;
  int failures = 0;
  for (const std::string& file : files) {
    if (!filter.empty() && file.find(filter) == std::string::npos) continue;
    // Whether every node has a vertex: decides if "given" applies.
    absl::StatusOr<adit::core::PoseGraphFile> parsed =
        adit::core::ReadPoseGraphFile((posegraph_dir / file).string());
    if (!parsed.ok()) {
      std::cout << nlohmann::json{{"graph", file}, {"error", std::string(parsed.status().message())}}.dump()
                << std::endl;
      ++failures;
      continue;
    }
    absl::StatusOr<adit::backend::PoseGraph> pg = adit::backend::PoseGraphFromFile(*parsed);
    bool has_vertices = pg.ok() && !pg->nodes.empty();
    if (pg.ok()) {
      for (const auto& [id, node] : pg->nodes) has_vertices = has_vertices && node.has_pose;
    }
    for (InitMethod method : methods) {
      if (method == InitMethod::kGiven && !has_vertices) continue;
      GraphOptimizeOptions options;
      options.init = method;
      options.solve.sparse_library = sparse == "eigen"
                                         ? adit::backend::SolveOptions::SparseLibrary::kEigen
                                         : adit::backend::SolveOptions::SparseLibrary::kSuiteSparse;
      absl::StatusOr<GraphOptimizeResult> best;
      for (int r = 0; r < std::max(1, repeat); ++r) {
        absl::StatusOr<GraphOptimizeResult> result =
            adit::backend::OptimizeGraphFile((posegraph_dir / file).string(), options);
        if (!result.ok() || !best.ok() || result->seconds_total < best->seconds_total) {
          best = std::move(result);
        }
        if (!best.ok()) break;
      }
      nlohmann::json j;
      j["graph"] = file;
      j["init"] = adit::backend::ToString(method);
      if (!best.ok()) {
        j["error"] = std::string(best.status().message());
        std::cout << j.dump() << std::endl;
        ++failures;
        continue;
      }
      j["vertices"] = best->vertices;
      j["edges"] = best->edges;
      j["initial_chi2"] = best->initial_chi2;
      j["final_chi2"] = best->final_chi2;
      j["iterations"] = best->iterations;
      j["converged"] = best->converged;
      j["seconds_read"] = best->seconds_read;
      j["seconds_init"] = best->seconds_init;
      j["seconds_solve"] = best->seconds_solve;
      j["seconds_total"] = best->seconds_total;
      const std::string init_name = adit::backend::ToString(method);
      seconds_by_init[init_name] += best->seconds_total;
      const auto known = BestKnownChi2().find(file);
      if (known != BestKnownChi2().end()) {
        const double rel = (best->final_chi2 - known->second) / known->second;
        j["best_known_chi2"] = known->second;
        j["relative_gap"] = rel;
        j["reached_best"] = rel <= 1e-5;
        ++known_by_init[init_name];
        if (rel <= 1e-5) ++reached_by_init[init_name];
      }
      std::cout << j.dump() << std::endl;
    }
  }
  nlohmann::json summary;
  summary["summary"] = true;
  for (const auto& [name, seconds] : seconds_by_init) {
    summary["seconds_total_" + name] = seconds;
    summary["reached_best_" + name] =
        std::to_string(reached_by_init[name]) + "/" + std::to_string(known_by_init[name]);
  }
  summary["failures"] = failures;
  std::cout << summary.dump() << std::endl;
  return failures == 0 ? 0 : 1;
}
