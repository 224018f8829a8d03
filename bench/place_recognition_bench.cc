// place_recognition_bench: how well the global search's place recognition finds where two
// robots' maps overlap (the join of the several-robots issue), measured on real logs with a
// ground truth. Each log is mapped once by the in-process pipeline (bench/slam_pipeline.h); its
// final graph is the truth (relations error 0.016-0.045 m on the shared logs). The submaps are
// cut into a first and a second half, as two robots that mapped one half each would hold; for
// every submap of the second half that has a partner in the first (a first-half submap whose
// descriptor centre lies within --partner-m of its own, by the truth), the global search's steps
// are replayed against the first half alone, as the join search does between two components:
//   * ranking: ring-key pre-selection, descriptor alignment, sorted by similarity; a hypothesis
//     is right when the true relative pose lies inside the verification window around its
//     guess. Reported: the rank of the first right one (recall at 1, 3, 5, 10, 20);
//   * verification: each of the best --verify hypotheses matched by
//     LoopClosureFinder::MatchPair in the global window (branch-and-bound, refinement, overlap);
//     a match is correct when within 0.3 m and 0.05 rad of the truth. Reported: score quantiles
//     of the correct and of the wrong matches, and how many of each pass the global thresholds.
// Prints one JSON object per log (and writes the array to --out).
#include <algorithm>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <vector>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "backend/backend_config.h"
#include "backend/loop_closure/loop_closure_finder.h"
#include "backend/loop_closure/submap_descriptor.h"
#include "bench/benchmark_logs.h"
#include "bench/slam_pipeline.h"
#include "core/carmen_reader.h"
#include "core/process_memory.h"

namespace {

using adit::backend::AlignDescriptors;
using adit::backend::DescriptorAlignment;
using adit::backend::RingKeyDistance;
using adit::backend::SubmapDescriptor;
using adit::core::Pose2;
using adit::core::SubmapId;

double Quantile(std::vector<double> v, double q) {
  if (v.empty()) return -1;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, size_t(q * double(v.size() - 1) + 0.5))];
}

nlohmann::ordered_json Quantiles(const std::vector<double>& v) {
  return {{"n", v.size()}, {"p10", Quantile(v, 0.1)}, {"p50", Quantile(v, 0.5)}, {"p90", Quantile(v, 0.9)}};
}

}  // namespace

