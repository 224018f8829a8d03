// The scan -> LocalSlam -> SubmapSink loop on a real log (data/test/intel_head.clf.gz, 300
// scans) with a recording sink: submaps arrive in index order and Flush comes once, after the
// last; a sink error stops the run and comes back unchanged; progress is reported per scan;
// robots run concurrently (the halves of data/test/intel_1000.clf.gz) give exactly what they
// give one after another.
#include "frontend/local_slam_driver.h"

#include <memory>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "core/carmen_reader.h"
#include "core/submap.h"
#include "core/submap_sink.h"
#include "testing/source_dir.h"

namespace adit::frontend {
namespace {

std::vector<core::LaserScan> ReadScans(const std::string& name) {
  auto log = core::ReadCarmenLog(std::string(ADIT_SOURCE_DIR) + "/data/test/" + name);
  EXPECT_TRUE(log.ok()) << log.status();
  return log.ok() ? log->scans : std::vector<core::LaserScan>{};
}

std::vector<core::LaserScan> IntelHead() { return ReadScans("intel_head.clf.gz"); }

// Records every call; fails Add at `fail_at` (an index) or Flush with the given status.
class RecordingSink : public core::SubmapSink {
 public:
  explicit RecordingSink(std::string robot = "rec") : robot_(std::move(robot)) {}
  absl::Status Add(std::shared_ptr<const core::Submap> submap) override {
    if (flushes > 0) ADD_FAILURE() << "Add after Flush";
    indices.push_back(submap->id.index);
    robot_ids.push_back(submap->id.robot);
    if (submap->id.index == fail_at) return absl::FailedPreconditionError("refused");
    return absl::OkStatus();
  }
  absl::Status Flush() override {
    ++flushes;
    return flush_status;
  }
  const std::string& robot() const override { return robot_; }

  std::vector<int64_t> indices;
  std::vector<int32_t> robot_ids;
  int flushes = 0;
  int64_t fail_at = -1;
  absl::Status flush_status;

