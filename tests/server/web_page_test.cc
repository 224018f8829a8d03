// The operator's web page in a real browser (Debian's chromium-headless-shell over the DevTools
// protocol, tests/server/headless_browser.h) against a real MapServer with --http-listen
// 127.0.0.1:0 and a tokens file. Two robots map the first 1 000 scans of the Intel log: the log
// cut in two parts sharing 300 scans (core/log_split.h: each part re-based to its own odometry
// frame), each part through its own front-end; their submaps are uploaded one robot after the
// other (deterministic: the second joins the first one's map). The test asserts what a person
// sees: the map canvas has drawn pixels, both robots are listed, and a submap uploaded while the
// page is open shows up without a reload (version and submap count grow). Every wait polls the
// DOM inside the page with a deadline.
#include <chrono>
#include <filesystem>
#include <iostream>
#include <fstream>
#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "core/carmen_reader.h"
#include "core/log_split.h"
#include "core/submap.h"
#include "core/submap_sink.h"
#include "frontend/local_slam_driver.h"
#include "proto/convert.h"
#include "server/map_server.h"
#include "tests/server/headless_browser.h"
#include "tests/server/test_util.h"
#include "testing/source_dir.h"

namespace adit::server {
namespace {

using ::testing::HasSubstr;
using testing::HeadlessBrowser;
using testing::TempDir;
using testing::Upload;

// Keeps the front-end's submaps.
class KeepingSink : public core::SubmapSink {
 public:
  explicit KeepingSink(std::string robot) : robot_(std::move(robot)) {}
  absl::Status Add(std::shared_ptr<const core::Submap> submap) override {
    adit::v1::Submap proto;
    proto_convert::ToProto(*submap, robot_, &proto);
    submaps.push_back(std::move(proto));
    return absl::OkStatus();
  }
  absl::Status Flush() override { return absl::OkStatus(); }
  const std::string& robot() const override { return robot_; }
  std::vector<adit::v1::Submap> submaps;