int main(int argc, char** argv) {
  adit::core::ReturnLargeAllocationsToSystem();
  CLI::App app{"Place recognition of the global (join) search against a ground truth"};
  std::vector<std::string> logs, relations;
  std::string server_config, out;
  int verify = 10;
  double partner_m = 2.0;
  app.add_option("--log", logs, "CARMEN log(s); default ../shared/data/carmen/{intel,aces,fr079}.clf.gz");
  app.add_option("--server-config", server_config, "back-end JSON config (default: built-in)");
  app.add_option("--verify", verify, "hypotheses verified per submap (best by similarity)");
  app.add_option("--partner-m", partner_m, "a partner's descriptor centre within this of the submap's");
  app.add_option("--out", out, "also write the JSON array here");
  CLI11_PARSE(app, argc, argv);
  if (!adit::bench::ResolveBenchmarkLogs(&logs, &relations)) return 2;
  adit::backend::BackendConfig config;
  if (!server_config.empty()) {
    auto loaded = adit::backend::LoadBackendConfig(server_config);
    if (!loaded.ok()) {
      std::cerr << "error: " << loaded.status().message() << "\n";
      return 1;
    }
    config = *loaded;
  }
  const adit::backend::LoopClosureOptions& lc = config.loop_closure;
  adit::backend::SubmapDescriptorOptions dopt;
  dopt.num_rings = lc.descriptor_num_rings;
  dopt.num_sectors = lc.descriptor_num_sectors;
  dopt.max_radius_m = lc.descriptor_max_radius_m;
  nlohmann::ordered_json all = nlohmann::ordered_json::array();
  for (const std::string& path : logs) {
    auto log = adit::core::ReadCarmenLog(path);
    if (!log.ok()) {
      std::cerr << "error: " << log.status().message() << "\n";
      return 1;
    }
    adit::bench::PipelineOptions pipeline;
    pipeline.loop_closure_options = lc;
    pipeline.map_builder = config.map_builder;
    auto run = adit::bench::RunPipeline(log->scans, pipeline);
    if (!run.ok()) {
      std::cerr << "error: " << run.status().message() << "\n";
      return 1;
    }
    const adit::backend::MapSnapshot& truth = *run->snapshot;
    std::vector<SubmapId> ids;
    for (const auto& [id, s] : truth.submaps) {
      if (s != nullptr && truth.submap_poses.count(id)) ids.push_back(id);
    }
    const size_t half = ids.size() / 2;
    std::map<SubmapId, SubmapDescriptor> descriptors;
    for (const SubmapId& id : ids) descriptors[id] = SubmapDescriptor::Compute(*truth.submaps.at(id), dopt);
    adit::backend::LoopClosureFinder finder(lc);
    adit::backend::LoopClosureOptions relaxed_options = lc;
    relaxed_options.min_overlap_mean = 0;
    relaxed_options.min_overlap_fraction = 0;
    adit::backend::LoopClosureFinder relaxed(relaxed_options);
    std::vector<double> truth_scores, truth_fraction, truth_mean;
    const int separation = std::max(1, lc.descriptor_num_sectors / 6);
    std::vector<int> first_right;  // rank (0-based) of the first right hypothesis, -1 none
    std::vector<double> correct_scores, wrong_scores, best_correct_similarity;
    std::vector<double> correct_fraction, wrong_fraction, correct_mean, wrong_mean;
    int with_partner = 0, correct_strict = 0, wrong_strict = 0, best_of_verified_correct = 0,
        best_of_verified_wrong = 0;
    for (size_t j = half; j < ids.size(); ++j) {
      const SubmapId& bj = ids[j];
      const SubmapDescriptor& q = descriptors.at(bj);
      if (!q.valid()) continue;
      const Pose2& pose_j = truth.submap_poses.at(bj);
      // The nearest partner (by descriptor centres, in the truth).
      size_t partner = half;
      double partner_distance = partner_m;
      for (size_t i = 0; i < half; ++i) {
        const SubmapDescriptor& d = descriptors.at(ids[i]);
        if (!d.valid()) continue;
        const double distance = (truth.submap_poses.at(ids[i]) * d.center() - pose_j * q.center()).norm();
        if (distance <= partner_distance) {
          partner_distance = distance;
          partner = i;
        }
      }
      if (partner == half) continue;
      ++with_partner;
      {
        // The score of the partner pair at the true relative pose (a small window around it, no
        // thresholds): the ceiling of any verification.
        adit::backend::ConstraintProposal p;
        const Pose2 t = truth.submap_poses.at(ids[partner]).between(pose_j);
        if (relaxed.MatchPair(*truth.submaps.at(ids[partner]), *truth.submaps.at(bj), t, 0.1, 0.02, 0.0, &p)) {
          truth_scores.push_back(p.match_score);
          truth_fraction.push_back(p.overlap_fraction);
          truth_mean.push_back(p.overlap_mean);
        }
      }
      std::vector<std::pair<double, size_t>> ranked;
      for (size_t i = 0; i < half; ++i) {
        const SubmapDescriptor& d = descriptors.at(ids[i]);
        if (d.valid()) ranked.push_back({RingKeyDistance(d, q), i});
      }
      const size_t keep = std::min(ranked.size(), size_t(std::max(0, lc.global_preselect)));
      std::partial_sort(ranked.begin(), ranked.begin() + keep, ranked.end());
      ranked.resize(keep);
      struct Hyp {
        size_t i;
        DescriptorAlignment a;
      };
      std::vector<Hyp> hyps;
      for (const auto& [dist, i] : ranked) {
        for (const DescriptorAlignment& a : AlignDescriptors(descriptors.at(ids[i]), q,
                                                             std::max(1, lc.global_alignments_per_candidate),
                                                             separation)) {
          if (a.similarity >= lc.global_min_similarity) hyps.push_back({i, a});
        }
      }
      std::sort(hyps.begin(), hyps.end(), [](const Hyp& a, const Hyp& b) {
        return a.a.similarity > b.a.similarity || (a.a.similarity == b.a.similarity && a.i < b.i);
      });
      int rank = -1;
      for (size_t k = 0; k < hyps.size() && rank < 0; ++k) {
        const Pose2 t = truth.submap_poses.at(ids[hyps[k].i]).between(pose_j);
        const Pose2 d = hyps[k].a.from_to.between(t);
        const Eigen::Vector2d dt = t.translation() - hyps[k].a.from_to.translation();
        if (std::abs(dt.x()) <= lc.global_linear_window_m && std::abs(dt.y()) <= lc.global_linear_window_m &&
            std::abs(d.theta()) <= lc.global_angular_window_rad) {
          rank = int(k);
          best_correct_similarity.push_back(hyps[k].a.similarity);
        }
      }
      first_right.push_back(rank);
      double best_score = -1;
      bool best_correct = false;
      for (size_t k = 0; k < hyps.size() && int(k) < verify; ++k) {
        const adit::core::Submap& from = *truth.submaps.at(ids[hyps[k].i]);
        adit::backend::ConstraintProposal p;
        if (!finder.MatchPair(from, *truth.submaps.at(bj), hyps[k].a.from_to, lc.global_linear_window_m,
                              lc.global_angular_window_rad, lc.min_score, &p)) {
          continue;
        }
        const Pose2 t = truth.submap_poses.at(from.id).between(pose_j);
        const Pose2 d = p.constraint.from_to.between(t);
        const bool correct = d.translation().norm() <= 0.3 && std::abs(d.theta()) <= 0.05;
        (correct ? correct_scores : wrong_scores).push_back(p.match_score);
        (correct ? correct_fraction : wrong_fraction).push_back(p.overlap_fraction);
        (correct ? correct_mean : wrong_mean).push_back(p.overlap_mean);
        if (p.match_score >= lc.global_min_score) ++(correct ? correct_strict : wrong_strict);
        if (p.match_score > best_score) {
          best_score = p.match_score;
          best_correct = correct;
        }
      }
      if (best_score >= 0) ++(best_correct ? best_of_verified_correct : best_of_verified_wrong);
    }
    // The reference: every submap against the preceding one at the truth (by construction the
    // same place): what a true match of this log's submaps scores.
    std::vector<double> previous_score, previous_fraction, previous_mean;
    for (size_t j = 1; j < ids.size(); ++j) {
      if (ids[j].robot != ids[j - 1].robot) continue;
      adit::backend::ConstraintProposal p;
      const Pose2 t = truth.submap_poses.at(ids[j - 1]).between(truth.submap_poses.at(ids[j]));
      if (relaxed.MatchPair(*truth.submaps.at(ids[j - 1]), *truth.submaps.at(ids[j]), t, 0.1, 0.02, 0.0, &p)) {
        previous_score.push_back(p.match_score);
        previous_fraction.push_back(p.overlap_fraction);
        previous_mean.push_back(p.overlap_mean);
      }
    }
    const auto recall = [&](int k) {
      return std::count_if(first_right.begin(), first_right.end(), [&](int r) { return r >= 0 && r < k; });
    };
    std::string name = std::filesystem::path(path).filename().string();
    name = name.substr(0, name.find('.'));
    nlohmann::ordered_json r = {
        {"log", name},
        {"submaps", ids.size()},
        {"second_half", ids.size() - half},
        {"with_partner", with_partner},
        {"recall_at", {{"1", recall(1)}, {"3", recall(3)}, {"5", recall(5)}, {"10", recall(10)}, {"20", recall(20)},
                       {"any", recall(1 << 30)}}},
        {"previous_at_truth", {{"score", Quantiles(previous_score)}, {"overlap_fraction", Quantiles(previous_fraction)},
                               {"overlap_mean", Quantiles(previous_mean)}}},
        {"partner_at_truth", {{"score", Quantiles(truth_scores)}, {"overlap_fraction", Quantiles(truth_fraction)},
                              {"overlap_mean", Quantiles(truth_mean)}}},
        {"similarity_of_first_right", Quantiles(best_correct_similarity)},
        {"verified", verify},
        {"correct_matches", {{"score", Quantiles(correct_scores)}, {"overlap_fraction", Quantiles(correct_fraction)},
                             {"overlap_mean", Quantiles(correct_mean)}}},
        {"wrong_matches", {{"score", Quantiles(wrong_scores)}, {"overlap_fraction", Quantiles(wrong_fraction)},
                           {"overlap_mean", Quantiles(wrong_mean)}}},
        {"correct_at_global_min_score", correct_strict},
        {"wrong_at_global_min_score", wrong_strict},
        {"best_verified_is_correct", best_of_verified_correct},
        {"best_verified_is_wrong", best_of_verified_wrong},
    };
    std::cout << r.dump() << std::endl;
    all.push_back(r);
  }
  if (!out.empty()) std::ofstream(out) << all.dump(2) << "\n";
  return 0;
}
