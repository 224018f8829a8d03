// Replays every file of fuzz/corpus/<target>/ (the seeds and every crash, hang or broken check
// the fuzzers ever found, after its fix) through its fuzz target (fuzz/fuzz_targets.h) in the
// normal build, so a regression fails the suite without clang or libFuzzer. A broken check
// aborts the test binary with "fuzz check failed: ..." and the sanitizers of the CI's ASan +
// UBSan pass report memory errors in the same inputs.
#include <algorithm>
#include <filesystem>
#include <fstream>
#include <ostream>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "fuzz/fuzz_targets.h"
#include "testing/source_dir.h"

namespace adit::fuzz {
namespace {

struct Target {
  const char* name;
  int (*run)(const uint8_t*, size_t);
};

const Target kTargets[] = {
    {"carmen", FuzzCarmen}, {"g2o", FuzzG2o}, {"relations", FuzzRelations}, {"submap", FuzzSubmap}};

// The test names and messages show the target's name.
void PrintTo(const Target& target, std::ostream* out) { *out << target.name; }

class CorpusReplayTest : public ::testing::TestWithParam<Target> {};

TEST_P(CorpusReplayTest, EveryCorpusFileRunsThroughItsTarget) {
  const Target& target = GetParam();
  const std::filesystem::path dir =
      std::filesystem::path(ADIT_SOURCE_DIR) / "fuzz" / "corpus" / target.name;
  ASSERT_TRUE(std::filesystem::is_directory(dir)) << dir;
  std::vector<std::filesystem::path> files;
  for (const auto& entry : std::filesystem::directory_iterator(dir)) {
    if (entry.is_regular_file()) files.push_back(entry.path());
  }
  std::sort(files.begin(), files.end());
  // A seed corpus of real lines and edge cases, plus the crashers: never empty.
  ASSERT_GE(files.size(), 5u) << dir;
  for (const std::filesystem::path& file : files) {
    SCOPED_TRACE(file.string());
    std::ifstream in(file, std::ios::binary);
    ASSERT_TRUE(in) << file;
    std::ostringstream bytes;
    bytes << in.rdbuf();
    const std::string data = bytes.str();
    EXPECT_EQ(target.run(reinterpret_cast<const uint8_t*>(data.data()), data.size()), 0);
  }
  // The empty input too.
  static const uint8_t kNothing[1] = {0};
  EXPECT_EQ(target.run(kNothing, 0), 0);
}

INSTANTIATE_TEST_SUITE_P(Targets, CorpusReplayTest, ::testing::ValuesIn(kTargets),
                         [](const ::testing::TestParamInfo<Target>& info) {
                           return std::string(info.param.name);
                         });

}  // namespace
}  // namespace adit::fuzz
