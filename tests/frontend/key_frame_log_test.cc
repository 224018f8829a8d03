// The front-end on a key-frame log (data/test/aces_corrected_72.log.gz: the first 72 FLASER
// scans of aces-corrected, ~1 m apart, each pose the corrected pose, so the odometry is the
// truth): with the search grids refreshed only every 8 insertions (8 m here), the correlative
// search matched scans against a grid without the latest scans and turned scan 62 by 20°
// toward the parts it still had (the front-end's heading stayed 20° off; ATE of the whole log
// 8.2 m). With a refresh before a scan 0.5 m from the previous one the heading stays within a few
// degrees of the truth.
#include <cmath>
#include <string>

#include <gtest/gtest.h>

#include "core/carmen_reader.h"
#include "frontend/frontend_options.h"
#include "frontend/local_slam.h"
#include "testing/source_dir.h"

namespace adit::frontend {
namespace {

// The largest heading error of the front-end's trajectory against the scans' own poses.
double MaxHeadingErrorDeg(const FrontendOptions& options) {
  auto log = core::ReadCarmenLog(std::string(ADIT_SOURCE_DIR) + "/data/test/aces_corrected_72.log.gz");
  EXPECT_TRUE(log.ok()) << log.status();
  if (!log.ok()) return 1e9;
  auto slam = LocalSlam::Create(options, 0, [](std::shared_ptr<const core::Submap>) {});
  EXPECT_TRUE(slam.ok()) << slam.status();
  if (!slam.ok()) return 1e9;
  for (const core::LaserScan& scan : log->scans) EXPECT_TRUE((*slam)->AddScan(scan).ok());
  const auto& trajectory = (*slam)->local_trajectory();
  EXPECT_EQ(trajectory.size(), log->scans.size());
  double worst = 0;
  for (size_t i = 0; i < trajectory.size() && i < log->scans.size(); ++i) {
    const double e = core::NormalizeAngle(trajectory[i].pose.theta() - log->scans[i].laser_pose.theta());
    worst = std::max(worst, std::abs(e) * 180.0 / M_PI);
  }
  return worst;
}

TEST(KeyFrameLogTest, SearchGridsFollowTheScansAndTheHeadingStaysNearTheTruth) {
  EXPECT_LT(MaxHeadingErrorDeg(FrontendOptions{}), 8.0);
}

TEST(KeyFrameLogTest, RefreshingByInsertionsAloneTurnsTheHeadingAway) {
  FrontendOptions stale;
  stale.correlative.rebuild_step_m = 0;
  stale.correlative.rebuild_step_rad = 0;
  EXPECT_GT(MaxHeadingErrorDeg(stale), 15.0);
}

}  // namespace
}  // namespace adit::frontend
