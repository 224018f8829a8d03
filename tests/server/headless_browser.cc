#include "tests/server/headless_browser.h"

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstring>
#include <filesystem>
#include <thread>

#include "absl/strings/escaping.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"

extern char** environ;

namespace adit::server::testing {
namespace {

using Clock = std::chrono::steady_clock;

Clock::time_point After(double seconds) {
  return Clock::now() + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(seconds));
}

// A pipe whose ends are above the standard descriptors and 3, 4 (close-on-exec).
absl::Status HighPipe(int fds[2]) {
  int raw[2];
  if (pipe2(raw, O_CLOEXEC) != 0) return absl::InternalError(absl::StrCat("pipe: ", strerror(errno)));
  for (int i = 0; i < 2; ++i) {
    fds[i] = fcntl(raw[i], F_DUPFD_CLOEXEC, 10);
    close(raw[i]);
    if (fds[i] < 0) return absl::InternalError(absl::StrCat("fcntl: ", strerror(errno)));
  }
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<std::unique_ptr<HeadlessBrowser>> HeadlessBrowser::Launch(
    const std::string& binary, const std::string& profile_dir, int width_px, int height_px) {
  if (binary.empty() || access(binary.c_str(), X_OK) != 0) {
    return absl::FailedPreconditionError(absl::StrCat(
        "no headless Chromium at '", binary,
        "': install Debian's chromium-headless-shell (scripts/install-deps.sh)"));
  }
  std::error_code ec;
  std::filesystem::create_directories(profile_dir, ec);
  if (ec) return absl::InternalError(absl::StrCat(profile_dir, ": cannot create: ", ec.message()));
  signal(SIGPIPE, SIG_IGN);  // a browser that died makes writes fail, not kill the test
  int to[2], from[2];
  if (absl::Status s = HighPipe(to); !s.ok()) return s;
  if (absl::Status s = HighPipe(from); !s.ok()) return s;
  std::vector<std::string> args = {
      binary,
      "--remote-debugging-pipe",
      "--no-sandbox",  // tests may run as root
      "--disable-gpu",
      "--disable-dev-shm-usage",
      "--no-first-run",
      "--no-default-browser-check",
      "--disable-extensions",
      "--disable-background-networking",
      "--disable-component-update",
      "--disable-sync",
      "--mute-audio",
      "--hide-scrollbars",
      "--force-device-scale-factor=1",
      absl::StrCat("--user-data-dir=", profile_dir),
      absl::StrCat("--window-size=", width_px, ",", height_px),
      "about:blank"};
  std::vector<char*> argv;
  for (std::string& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  const std::string log = profile_dir + "/chromium.log";
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_adddup2(&actions, to[0], 3);
  posix_spawn_file_actions_adddup2(&actions, from[1], 4);
  posix_spawn_file_actions_addopen(&actions, 0, "/dev/null", O_RDONLY, 0);
  posix_spawn_file_actions_addopen(&actions, 1, log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  posix_spawn_file_actions_adddup2(&actions, 1, 2);
  posix_spawnattr_t attributes;
  posix_spawnattr_init(&attributes);
  posix_spawnattr_setflags(&attributes, POSIX_SPAWN_SETPGROUP);
  posix_spawnattr_setpgroup(&attributes, 0);  // its own group: its helpers go with it
  std::unique_ptr<HeadlessBrowser> browser(new HeadlessBrowser());
  const int error = posix_spawn(&browser->pid_, binary.c_str(), &actions, &attributes, argv.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  posix_spawnattr_destroy(&attributes);
  close(to[0]);
  close(from[1]);
  browser->to_browser_ = to[1];
  browser->from_browser_ = from[0];
  if (error != 0) {
    browser->pid_ = -1;
    return absl::InternalError(absl::StrCat("cannot start ", binary, ": ", strerror(error)));
  }
  // The browser answers once it is up.
  absl::StatusOr<nlohmann::json> version = browser->Call("Browser.getVersion", nlohmann::json::object(),
                                                         false, 30);
  if (!version.ok()) {
    return absl::Status(version.status().code(),
                        absl::StrCat(version.status().message(), " (see ", log, ")"));
  }
  return browser;
}

HeadlessBrowser::~HeadlessBrowser() {
  if (pid_ > 0) {
    (void)Call("Browser.close", nlohmann::json::object(), false, 5);
    // It exits at once after answering; then its helpers are gone with the group.
    const auto deadline = After(5);
    int status = 0;
    while (waitpid(pid_, &status, WNOHANG) == 0) {
      if (Clock::now() > deadline) {
        kill(-pid_, SIGKILL);
        waitpid(pid_, &status, 0);
        break;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    kill(-pid_, SIGKILL);  // stray helpers of the group, if any
  }
  if (to_browser_ >= 0) close(to_browser_);
  if (from_browser_ >= 0) close(from_browser_);
}

absl::StatusOr<nlohmann::json> HeadlessBrowser::Call(const std::string& method,
                                                     const nlohmann::json& params, bool session,
                                                     double timeout_s) {
  const int64_t id = next_id_++;
  nlohmann::json command = {{"id", id}, {"method", method}, {"params", params}};
  if (session) command["sessionId"] = session_;
  std::string bytes = command.dump();
  bytes.push_back('\0');
  for (size_t done = 0; done < bytes.size();) {
    const ssize_t n = write(to_browser_, bytes.data() + done, bytes.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) return absl::UnavailableError(absl::StrCat(method, ": the browser went away (", strerror(errno), ")"));
    done += size_t(n);
  }
  const auto deadline = After(timeout_s);
  for (;;) {
    // Every complete message in the buffer.
    for (size_t end; (end = pending_.find('\0')) != std::string::npos;) {
      nlohmann::json message = nlohmann::json::parse(pending_.substr(0, end), nullptr, false);
      pending_.erase(0, end + 1);
      if (message.is_discarded()) continue;
      if (!message.contains("id")) {
        Note(message);
        continue;
      }
      if (message["id"] != id) continue;  // an answer to a call that timed out
      if (message.contains("error")) {
        return absl::InternalError(absl::StrCat(method, ": ", message["error"].dump()));
      }
      return message.value("result", nlohmann::json::object());
    }
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now());
    if (left.count() <= 0) {
      return absl::DeadlineExceededError(absl::StrCat(method, ": no answer from the browser within ",
                                                      timeout_s, " s"));
    }
    pollfd p{from_browser_, POLLIN, 0};
    const int ready = poll(&p, 1, int(left.count()));
    if (ready < 0 && errno == EINTR) continue;
    if (ready <= 0) continue;
    char buffer[65536];
    const ssize_t n = read(from_browser_, buffer, sizeof(buffer));
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) return absl::UnavailableError(absl::StrCat(method, ": the browser went away"));
    pending_.append(buffer, size_t(n));
  }
}

void HeadlessBrowser::Note(const nlohmann::json& event) {
  const std::string method = event.value("method", "");
  const nlohmann::json& params = event.contains("params") ? event["params"] : nlohmann::json::object();
  if (method == "Runtime.consoleAPICalled") {
    std::vector<std::string> parts;
    for (const auto& a : params.value("args", nlohmann::json::array())) {
      parts.push_back(a.contains("value") ? (a["value"].is_string() ? a["value"].get<std::string>()
                                                                      : a["value"].dump())
                                          : a.value("description", "?"));
    }
    console_.push_back(absl::StrCat("console.", params.value("type", "log"), ": ",
                                    absl::StrJoin(parts, " ")));
  } else if (method == "Runtime.exceptionThrown") {
    const nlohmann::json& details = params.value("exceptionDetails", nlohmann::json::object());
    std::string text = details.value("text", "exception");
    if (details.contains("exception")) {
      absl::StrAppend(&text, " ", details["exception"].value("description", ""));
    }
    console_.push_back(absl::StrCat("exception: ", text));
  } else if (method == "Log.entryAdded") {
    const nlohmann::json& entry = params.value("entry", nlohmann::json::object());
    console_.push_back(absl::StrCat("log.", entry.value("level", ""), ": ", entry.value("text", ""),
                                    " ", entry.value("url", "")));
  }
}

std::string HeadlessBrowser::Console() const { return absl::StrJoin(console_, "\n"); }

absl::Status HeadlessBrowser::Open(const std::string& url, double timeout_s) {
  absl::StatusOr<nlohmann::json> target =
      Call("Target.createTarget", {{"url", "about:blank"}}, false, timeout_s);
  if (!target.ok()) return target.status();
  absl::StatusOr<nlohmann::json> attached = Call(
      "Target.attachToTarget", {{"targetId", (*target)["targetId"]}, {"flatten", true}}, false, timeout_s);
  if (!attached.ok()) return attached.status();
  session_ = (*attached)["sessionId"].get<std::string>();
  for (const char* domain : {"Runtime.enable", "Log.enable", "Page.enable"}) {
    if (auto s = Call(domain, nlohmann::json::object(), true, timeout_s); !s.ok()) return s.status();
  }
  absl::StatusOr<nlohmann::json> navigated = Call("Page.navigate", {{"url", url}}, true, timeout_s);
  if (!navigated.ok()) return navigated.status();
  if (navigated->contains("errorText")) {
    return absl::UnavailableError(absl::StrCat("cannot load ", url, ": ", (*navigated)["errorText"].dump()));
  }
  return absl::OkStatus();
}

absl::StatusOr<nlohmann::json> HeadlessBrowser::Evaluate(const std::string& expression,
                                                         double timeout_s) {
  absl::StatusOr<nlohmann::json> result =
      Call("Runtime.evaluate",
           {{"expression", expression}, {"awaitPromise", true}, {"returnByValue", true}}, true,
           timeout_s);
  if (!result.ok()) return result.status();
  if (result->contains("exceptionDetails")) {
    const nlohmann::json& details = (*result)["exceptionDetails"];
    std::string text = details.value("text", "exception");
    if (details.contains("exception")) {
      absl::StrAppend(&text, " ", details["exception"].value("description", ""));
    }
    return absl::InternalError(absl::StrCat("in the page: ", text));
  }
  const nlohmann::json& value = (*result)["result"];
  return value.contains("value") ? value["value"] : nlohmann::json();
}

absl::StatusOr<std::string> HeadlessBrowser::Screenshot(double timeout_s) {
  absl::StatusOr<nlohmann::json> shot =
      Call("Page.captureScreenshot", {{"format", "png"}}, true, timeout_s);
  if (!shot.ok()) return shot.status();
  std::string png;
  if (!absl::Base64Unescape((*shot)["data"].get<std::string>(), &png)) {
    return absl::InternalError("Page.captureScreenshot: bad base64");
  }
  return png;
}

}  // namespace adit::server::testing
