#include "backend/backend_config.h"

#include <vector>

#include "absl/strings/str_cat.h"
#include "core/options_json.h"

namespace adit::backend {

namespace {

// MapBuilderOptions as it appears in JSON (the data-association search's main knobs are keys).
// Always made by ToJsonView, so the defaults live in MapBuilderOptions alone.
struct MapBuilderJson {
  bool optimize;
  bool search_loop_closures;
  int update_max_iterations;
  int full_max_iterations;
  double reject_cost;
  int max_expansions_per_update;
  int max_solves_per_update;
  double max_seconds_per_update;
  bool backtracking;
  bool require_support;
  bool estimate_scale;
  int rematch_per_update;
  int max_deferred_solves;
  int backlog_local_solve_nodes;
};

const std::vector<core::OptionField<MapBuilderJson>>& MapBuilderFields() {
  using O = MapBuilderJson;
  static const std::vector<core::OptionField<MapBuilderJson>> fields = {
      {"optimize", &O::optimize},
      {"search_loop_closures", &O::search_loop_closures},
      {"update_max_iterations", &O::update_max_iterations},
      {"full_max_iterations", &O::full_max_iterations},
      {"reject_cost", &O::reject_cost},
      {"max_expansions_per_update", &O::max_expansions_per_update},
      {"max_solves_per_update", &O::max_solves_per_update},
      {"max_seconds_per_update", &O::max_seconds_per_update},
      {"backtracking", &O::backtracking},
      {"require_support", &O::require_support},
      {"estimate_scale", &O::estimate_scale},
      {"rematch_per_update", &O::rematch_per_update},
      {"max_deferred_solves", &O::max_deferred_solves},
      {"backlog_local_solve_nodes", &O::backlog_local_solve_nodes},
  };
  return fields;
}

const std::vector<core::OptionField<LoopClosureOptions>>& LoopClosureFields() {
  using O = LoopClosureOptions;
  static const std::vector<core::OptionField<LoopClosureOptions>> fields = {
      {"matcher_threads", &O::matcher_threads},
      {"always_match_previous", &O::always_match_previous},
      {"search_radius_base_m", &O::search_radius_base_m},
      {"search_radius_per_m", &O::search_radius_per_m},
      {"max_search_radius_m", &O::max_search_radius_m},
      {"inter_robot_search_radius_m", &O::inter_robot_search_radius_m},
      {"max_candidates", &O::max_candidates},
      {"search_points_max_length_m", &O::search_points_max_length_m},
      {"search_points_min_num", &O::search_points_min_num},
      {"refine_points_voxel_m", &O::refine_points_voxel_m},
      {"angular_step_rad", &O::angular_step_rad},
      {"guess_penalty", &O::guess_penalty},
      {"branch_and_bound_depth", &O::branch_and_bound_depth},
      {"max_search_evaluated", &O::max_search_evaluated},
      {"linear_window_base_m", &O::linear_window_base_m},
      {"linear_window_per_m", &O::linear_window_per_m},
      {"max_linear_window_m", &O::max_linear_window_m},
      {"graph_edge_cost_m", &O::graph_edge_cost_m},
      {"previous_linear_window_m", &O::previous_linear_window_m},
      {"angular_window_base_rad", &O::angular_window_base_rad},
      {"angular_window_per_m", &O::angular_window_per_m},
      {"max_angular_window_rad", &O::max_angular_window_rad},
      {"previous_angular_window_rad", &O::previous_angular_window_rad},
      {"min_score", &O::min_score},
      {"min_score_previous", &O::min_score_previous},
      {"min_overlap_mean", &O::min_overlap_mean},
      {"min_overlap_fraction", &O::min_overlap_fraction},
      {"max_near_candidates", &O::max_near_candidates},
      {"near_graph_path_m", &O::near_graph_path_m},
      {"covariance_inflation", &O::covariance_inflation},
      {"min_sigma_translation_m", &O::min_sigma_translation_m},
      {"min_sigma_rotation_rad", &O::min_sigma_rotation_rad},
      {"ceres_translation_weight", &O::ceres_translation_weight},
      {"ceres_rotation_weight", &O::ceres_rotation_weight},
      {"cache_capacity", &O::cache_capacity},
      {"cache_max_mb", &O::cache_max_mb},
      {"global_search_every", &O::global_search_every},
      {"join_search_every", &O::join_search_every},
      {"join_neighbourhood_preceding", &O::join_neighbourhood_preceding},
      {"join_neighbourhood_radius_m", &O::join_neighbourhood_radius_m},
      {"join_neighbourhood_max_submaps", &O::join_neighbourhood_max_submaps},
      {"join_min_score", &O::join_min_score},
      {"join_min_known_fraction", &O::join_min_known_fraction},
      {"join_max_contradicted", &O::join_max_contradicted},
      {"join_sharp_min_mean", &O::join_sharp_min_mean},
      {"join_sharp_max_contradicted", &O::join_sharp_max_contradicted},
      {"join_sharp_min_known_fraction", &O::join_sharp_min_known_fraction},
      {"join_tolerance_cells", &O::join_tolerance_cells},
      {"join_free_probability", &O::join_free_probability},
      {"join_cells_cache_mb", &O::join_cells_cache_mb},
      {"global_preselect", &O::global_preselect},
      {"global_alignments_per_candidate", &O::global_alignments_per_candidate},
      {"global_max_candidates", &O::global_max_candidates},
      {"global_min_similarity", &O::global_min_similarity},
      {"global_linear_window_m", &O::global_linear_window_m},
      {"global_angular_window_rad", &O::global_angular_window_rad},
      {"global_min_score", &O::global_min_score},
      {"global_min_overlap_mean", &O::global_min_overlap_mean},
      {"global_consistency_m", &O::global_consistency_m},
      {"global_consistency_rad", &O::global_consistency_rad},
      {"global_ambiguity_margin", &O::global_ambiguity_margin},
      {"global_support", &O::global_support},
      {"descriptor_num_rings", &O::descriptor_num_rings},
      {"descriptor_num_sectors", &O::descriptor_num_sectors},
      {"descriptor_max_radius_m", &O::descriptor_max_radius_m},
  };
  return fields;
}

MapBuilderJson ToJsonView(const MapBuilderOptions& o) {
  return MapBuilderJson{o.optimize, o.search_loop_closures, o.update_max_iterations,
                        o.full_max_iterations, o.association.reject_cost,
                        o.association.max_expansions_per_update,
                        o.association.max_solves_per_update,
                        o.association.max_seconds_per_update, o.association.backtracking,
                        o.association.require_support, o.association.estimate_scale,
                        o.rematch_per_update, o.max_deferred_solves, o.backlog_local_solve_nodes};
}

void FromJsonView(const MapBuilderJson& j, MapBuilderOptions* o) {
  o->optimize = j.optimize;
  o->search_loop_closures = j.search_loop_closures;
  o->update_max_iterations = j.update_max_iterations;
  o->full_max_iterations = j.full_max_iterations;
  o->association.reject_cost = j.reject_cost;
  o->association.max_expansions_per_update = j.max_expansions_per_update;
  o->association.max_solves_per_update = j.max_solves_per_update;
  o->association.max_seconds_per_update = j.max_seconds_per_update;
  o->association.backtracking = j.backtracking;
  o->association.require_support = j.require_support;
  o->association.estimate_scale = j.estimate_scale;
  o->rematch_per_update = j.rematch_per_update;
  o->max_deferred_solves = j.max_deferred_solves;
  o->backlog_local_solve_nodes = j.backlog_local_solve_nodes;
}

absl::Status Bad(const char* section, const char* key, const char* why) {
  return absl::InvalidArgumentError(absl::StrCat(section, ".", key, ": ", why));
}

}  // namespace

absl::Status BackendConfig::Validate() const {
  if (absl::Status s = core::CheckNonNegative(ToJsonView(map_builder), MapBuilderFields(), "map_builder.");
      !s.ok()) {
    return s;
  }
  if (absl::Status s = core::CheckNonNegative(loop_closure, LoopClosureFields(), "loop_closure.");
      !s.ok()) {
    return s;
  }
  const LoopClosureOptions& l = loop_closure;
  if (!(map_builder.association.reject_cost > 0)) return Bad("map_builder", "reject_cost", "must be > 0");
  if (map_builder.full_max_iterations < 1) return Bad("map_builder", "full_max_iterations", "must be >= 1");
  if (map_builder.max_deferred_solves < 0) return Bad("map_builder", "max_deferred_solves", "must be >= 0");
  if (l.matcher_threads < 1 || l.matcher_threads > 64) {
    return Bad("loop_closure", "matcher_threads", "must be in [1, 64]");
  }
  if (l.branch_and_bound_depth < 1 || l.branch_and_bound_depth > 12) {
    return Bad("loop_closure", "branch_and_bound_depth", "must be in [1, 12]");
  }
  if (!(l.angular_step_rad > 0)) return Bad("loop_closure", "angular_step_rad", "must be > 0");
  if (!(l.refine_points_voxel_m > 0)) return Bad("loop_closure", "refine_points_voxel_m", "must be > 0");
  if (!(l.search_points_max_length_m > 0)) {
    return Bad("loop_closure", "search_points_max_length_m", "must be > 0");
  }
  if (l.min_score > 1) return Bad("loop_closure", "min_score", "must be <= 1");
  if (l.min_score_previous > 1) return Bad("loop_closure", "min_score_previous", "must be <= 1");
  if (l.min_overlap_mean > 1) return Bad("loop_closure", "min_overlap_mean", "must be <= 1");
  if (l.min_overlap_fraction > 1) return Bad("loop_closure", "min_overlap_fraction", "must be <= 1");
  if (!(l.covariance_inflation > 0)) return Bad("loop_closure", "covariance_inflation", "must be > 0");
  if (!(l.min_sigma_translation_m > 0)) return Bad("loop_closure", "min_sigma_translation_m", "must be > 0");
  if (!(l.min_sigma_rotation_rad > 0)) return Bad("loop_closure", "min_sigma_rotation_rad", "must be > 0");
  if (l.cache_capacity < 1) return Bad("loop_closure", "cache_capacity", "must be >= 1");
  if (!(l.cache_max_mb > 0)) return Bad("loop_closure", "cache_max_mb", "must be > 0");
  if (l.join_search_every < 0) return Bad("loop_closure", "join_search_every", "must be >= 0");
  if (l.join_neighbourhood_preceding < 0) {
    return Bad("loop_closure", "join_neighbourhood_preceding", "must be >= 0");
  }
  if (!(l.join_neighbourhood_radius_m > 0)) {
    return Bad("loop_closure", "join_neighbourhood_radius_m", "must be > 0");
  }
  if (l.join_neighbourhood_max_submaps < 1) {
    return Bad("loop_closure", "join_neighbourhood_max_submaps", "must be >= 1");
  }
  if (l.join_min_score > 1) return Bad("loop_closure", "join_min_score", "must be <= 1");
  if (!(l.join_min_known_fraction >= 0) || l.join_min_known_fraction > 1) {
    return Bad("loop_closure", "join_min_known_fraction", "must be in [0, 1]");
  }
  if (!(l.join_max_contradicted >= 0) || l.join_max_contradicted > 1) {
    return Bad("loop_closure", "join_max_contradicted", "must be in [0, 1]");
  }
  if (!(l.join_sharp_min_mean >= 0) || l.join_sharp_min_mean > 1) {
    return Bad("loop_closure", "join_sharp_min_mean", "must be in [0, 1]");
  }
  if (!(l.join_sharp_max_contradicted >= 0) || l.join_sharp_max_contradicted > 1) {
    return Bad("loop_closure", "join_sharp_max_contradicted", "must be in [0, 1]");
  }
  if (!(l.join_sharp_min_known_fraction >= 0) || l.join_sharp_min_known_fraction > 1) {
    return Bad("loop_closure", "join_sharp_min_known_fraction", "must be in [0, 1]");
  }
  if (l.join_tolerance_cells < 0 || l.join_tolerance_cells > 20) {
    return Bad("loop_closure", "join_tolerance_cells", "must be in [0, 20]");
  }
  if (!(l.join_free_probability > 0) || l.join_free_probability > 1) {
    return Bad("loop_closure", "join_free_probability", "must be in (0, 1]");
  }
  if (!(l.join_cells_cache_mb >= 0)) return Bad("loop_closure", "join_cells_cache_mb", "must be >= 0");
  if (l.global_search_every > 0 || l.join_search_every > 0) {
    if (l.global_preselect < 1) return Bad("loop_closure", "global_preselect", "must be >= 1");
    if (l.global_alignments_per_candidate < 1) {
      return Bad("loop_closure", "global_alignments_per_candidate", "must be >= 1");
    }
    if (l.global_max_candidates < 1) return Bad("loop_closure", "global_max_candidates", "must be >= 1");
  }
  if (l.global_min_similarity > 1) return Bad("loop_closure", "global_min_similarity", "must be <= 1");
  if (!(l.global_linear_window_m > 0)) return Bad("loop_closure", "global_linear_window_m", "must be > 0");
  if (!(l.global_angular_window_rad > 0) || l.global_angular_window_rad > 3.15) {
    return Bad("loop_closure", "global_angular_window_rad", "must be in (0, pi]");
  }
  if (l.global_min_score > 1) return Bad("loop_closure", "global_min_score", "must be <= 1");
  if (l.global_min_overlap_mean > 1) return Bad("loop_closure", "global_min_overlap_mean", "must be <= 1");
  if (l.descriptor_num_rings < 1 || l.descriptor_num_rings > 255) {
    return Bad("loop_closure", "descriptor_num_rings", "must be in [1, 255]");
  }
  if (l.descriptor_num_sectors < 6 || l.descriptor_num_sectors > 720) {
    return Bad("loop_closure", "descriptor_num_sectors", "must be in [6, 720]");
  }
  if (!(l.descriptor_max_radius_m > 0)) return Bad("loop_closure", "descriptor_max_radius_m", "must be > 0");
  return absl::OkStatus();
}

absl::StatusOr<BackendConfig> BackendConfigFromJson(const std::string& json_text,
                                                    const std::string& source) {
  absl::StatusOr<nlohmann::json> j = core::ParseJsonConfig(json_text, source);
  if (!j.ok()) return j.status();
  if (!j->is_object()) return absl::InvalidArgumentError(absl::StrCat(source, ": not a JSON object"));
  BackendConfig config;
  MapBuilderJson builder = ToJsonView(config.map_builder);
  for (auto it = j->begin(); it != j->end(); ++it) {
    absl::Status s;
    if (it.key() == "map_builder") {
      s = core::ApplyJsonOptions(it.value(), MapBuilderFields(), source + ": map_builder", &builder);
    } else if (it.key() == "loop_closure") {
      s = core::ApplyJsonOptions(it.value(), LoopClosureFields(), source + ": loop_closure",
                                 &config.loop_closure);
    } else {
      s = absl::InvalidArgumentError(absl::StrCat(
          source, ": unknown section \"", it.key(), "\" (expected map_builder, loop_closure)"));
    }
    if (!s.ok()) return s;
  }
  FromJsonView(builder, &config.map_builder);
  if (absl::Status s = config.Validate(); !s.ok()) {
    return absl::InvalidArgumentError(absl::StrCat(source, ": ", s.message()));
  }
  return config;
}

absl::StatusOr<BackendConfig> LoadBackendConfig(const std::string& path) {
  absl::StatusOr<std::string> text = core::ReadConfigFile(path);
  if (!text.ok()) return text.status();
  return BackendConfigFromJson(*text, path);
}

std::string BackendConfigToJson(const BackendConfig& config) {
  nlohmann::ordered_json j;
  j["map_builder"] = core::OptionsToJson(ToJsonView(config.map_builder), MapBuilderFields());
  j["loop_closure"] = core::OptionsToJson(config.loop_closure, LoopClosureFields());
  return j.dump(2) + "\n";
}

}  // namespace adit::backend
