// `adit config`: docs/configuration.md is exactly what `adit config docs` generates from the
// option tables (the test fails when the page is stale), and each shipped config/*.json is
// exactly `adit config defaults` of it (the built-in defaults, in the tables' order).
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "tests/client/run_command.h"
#include "testing/source_dir.h"

namespace adit::client::testing {
namespace {

std::string ReadFile(const std::filesystem::path& path) {
  std::ifstream in(path);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

const std::filesystem::path kSource = ADIT_SOURCE_DIR;

TEST(ConfigDocsTest, TheConfigurationPageIsUpToDate) {
  const RunResult r = RunAdit("config docs");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("`loop_closure.global.min_score`"), std::string::npos);
  EXPECT_TRUE(r.out == ReadFile(kSource / "docs" / "configuration.md"))
      << "docs/configuration.md is stale: regenerate it with `adit config docs --out "
         "docs/configuration.md`";
}

TEST(ConfigDocsTest, ShippedConfigsAreTheDefaults) {
  for (const std::string name : {"server", "frontend", "rbpf"}) {
    const RunResult r = RunAdit("config defaults " + name);
    ASSERT_EQ(r.exit_code, 0) << r.err;
    EXPECT_TRUE(r.out == ReadFile(kSource / "config" / (name + ".json")))
        << "config/" << name
        << ".json differs from the defaults: regenerate it with `adit config defaults " << name
        << " --out config/" << name << ".json`";
  }
  const RunResult bad = RunAdit("config defaults planner");
  EXPECT_NE(bad.exit_code, 0);
  EXPECT_NE(bad.err.find("planner"), std::string::npos) << bad.err;
}

TEST(ConfigDocsTest, WritesTheFileWithOut) {
  const std::filesystem::path out =
      std::filesystem::temp_directory_path() / "adit_config_docs_test.md";
  const RunResult r = RunAdit("config docs --out " + out.string());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(LastJsonLine(r.out)["out"], out.string());
  EXPECT_GT(LastJsonLine(r.out)["options"].get<int>(), 150);
  EXPECT_EQ(ReadFile(out), RunAdit("config docs").out);
  std::filesystem::remove(out);
}

}  // namespace
}  // namespace adit::client::testing
