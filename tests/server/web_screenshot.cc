// web_screenshot URL OUT.png [--wait-ms N] [--width W --height H]: opens URL in headless Chromium
// (tests/server/headless_browser.h), waits until the live view is live with a drawn map (the
// #status data-* attributes, or N ms), then writes a PNG of the page and prints #status's
// attributes as JSON. How docs/web/live_view.png was made (docs/live-view.md); not a test.
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <string>

#include "tests/server/headless_browser.h"

int main(int argc, char** argv) {
  if (argc < 3) {
    std::cerr << "usage: web_screenshot URL OUT.png [--wait-ms N] [--width W] [--height H]\n";
    return 2;
  }
  const std::string url = argv[1], out = argv[2];
  int wait_ms = 15000, width = 1280, height = 800;
  for (int i = 3; i + 1 < argc; i += 2) {
    const std::string flag = argv[i];
    const int value = std::atoi(argv[i + 1]);
    if (flag == "--wait-ms") wait_ms = value;
    else if (flag == "--width") width = value;
    else if (flag == "--height") height = value;
    else {
      std::cerr << "web_screenshot: unknown flag " << flag << "\n";
      return 2;
    }
  }
  const std::string profile =
      (std::filesystem::temp_directory_path() / ("adit_web_screenshot_" + std::to_string(getpid()))).string();
  auto browser = adit::server::testing::HeadlessBrowser::Launch(ADIT_CHROMIUM, profile, width, height);
  if (!browser.ok()) {
    std::cerr << "web_screenshot: " << browser.status().message() << "\n";
    return 1;
  }
  if (auto s = (*browser)->Open(url); !s.ok()) {
    std::cerr << "web_screenshot: " << s.message() << "\n";
    return 1;
  }
  const std::string wait =
      "(async () => { const deadline = Date.now() + " + std::to_string(wait_ms) +
      "; for (;;) { const el = document.getElementById('status'); const s = el ? el.dataset : {};"
      " if (s.state === 'live' && +s.pixels > 0) { await new Promise((r) => setTimeout(r, 300));"
      " return {...document.getElementById('status').dataset}; }"
      " if (Date.now() > deadline) return {...s, timeout: true};"
      " await new Promise((r) => setTimeout(r, 50)); } })()";
  auto status = (*browser)->Evaluate(wait, wait_ms / 1000.0 + 10);
  if (!status.ok()) {
    std::cerr << "web_screenshot: " << status.status().message() << "\n" << (*browser)->Console() << "\n";
    return 1;
  }
  auto png = (*browser)->Screenshot();
  if (!png.ok()) {
    std::cerr << "web_screenshot: " << png.status().message() << "\n";
    return 1;
  }
  std::ofstream(out, std::ios::binary) << *png;
  browser->reset();
  std::filesystem::remove_all(profile);
  std::cout << status->dump() << std::endl;
  return status->contains("timeout") ? 1 : 0;
}