 private:
  std::string robot_;
};

TEST(LocalSlamDriverTest, SubmapsArriveInIndexOrderAndFlushComesOnceAfterTheLast) {
  const std::vector<core::LaserScan> scans = IntelHead();
  ASSERT_EQ(scans.size(), 300u);
  RecordingSink sink;
  std::vector<std::pair<int64_t, int64_t>> progress;
  auto run = RunLocalSlam(scans, FrontendOptions{}, /*robot=*/3, sink,
                          [&](int64_t done, int64_t submaps) { progress.push_back({done, submaps}); });
  ASSERT_TRUE(run.ok()) << run.status();
  ASSERT_GE(sink.indices.size(), 2u);
  for (size_t i = 0; i < sink.indices.size(); ++i) {
    EXPECT_EQ(sink.indices[i], int64_t(i));
    EXPECT_EQ(sink.robot_ids[i], 3);
  }
  EXPECT_EQ(sink.flushes, 1);
  EXPECT_EQ(run->submaps, int64_t(sink.indices.size()));
  EXPECT_EQ(run->stats.submaps_finished, run->submaps);
  EXPECT_EQ(run->stats.scans, int64_t(scans.size()) - run->scans_rejected);
  EXPECT_EQ(int64_t(run->local_trajectory.size()), int64_t(scans.size()) - run->scans_rejected);
  EXPECT_GT(run->seconds_scans, 0);
  ASSERT_EQ(progress.size(), scans.size());
  for (size_t i = 0; i < progress.size(); ++i) {
    EXPECT_EQ(progress[i].first, int64_t(i + 1));
    if (i > 0) {
      EXPECT_GE(progress[i].second, progress[i - 1].second);
    }
  }
  // The last submap is handed over by Finish(), after the last scan.
  EXPECT_EQ(progress.back().second + 1, run->submaps);
}

TEST(LocalSlamDriverTest, AnAddErrorStopsTheRunAndComesBackUnchanged) {
  const std::vector<core::LaserScan> scans = IntelHead();
  RecordingSink sink;
  sink.fail_at = 1;
  int64_t last_done = 0;
  auto run = RunLocalSlam(scans, FrontendOptions{}, 0, sink,
                          [&](int64_t done, int64_t) { last_done = done; });
  ASSERT_FALSE(run.ok());
  EXPECT_EQ(run.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ(run.status().message(), "refused");
  EXPECT_EQ(sink.indices, (std::vector<int64_t>{0, 1}));  // nothing after the refused one
  EXPECT_EQ(sink.flushes, 0);
  EXPECT_LT(last_done, int64_t(scans.size()));  // stopped at the scan that finished submap 1
}

TEST(LocalSlamDriverTest, AFlushErrorComesBack) {
  RecordingSink sink;
  sink.flush_status = absl::UnavailableError("server gone");
  auto run = RunLocalSlam(IntelHead(), FrontendOptions{}, 0, sink);
  ASSERT_FALSE(run.ok());
  EXPECT_EQ(run.status().code(), absl::StatusCode::kUnavailable);
  EXPECT_EQ(sink.flushes, 1);
}

TEST(LocalSlamDriverTest, InvalidOptionsAreRefusedBeforeAnyScan) {
  FrontendOptions options;
  options.submaps.resolution_m = -1;
  RecordingSink sink;
  auto run = RunLocalSlam(IntelHead(), options, 0, sink);
  EXPECT_EQ(run.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_TRUE(sink.indices.empty());
  EXPECT_EQ(sink.flushes, 0);
}

// The front-end is deterministic, so two robots on two threads must each get exactly what a
// lone run gives; an error names its robot.
TEST(LocalSlamDriverTest, ConcurrentRobotsGetWhatTheyGetAlone) {
  const std::vector<core::LaserScan> scans = ReadScans("intel_1000.clf.gz");
  const std::span<const core::LaserScan> all(scans);
  const auto first = all.first(all.size() / 2), second = all.subspan(all.size() / 2);
  RecordingSink alone_a, alone_b;
  auto a = RunLocalSlam(first, FrontendOptions{}, 0, alone_a);
  auto b = RunLocalSlam(second, FrontendOptions{}, 1, alone_b);
  ASSERT_TRUE(a.ok() && b.ok());
  ASSERT_GE(alone_a.indices.size(), 2u);
  ASSERT_GE(alone_b.indices.size(), 2u);

  RecordingSink sink_a("a"), sink_b("b"), failing("c");
  failing.fail_at = 0;
  const auto runs = RunRobotsConcurrently(
      {{first, &sink_a, 0}, {second, &sink_b, 1}, {second, &failing, 2}}, FrontendOptions{});
  ASSERT_EQ(runs.size(), 3u);
  ASSERT_TRUE(runs[0].ok()) << runs[0].status();
  ASSERT_TRUE(runs[1].ok()) << runs[1].status();
  EXPECT_EQ(runs[2].status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ(runs[2].status().message(), "robot 'c': refused");
  EXPECT_EQ(sink_a.indices, alone_a.indices);
  EXPECT_EQ(sink_b.indices, alone_b.indices);
  EXPECT_EQ(sink_b.robot_ids, std::vector<int32_t>(alone_b.indices.size(), 1));
  for (const auto& [together, alone] : {std::pair{&*runs[0], &*a}, std::pair{&*runs[1], &*b}}) {
    ASSERT_EQ(together->local_trajectory.size(), alone->local_trajectory.size());
    for (size_t i = 0; i < alone->local_trajectory.size(); ++i) {
      EXPECT_EQ(together->local_trajectory[i].time_s, alone->local_trajectory[i].time_s);
      EXPECT_EQ(together->local_trajectory[i].pose.translation(),
                alone->local_trajectory[i].pose.translation());
      EXPECT_EQ(together->local_trajectory[i].pose.theta(), alone->local_trajectory[i].pose.theta());
    }
  }
}

}  // namespace
}  // namespace adit::frontend
