// The in-process sink: Add puts the submap into the MapBuilder at once (one update recorded
// per submap), Flush has nothing to wait for; the builder's errors come back from Add as they
// are and the first one from every later Flush.
#include "backend/map_builder_sink.h"

#include <memory>

#include <gtest/gtest.h>

#include "backend/map_builder.h"
#include "backend/types/map_snapshot.h"
#include "core/covariance.h"
#include "core/submap.h"

namespace adit::backend {
namespace {

// A chain of empty submaps 1 m apart (the builder needs no grid without a constraint finder).
std::shared_ptr<const core::Submap> ChainSubmap(int32_t robot, int64_t index) {
  auto s = std::make_shared<core::Submap>();
  s->id = core::SubmapId{robot, index};
  s->previous_from_this = index == 0 ? core::Pose2() : core::Pose2(1.0, 0.0, 0.0);
  s->covariance = core::DiagonalCovariance(0.05, 0.05, 0.02);
  return s;
}

TEST(MapBuilderSinkTest, AddPutsEachSubmapIntoTheBuilderAtOnce) {
  MapBuilder builder;
  MapBuilderSink sink(&builder, "robot0");
  EXPECT_EQ(sink.robot(), "robot0");
  for (int64_t k = 0; k < 5; ++k) {
    ASSERT_TRUE(sink.Add(ChainSubmap(0, k)).ok());
    EXPECT_EQ(builder.snapshot()->submaps.size(), size_t(k + 1));  // synchronous: no Flush needed
  }
  EXPECT_TRUE(sink.Flush().ok());
  const MapBuilderSinkStats& stats = sink.stats();
  EXPECT_EQ(stats.update_seconds.size(), 5u);
  EXPECT_EQ(stats.update_optimize_seconds.size(), 5u);
  EXPECT_EQ(stats.update_iterations.size(), 5u);
  double sum = 0;
  for (double s : stats.update_seconds) sum += s;
  EXPECT_DOUBLE_EQ(stats.seconds, sum);
  EXPECT_NEAR(builder.snapshot()->submap_poses.at(core::SubmapId{0, 4}).x(), 4.0, 1e-9);
}

TEST(MapBuilderSinkTest, TheBuildersErrorsComeBackFromAddAndTheFirstFromFlush) {
  MapBuilder builder;
  MapBuilderSink sink(&builder, "robot0");
  const absl::Status out_of_order = sink.Add(ChainSubmap(0, 1));  // 0 is missing
  EXPECT_EQ(out_of_order.code(), absl::StatusCode::kFailedPrecondition) << out_of_order;
  EXPECT_TRUE(builder.snapshot()->submaps.empty());
  ASSERT_TRUE(sink.Add(ChainSubmap(0, 0)).ok());
  EXPECT_EQ(sink.Add(ChainSubmap(0, 0)).code(), absl::StatusCode::kAlreadyExists);
  EXPECT_EQ(sink.Flush(), out_of_order);  // the first error: submap 1 is not in the map
  EXPECT_EQ(sink.stats().update_seconds.size(), 1u);  // only the update that happened
}

}  // namespace
}  // namespace adit::backend
