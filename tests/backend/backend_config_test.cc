// Back-end configuration (backend/backend_config.h): sections and keys are checked and named in
// errors, values are validated, partial files keep the defaults, the JSON form round-trips, and
// the shipped config/server.json is exactly the built-in defaults.
#include <filesystem>

#include <gtest/gtest.h>

#include "backend/backend_config.h"
#include "testing/source_dir.h"

namespace adit::backend {
namespace {

void ExpectInvalidNaming(const std::string& json, const std::string& needle) {
  const auto r = BackendConfigFromJson(json, "server.json");
  ASSERT_FALSE(r.ok()) << json;
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(r.status().message().find(needle), std::string::npos) << r.status();
  EXPECT_NE(r.status().message().find("server.json"), std::string::npos) << r.status();
}

TEST(BackendConfigTest, UnknownSectionsKeysAndWrongTypesAreNamed) {
  ExpectInvalidNaming(R"({"loop_closures": {}})", "loop_closures");
  ExpectInvalidNaming(R"({"loop_closure": {"min_scroe": 0.5}})", "min_scroe");
  ExpectInvalidNaming(R"({"loop_closure": {"verification": {"min_score": "high"}}})", "loop_closure.verification.min_score");
  ExpectInvalidNaming(R"({"loop_closure": {"candidates": {"max_candidates": 2.5}}})", "candidates.max_candidates");
  ExpectInvalidNaming(R"({"loop_closure": {"candidates": {"max_candidates": 10000000000}}})", "candidates.max_candidates");
  ExpectInvalidNaming(R"({"map_builder": {"optimize": 1}})", "optimize");
  ExpectInvalidNaming(R"({"map_builder": []})", "map_builder");
  ExpectInvalidNaming(R"({"loop_closure": )", "invalid JSON");
  EXPECT_FALSE(BackendConfigFromJson("[1]").ok());
  EXPECT_EQ(LoadBackendConfig("/nonexistent/server.json").status().code(), absl::StatusCode::kNotFound);
}

TEST(BackendConfigTest, InvalidValuesAreRefusedNamingTheKey) {
  ExpectInvalidNaming(R"({"loop_closure": {"matching": {"branch_and_bound_depth": 0}}})", "matching.branch_and_bound_depth");
  ExpectInvalidNaming(R"({"loop_closure": {"verification": {"min_score": 1.5}}})", "verification.min_score");
  ExpectInvalidNaming(R"({"loop_closure": {"windows": {"max_linear_m": -1}}})", "windows.max_linear_m");
  ExpectInvalidNaming(R"({"loop_closure": {"matching": {"max_search_evaluated": -5}}})", "matching.max_search_evaluated");
  ExpectInvalidNaming(R"({"loop_closure": {"cache": {"capacity": 0}}})", "cache.capacity");
  ExpectInvalidNaming(R"({"loop_closure": {"matcher_threads": 0}})", "matcher_threads");
  ExpectInvalidNaming(R"({"loop_closure": {"matcher_threads": 65}})", "matcher_threads");
  ExpectInvalidNaming(R"({"map_builder": {"association": {"reject_cost": 0}}})", "map_builder.association.reject_cost");
  ExpectInvalidNaming(R"({"map_builder": {"rematch_per_update": -1}})", "rematch_per_update");
}

TEST(BackendConfigTest, ErrorsNameTheSourceAndTheFullPath) {
  auto message = [](const std::string& json) {
    return std::string(BackendConfigFromJson(json, "config/server.json").status().message());
  };
  EXPECT_EQ(message(R"({"loop_closure": {"join": {"min_score": 1.5}}})"),
            "config/server.json: loop_closure.join.min_score: must be in [0, 1]");
  EXPECT_EQ(message(R"({"loop_closure": {"join": {"every": 1}, "global": {"preselect": 0}}})"),
            "config/server.json: loop_closure.global.preselect: must be >= 1");
  EXPECT_EQ(message(R"({"map_builder": {"association": {"rejectcost": 1}}})"),
            "config/server.json: map_builder.association: unknown key \"rejectcost\"");
  EXPECT_EQ(message(R"({"map_builder": {"association": {"backtracking": 1}}})"),
            "config/server.json: map_builder.association.backtracking: must be true or false");
  EXPECT_EQ(message(R"({"map_builder": {"association": {"sparse_library": "cholmod"}}})"),
            "config/server.json: map_builder.association.sparse_library: must be one of \"eigen\", "
            "\"suite_sparse\" (got \"cholmod\")");
  EXPECT_EQ(message(R"({"loop_closures": {}})"), "config/server.json: unknown key \"loop_closures\"");
}

TEST(BackendConfigTest, PartialConfigKeepsDefaults) {
  const auto r = BackendConfigFromJson(
      R"({"loop_closure": {"verification": {"min_score": 0.45}, "matching": {"max_search_evaluated": 1000}}, "map_builder": {"association": {"reject_cost": 2.0}}})");
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(r->loop_closure.verification.min_score, 0.45);
  EXPECT_EQ(r->loop_closure.matching.max_search_evaluated, 1000);
  EXPECT_EQ(r->loop_closure.candidates.max_candidates, LoopClosureOptions{}.candidates.max_candidates);
  EXPECT_EQ(r->map_builder.association.reject_cost, 2.0);
  EXPECT_EQ(r->map_builder.update_max_iterations, MapBuilderOptions{}.update_max_iterations);
}

TEST(BackendConfigTest, RoundTripsAndShippedFileIsTheDefaults) {
  BackendConfig c;
  c.loop_closure.candidates.max_candidates = 7;
  c.map_builder.search_loop_closures = false;
  const auto back = BackendConfigFromJson(BackendConfigToJson(c));
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(BackendConfigToJson(*back), BackendConfigToJson(c));
  const auto shipped =
      LoadBackendConfig((std::filesystem::path(ADIT_SOURCE_DIR) / "config" / "server.json").string());
  ASSERT_TRUE(shipped.ok()) << shipped.status();
  EXPECT_EQ(BackendConfigToJson(*shipped), BackendConfigToJson(BackendConfig{}));
}

}  // namespace
}  // namespace adit::backend
