// place_recognition_bench: how well the global search's place recognition finds where two
// robots' maps overlap (the join of the several-robots issue), measured on real logs with a
// ground truth. Each log is mapped once by the in-process pipeline (testing/slam_pipeline.h); its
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
//     of the correct and of the wrong matches, and how many of each pass the global thresholds;
//   * the join's neighbourhood check (map_agreement.h): for the partner at the truth and every
//     verified match, how the second-half submap and its preceding ones lie on the first half's
//     submaps near where the match puts them (known share, contradicted share, mean), and how
//     many correct and wrong matches pass the join rule of the config (JoinAlignmentPasses). --relaxed-verify verifies without the
//     overlap thresholds, as the join search does.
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
#include "backend/loop_closure/map_agreement.h"
#include "backend/loop_closure/submap_descriptor.h"
#include "bench/benchmark_logs.h"
#include "bench/stats.h"
#include "testing/slam_pipeline.h"
#include "core/carmen_reader.h"
#include "core/matching/point_cloud_filter.h"
#include "core/process_memory.h"

namespace {

using adit::backend::AlignDescriptors;
using adit::backend::DescriptorAlignment;
using adit::backend::RingKeyDistance;
using adit::backend::SubmapDescriptor;
using adit::bench::Percentile;
using adit::core::Pose2;
using adit::core::SubmapId;

// -1 for no samples.
nlohmann::ordered_json Quantiles(const std::vector<double>& v) {
  auto q = [&v](double p) { return v.empty() ? -1.0 : Percentile(v, p); };
  return {{"n", v.size()}, {"p10", q(0.1)}, {"p50", q(0.5)}, {"p90", q(0.9)}};
}

}  // namespace

