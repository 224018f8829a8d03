// Front-end configuration: JSON loading rejects unknown keys and bad values, every shipped
// config in config/ loads, and the defaults round-trip.
#include <filesystem>
#include <fstream>

#include <gtest/gtest.h>

#include "frontend/frontend_options.h"
#include "testing/source_dir.h"

namespace adit::frontend {
namespace {

TEST(FrontendOptionsTest, RejectsUnknownKeyNamingIt) {
  const auto r = FrontendOptionsFromJson(R"({"submaps": {"resolution_m": 0.05, "resolutoin_m": 0.1}})", "x.json");
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(r.status().message().find("resolutoin_m"), std::string::npos) << r.status();
  EXPECT_NE(r.status().message().find("x.json"), std::string::npos);
  EXPECT_EQ(r.status().message(), "x.json: submaps: unknown key \"resolutoin_m\"");
}

TEST(FrontendOptionsTest, RejectsWrongTypesAndInvalidValues) {
  EXPECT_FALSE(FrontendOptionsFromJson(R"({"submaps": {"resolution_m": "fine"}})").ok());
  EXPECT_FALSE(FrontendOptionsFromJson(R"({"submaps": {"insertions": 2.5}})").ok());
  EXPECT_FALSE(FrontendOptionsFromJson(R"({"correlative": {"enabled": 1}})").ok());
  EXPECT_FALSE(FrontendOptionsFromJson(R"({"submaps": {"resolution_m": 0}})").ok());
  EXPECT_FALSE(FrontendOptionsFromJson(R"({"submaps": {"hit_probability": 0.4}})").ok());
  EXPECT_FALSE(FrontendOptionsFromJson(R"([1, 2])").ok());
  EXPECT_FALSE(FrontendOptionsFromJson(R"({"submaps": )").ok());
  EXPECT_FALSE(LoadFrontendOptions("/nonexistent/frontend.json").ok());
}

TEST(FrontendOptionsTest, PartialConfigKeepsDefaults) {
  const auto r = FrontendOptionsFromJson(R"({"submaps": {"travel_m": 3.0}})");
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(r->submaps.travel_m, 3.0);
  EXPECT_EQ(r->submaps.resolution_m, FrontendOptions{}.submaps.resolution_m);
}

TEST(FrontendOptionsTest, DefaultsRoundTripThroughJson) {
  FrontendOptions o;
  o.submaps.insertions = 77;
  o.correlative.enabled = false;
  const auto r = FrontendOptionsFromJson(FrontendOptionsToJson(o));
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(FrontendOptionsToJson(*r), FrontendOptionsToJson(o));
}

TEST(FrontendOptionsTest, EveryShippedConfigLoads) {
  const std::filesystem::path dir = std::filesystem::path(ADIT_SOURCE_DIR) / "config";
  int frontend_configs = 0;
  for (const auto& entry : std::filesystem::directory_iterator(dir)) {
    const std::string name = entry.path().filename().string();
    if (!name.starts_with("frontend") || entry.path().extension() != ".json") continue;
    const auto r = LoadFrontendOptions(entry.path().string());
    EXPECT_TRUE(r.ok()) << name << ": " << r.status();
    ++frontend_configs;
  }
  EXPECT_GE(frontend_configs, 1);
  // The shipped default file is exactly the built-in defaults.
  const auto shipped = LoadFrontendOptions((dir / "frontend.json").string());
  ASSERT_TRUE(shipped.ok());
  EXPECT_EQ(FrontendOptionsToJson(*shipped), FrontendOptionsToJson(FrontendOptions{}));
}

}  // namespace
}  // namespace adit::frontend
