// A headless Chromium driven over the DevTools protocol for the web page's tests: Debian's
// chromium-headless-shell is started with --remote-debugging-pipe (commands as JSON on its fd 3,
// answers and events on its fd 4, each message ended by a NUL byte: no WebSocket, no
// ChromeDriver), in a process group of its own with a fresh profile directory. Open() makes a
// page and navigates it; Evaluate() runs JavaScript in it (awaiting a returned promise), which is
// how a test polls the DOM until a condition holds or its deadline passes; Screenshot() is a PNG
// of the page. The page's console messages and uncaught exceptions are kept for failure messages.
// Thread-safety: one thread at a time.
#pragma once

#include <sys/types.h>

#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "absl/status/statusor.h"

namespace adit::server::testing {

class HeadlessBrowser {
 public:
  // `binary`: chromium-headless-shell; `profile_dir`: an empty directory it may write.
  static absl::StatusOr<std::unique_ptr<HeadlessBrowser>> Launch(const std::string& binary,
                                                                 const std::string& profile_dir,
                                                                 int width_px = 1280,
                                                                 int height_px = 800);
  ~HeadlessBrowser();  // closes the browser; kills its process group if it does not exit
  HeadlessBrowser(const HeadlessBrowser&) = delete;
  HeadlessBrowser& operator=(const HeadlessBrowser&) = delete;

  // A new page showing `url`, attached; returns once the navigation was answered.
  absl::Status Open(const std::string& url, double timeout_s = 10);
  // The value of `expression` in the page (a promise is awaited), or the exception's text.
  absl::StatusOr<nlohmann::json> Evaluate(const std::string& expression, double timeout_s = 10);
  // The page as PNG bytes.
  absl::StatusOr<std::string> Screenshot(double timeout_s = 10);
  // The page's console messages and exceptions so far, one per line.
  std::string Console() const;

 private:
  HeadlessBrowser() = default;
  // Sends one command (to the page's session when `session` is set) and waits for its answer.
  absl::StatusOr<nlohmann::json> Call(const std::string& method, const nlohmann::json& params,
                                      bool session, double timeout_s);
  void Note(const nlohmann::json& event);

  pid_t pid_ = -1;
  int to_browser_ = -1;    // its fd 3
  int from_browser_ = -1;  // its fd 4
  std::string pending_;    // bytes read past the last NUL
  int64_t next_id_ = 1;
  std::string session_;
  std::vector<std::string> console_;
};

}  // namespace adit::server::testing