 private:
  std::string robot_;
};

// JavaScript that waits (polling #status every 50 ms) until `condition` holds over `s`
// (#status's dataset) or `timeout_ms` pass; answers the dataset (plus timeout: true).
std::string WaitFor(const std::string& condition, int timeout_ms = 15000) {
  return "(async () => { const deadline = Date.now() + " + std::to_string(timeout_ms) +
         "; for (;;) { const el = document.getElementById('status');"
         " const s = el ? el.dataset : {}; if (el && (" + condition + ")) return {...s};"
         " if (Date.now() > deadline) return {...s, timeout: true};"
         " await new Promise((r) => setTimeout(r, 50)); } })()";
}

int64_t Int(const nlohmann::json& dataset, const char* key) {
  return dataset.contains(key) ? std::stoll(dataset[key].get<std::string>()) : -1;
}

TEST(WebPageTest, TwoRobotsBuildingOneMapShowLiveInTheBrowser) {
  // Two robots' submaps from the log.
  auto log = core::ReadCarmenLog(std::string(ADIT_SOURCE_DIR) + "/data/test/intel_1000.clf.gz");
  ASSERT_TRUE(log.ok()) << log.status();
  core::LogSplitOptions split;
  split.parts = 2;
  split.overlap_scans = 300;
  auto parts = core::SplitCarmenLog(*log, split);
  ASSERT_TRUE(parts.ok()) << parts.status();
  KeepingSink alpha("alpha"), bravo("bravo");
  const auto runs = frontend::RunRobotsConcurrently(
      {{parts->at(0).scans, &alpha, 0}, {parts->at(1).scans, &bravo, 1}}, frontend::FrontendOptions{});
  ASSERT_TRUE(runs[0].ok()) << runs[0].status();
  ASSERT_TRUE(runs[1].ok()) << runs[1].status();
  ASSERT_GE(bravo.submaps.size(), 3u);

  TempDir dir;
  std::ofstream(dir.file("tokens")) << "tok-operator operator\ntok-admin admin\n";
  ServerOptions options;
  options.data_dir = dir.file("data");
  options.listen_address = "127.0.0.1:0";
  options.http_listen = "127.0.0.1:0";
  options.tokens_file = dir.file("tokens");
  options.announce = false;
  // The scene needs a join within bravo's few submaps: one match with its partner (the rule
  // before loop_closure.join.min_matches; the corroborated rule is tested in backend/).
  options.loop_closure.join.min_matches = 1;
  auto server = MapServer::Start(options);
  ASSERT_TRUE(server.ok()) << server.status();
  auto robots = adit::v1::RobotService::NewStub(testing::InsecureChannel((*server)->address()));
  const auto upload = [&](std::vector<adit::v1::Submap> submaps) {
    ASSERT_EQ(Upload(*robots, "tok-admin", submaps).acks.size(), submaps.size());
    (*server)->WaitUntilIdle();
  };
  upload(alpha.submaps);
  std::vector<adit::v1::Submap> first(bravo.submaps.begin(), bravo.submaps.end() - 1);
  upload(first);
  // Precondition of the scene: bravo has joined alpha's map.
  ASSERT_EQ((*server)->snapshot()->ComponentOf(1), (*server)->snapshot()->ComponentOf(0));
  const uint64_t version0 = (*server)->snapshot()->version;
  const int64_t submaps0 = int64_t(alpha.submaps.size() + first.size());

  auto browser = HeadlessBrowser::Launch(ADIT_CHROMIUM, dir.file("chromium"), 1000, 700);
  ASSERT_TRUE(browser.ok()) << browser.status();
  HeadlessBrowser& page = **browser;
  ASSERT_TRUE(page.Open((*server)->web()->url() + "#token=tok-operator").ok());

  // The map drawn, both robots listed.
  absl::StatusOr<nlohmann::json> shown = page.Evaluate(
      WaitFor("s.state === 'live' && +s.robots === 2 && +s.pixels > 0 && +s.version >= " +
              std::to_string(version0)),
      20);
  ASSERT_TRUE(shown.ok()) << shown.status() << "\n" << page.Console();
  SCOPED_TRACE(shown->dump() + "\n" + page.Console());
  ASSERT_FALSE(shown->contains("timeout"));
  EXPECT_EQ((*shown)["robotNames"], "alpha,bravo");
  EXPECT_EQ((*shown)["component"], "alpha");
  EXPECT_EQ(Int(*shown, "submaps"), submaps0);
  EXPECT_GT(Int(*shown, "tilesDrawn"), 0);
  EXPECT_GT(Int(*shown, "loops"), 0);
  // Several thousand pixels of map, not a stray line: the canvas is 1000 px minus the side panel
  // wide, and the map is fitted into it.
  EXPECT_GT(Int(*shown, "pixels"), 20000);
  // The robots' table, as a person reads it; the token left the address bar.
  absl::StatusOr<nlohmann::json> table = page.Evaluate(
      "[...document.querySelectorAll('#robots tbody tr')].map((r) => r.cells[0].textContent)");
  ASSERT_TRUE(table.ok()) << table.status();
  EXPECT_EQ(*table, nlohmann::json::array({"alpha", "bravo"}));
  EXPECT_EQ(*page.Evaluate("location.hash"), "");
  ASSERT_TRUE(page.Evaluate("window.adit_test_marker = 1").ok());  // gone if the page reloads

  // A submap arrives while the page is open.
  const auto sent = std::chrono::steady_clock::now();
  upload({bravo.submaps.back()});
  const auto in_graph = std::chrono::steady_clock::now();
  const uint64_t version1 = (*server)->snapshot()->version;
  ASSERT_GT(version1, version0);
  absl::StatusOr<nlohmann::json> grown = page.Evaluate(
      WaitFor("+s.version >= " + std::to_string(version1) + " && +s.submaps === " +
              std::to_string(submaps0 + 1)),
      20);
  ASSERT_TRUE(grown.ok()) << grown.status();
  SCOPED_TRACE(grown->dump());
  const auto shown_at = std::chrono::steady_clock::now();
  const auto seconds = [](auto d) { return std::chrono::duration<double>(d).count(); };
  RecordProperty("upload_to_graph_s", std::to_string(seconds(in_graph - sent)));
  RecordProperty("graph_to_page_s", std::to_string(seconds(shown_at - in_graph)));
  std::cout << "new submap: uploaded and in the graph after " << seconds(in_graph - sent)
            << " s, on the page " << seconds(shown_at - in_graph) << " s later ("
            << page.Evaluate("document.getElementById('info-latency').textContent + ' ' + "
                             "document.getElementById('info-tiles').textContent + ', applied in ' + "
                             "document.getElementById('status').dataset.applyMs + ' ms'")->dump()
            << ")\n";
  EXPECT_FALSE(grown->contains("timeout"));
  EXPECT_GT(Int(*grown, "updates"), Int(*shown, "updates"));
  EXPECT_GT(Int(*grown, "pixels"), 0);
  EXPECT_EQ(*page.Evaluate("window.adit_test_marker"), 1);  // the same page: no reload
  if (const char* path = std::getenv("ADIT_WEB_SCREENSHOT")) {  // docs/web/live_view.png
    absl::StatusOr<std::string> png = page.Screenshot();
    ASSERT_TRUE(png.ok()) << png.status();
    std::ofstream(path, std::ios::binary) << *png;
  }

  // A page without the token asks for one (the data routes answered 401).
  ASSERT_TRUE(page.Open((*server)->web()->url()).ok());
  absl::StatusOr<nlohmann::json> asked = page.Evaluate(WaitFor("s.state === 'token'"), 20);
  ASSERT_TRUE(asked.ok()) << asked.status();
  EXPECT_FALSE(asked->contains("timeout")) << asked->dump();
  EXPECT_THAT((*asked)["error"].get<std::string>(), HasSubstr("Bearer"));
  EXPECT_EQ(*page.Evaluate("document.getElementById('token-form').hidden"), false);
}

}  // namespace
}  // namespace adit::server