int main(int argc, char** argv) {
  adit::core::ReturnLargeAllocationsToSystem();
  CLI::App app{"Place recognition of the global (join) search against a ground truth"};
  std::vector<std::string> logs, relations;
  std::string server_config, out;
  int verify = 10;
  double partner_m = 2.0;
  int neighbourhood = -1;  // -1: the config's join_neighbourhood_* values
  double neighbourhood_radius_m = -1;
  int neighbourhood_old = -1;
  bool relaxed_verify = false;
  int tolerance_cells = 0;  // the server dilates nothing
  bool truth_chain = false;
  double free_probability = -1;  // -1: the config's join_free_probability
  app.add_option("--log", logs, "CARMEN log(s); default ../shared/data/carmen/{intel,aces,fr079}.clf.gz");
  app.add_option("--server-config", server_config, "back-end JSON config (default: built-in)");
  app.add_option("--verify", verify, "hypotheses verified per submap (best by similarity)");
  app.add_option("--partner-m", partner_m, "a partner's descriptor centre within this of the submap's");
  app.add_option("--neighbourhood", neighbourhood, "preceding submaps of the new robot in the neighbourhood agreement");
  app.add_option("--neighbourhood-radius-m", neighbourhood_radius_m, "old submaps within this of the new submap's centre");
  app.add_option("--neighbourhood-old", neighbourhood_old, "at most this many old submaps, nearest first");
  app.add_option("--tolerance-cells", tolerance_cells, "old cells dilated by this many cells");
  app.add_option("--free-probability", free_probability, "a known cell below this probability contradicts");
  app.add_flag("--truth-chain", truth_chain, "place the preceding submaps by the truth, not the front-end's poses");
  app.add_flag("--relaxed-verify", relaxed_verify, "verify without the overlap thresholds (every match reported)");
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
  if (neighbourhood < 0) neighbourhood = lc.join.neighbourhood_preceding;
  if (neighbourhood_radius_m < 0) neighbourhood_radius_m = lc.join.neighbourhood_radius_m;
  if (neighbourhood_old < 0) neighbourhood_old = lc.join.neighbourhood_max_submaps;
  if (free_probability < 0) free_probability = lc.join.free_probability;
  adit::backend::SubmapDescriptorOptions dopt;
  dopt.num_rings = lc.descriptor.num_rings;
  dopt.num_sectors = lc.descriptor.num_sectors;
  dopt.max_radius_m = lc.descriptor.max_radius_m;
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
    relaxed_options.verification.min_overlap_mean = 0;
    relaxed_options.verification.min_overlap_fraction = 0;
    adit::backend::LoopClosureFinder relaxed(relaxed_options);
    // Per submap: its decoded cells and its voxel-filtered points, for the agreement (the
    // product's EvaluateMapAgreement; the neighbourhoods chosen here by the truth).
    std::map<SubmapId, std::vector<uint8_t>> cells;
    std::map<SubmapId, adit::core::PointCloud2> points;
    for (const SubmapId& id : ids) {
      const adit::core::Submap& s = *truth.submaps.at(id);
      cells[id] = adit::backend::DilateCells(s.grid_geometry, s.grid_cells.Decode(), tolerance_cells);
      adit::core::VoxelFilter(s.points, lc.matching.refine_points_voxel_m, &points[id]);
    }
    // The new side: submap j and up to k preceding second-half submaps, in j's frame.
    const auto news_for = [&](size_t j, int k) {
      std::vector<adit::backend::PlacedPoints> out;
      for (int b = 0; b <= k && j >= half + size_t(b); ++b) {
        const SubmapId& id = ids[j - size_t(b)];
        if (id.robot != ids[j].robot) break;
        // As the join search has them: by the chain of the new robot's own estimate, here its
        // front-end's poses (no loop closed yet), or (--truth-chain) by the truth.
        const Pose2 placed = truth_chain ? truth.submap_poses.at(ids[j]).between(truth.submap_poses.at(id))
                                         : truth.submaps.at(ids[j])->local_pose.between(truth.submaps.at(id)->local_pose);
        out.push_back({placed, &points.at(id)});
      }
      return out;
    };
    // The old side near where a hypothesis puts j (old_from_j): first-half submaps by centre.
    const auto olds_for = [&](const Pose2& old_from_j, size_t j) {
      const Eigen::Vector2d c = old_from_j * descriptors.at(ids[j]).center();
      std::vector<std::pair<double, size_t>> near;
      for (size_t i = 0; i < half; ++i) {
        if (cells.at(ids[i]).empty() || !descriptors.at(ids[i]).valid()) continue;
        const double d = (truth.submap_poses.at(ids[i]) * descriptors.at(ids[i]).center() - c).norm();
        if (d <= neighbourhood_radius_m) near.push_back({d, i});
      }
      std::sort(near.begin(), near.end());
      if (int(near.size()) > neighbourhood_old) near.resize(size_t(std::max(0, neighbourhood_old)));
      std::vector<adit::backend::PlacedCells> out;
      for (const auto& [d, i] : near) {
        out.push_back({truth.submap_poses.at(ids[i]), &truth.submaps.at(ids[i])->grid_geometry, cells.at(ids[i]).data()});
      }
      return out;
    };
    std::vector<double> truth_nb_mean, truth_nb_known, truth_nb_contra, truth_nb0_mean;
    std::vector<double> correct_nb_mean, correct_nb_known, correct_nb_contra, correct_nb0_mean;
    std::vector<double> wrong_nb_mean, wrong_nb_known, wrong_nb_contra, wrong_nb0_mean;
    // The new robot's own consistency at j: submap j's points on its preceding submaps' cells
    // (same chain): what a true alignment's contradiction looks like in this place and map.
    std::vector<double> truth_self, correct_self, wrong_self;
    const auto self_contradicted = [&](size_t j) {
      std::vector<adit::backend::PlacedCells> olds;
      for (int b = 1; b <= neighbourhood && j >= half + size_t(b); ++b) {
        const SubmapId& id = ids[j - size_t(b)];
        const Pose2 placed = truth_chain ? truth.submap_poses.at(ids[j]).between(truth.submap_poses.at(id))
                                         : truth.submaps.at(ids[j])->local_pose.between(truth.submaps.at(id)->local_pose);
        olds.push_back({placed, &truth.submaps.at(id)->grid_geometry, cells.at(id).data()});
      }
      const std::vector<adit::backend::PlacedPoints> self{{Pose2(), &points.at(ids[j])}};
      return adit::backend::EvaluateMapAgreement(Pose2(), self, olds, free_probability).contradicted_fraction();
    };
    const auto agreement = [&](const Pose2& old_from_j, size_t j, std::vector<double>* mean,
                               std::vector<double>* known, std::vector<double>* contra,
                               std::vector<double>* mean0) {
      const std::vector<adit::backend::PlacedCells> olds = olds_for(old_from_j, j);
      const adit::backend::MapAgreement a =
          adit::backend::EvaluateMapAgreement(old_from_j, news_for(j, neighbourhood), olds, free_probability);
      mean->push_back(a.mean());
      known->push_back(a.known_fraction());
      contra->push_back(a.contradicted_fraction());
      mean0->push_back(adit::backend::EvaluateMapAgreement(old_from_j, news_for(j, 0), olds, free_probability).mean());
    };
    std::vector<double> truth_scores, truth_fraction, truth_mean;
    const int separation = std::max(1, lc.descriptor.num_sectors / 6);
    std::vector<int> first_right;  // rank (0-based) of the first right hypothesis, -1 none
    std::vector<double> correct_scores, wrong_scores, best_correct_similarity;
    std::vector<double> correct_fraction, wrong_fraction, correct_mean, wrong_mean;
    int correct_join = 0, wrong_join = 0;  // pass the join rule (score and neighbourhood)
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
        agreement(pose_j, j, &truth_nb_mean, &truth_nb_known, &truth_nb_contra, &truth_nb0_mean);
        truth_self.push_back(self_contradicted(j));
      }
      std::vector<std::pair<double, size_t>> ranked;
      for (size_t i = 0; i < half; ++i) {
        const SubmapDescriptor& d = descriptors.at(ids[i]);
        if (d.valid()) ranked.push_back({RingKeyDistance(d, q), i});
      }
      const size_t keep = std::min(ranked.size(), size_t(std::max(0, lc.global.preselect)));
      std::partial_sort(ranked.begin(), ranked.begin() + keep, ranked.end());
      ranked.resize(keep);
      struct Hyp {
        size_t i;
        DescriptorAlignment a;
      };
      std::vector<Hyp> hyps;
      for (const auto& [dist, i] : ranked) {
        for (const DescriptorAlignment& a : AlignDescriptors(descriptors.at(ids[i]), q,
                                                             std::max(1, lc.global.alignments_per_candidate),
                                                             separation)) {
          if (a.similarity >= lc.global.min_similarity) hyps.push_back({i, a});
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
        if (std::abs(dt.x()) <= lc.global.linear_window_m && std::abs(dt.y()) <= lc.global.linear_window_m &&
            std::abs(d.theta()) <= lc.global.angular_window_rad) {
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
        if (!(relaxed_verify ? relaxed : finder)
                 .MatchPair(from, *truth.submaps.at(bj), hyps[k].a.from_to, lc.global.linear_window_m,
                            lc.global.angular_window_rad, lc.verification.min_score, &p)) {
          continue;
        }
        const Pose2 t = truth.submap_poses.at(from.id).between(pose_j);
        const Pose2 d = p.constraint.from_to.between(t);
        const bool correct = d.translation().norm() <= 0.3 && std::abs(d.theta()) <= 0.05;
        (correct ? correct_scores : wrong_scores).push_back(p.match_score);
        (correct ? correct_fraction : wrong_fraction).push_back(p.overlap_fraction);
        (correct ? correct_mean : wrong_mean).push_back(p.overlap_mean);
        if (p.match_score >= lc.join.min_score) {
          const std::vector<adit::backend::PlacedCells> olds =
              olds_for(truth.submap_poses.at(from.id) * p.constraint.from_to, j);
          const adit::backend::MapAgreement a = adit::backend::EvaluateMapAgreement(
              truth.submap_poses.at(from.id) * p.constraint.from_to, news_for(j, neighbourhood), olds,
              free_probability);
          if (adit::backend::JoinAlignmentPasses(lc, p.match_score, a)) ++(correct ? correct_join : wrong_join);
        }
        (correct ? correct_self : wrong_self).push_back(self_contradicted(j));
        if (correct) {
          agreement(truth.submap_poses.at(from.id) * p.constraint.from_to, j, &correct_nb_mean, &correct_nb_known,
                    &correct_nb_contra, &correct_nb0_mean);
        } else {
          agreement(truth.submap_poses.at(from.id) * p.constraint.from_to, j, &wrong_nb_mean, &wrong_nb_known,
                    &wrong_nb_contra, &wrong_nb0_mean);
        }
        if (p.match_score >= lc.global.min_score) ++(correct ? correct_strict : wrong_strict);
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
        {"neighbourhood", {{"preceding", neighbourhood}, {"radius_m", neighbourhood_radius_m},
                           {"tolerance_cells", tolerance_cells}, {"truth_chain", truth_chain},
                           {"free_probability", free_probability},
                           {"old_submaps", neighbourhood_old}}},
        {"partner_at_truth_neighbourhood", {{"mean", Quantiles(truth_nb_mean)}, {"known", Quantiles(truth_nb_known)},
                                            {"contradicted", Quantiles(truth_nb_contra)},
                                            {"mean_new_submap_only", Quantiles(truth_nb0_mean)}}},
        {"correct_neighbourhood", {{"mean", Quantiles(correct_nb_mean)}, {"known", Quantiles(correct_nb_known)},
                                   {"contradicted", Quantiles(correct_nb_contra)},
                                   {"mean_new_submap_only", Quantiles(correct_nb0_mean)}}},
        {"wrong_neighbourhood", {{"mean", Quantiles(wrong_nb_mean)}, {"known", Quantiles(wrong_nb_known)},
                                 {"contradicted", Quantiles(wrong_nb_contra)},
                                 {"mean_new_submap_only", Quantiles(wrong_nb0_mean)}}},
        {"correct_passing_join_rule", correct_join},
        {"wrong_passing_join_rule", wrong_join},
        {"correct_at_global_min_score", correct_strict},
        {"wrong_at_global_min_score", wrong_strict},
        {"best_verified_is_correct", best_of_verified_correct},
        {"best_verified_is_wrong", best_of_verified_wrong},
    };
    std::cout << r.dump() << std::endl;
    // Every match's neighbourhood figures, for choosing a rule offline (--out only).
    r["samples"] = {{"truth", {{"mean", truth_nb_mean}, {"contradicted", truth_nb_contra}, {"known", truth_nb_known},
                               {"self", truth_self}}},
                    {"correct", {{"mean", correct_nb_mean}, {"contradicted", correct_nb_contra},
                                 {"known", correct_nb_known}, {"score", correct_scores}, {"self", correct_self}}},
                    {"wrong", {{"mean", wrong_nb_mean}, {"contradicted", wrong_nb_contra},
                               {"known", wrong_nb_known}, {"score", wrong_scores}, {"self", wrong_self}}}};
    all.push_back(r);
  }
  if (!out.empty()) std::ofstream(out) << all.dump(2) << "\n";
  return 0;
}
