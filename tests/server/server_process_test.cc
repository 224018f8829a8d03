// End-to-end: the real adit-server binary as a child process. Upload, acknowledge, SIGKILL,
// restart on the same data directory: every acknowledged submap is there, byte-identical, and
// a resend is acknowledged as duplicates without double storage.
#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <fstream>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <sqlite3.h>

#include "absl/strings/match.h"
#include "server/submap_store.h"
#include "tests/server/test_util.h"

namespace adit::server {
namespace {

using testing::Context;
using testing::MakeSubmap;
using testing::TempDir;

// A child adit-server; its stdout is read up to the "listening on" line.
class ServerProcess {
 public:
  explicit ServerProcess(std::vector<std::string> args) {
    int out[2];
    if (pipe2(out, O_CLOEXEC) != 0) return;
    pid_ = fork();
    if (pid_ == 0) {
      dup2(out[1], STDOUT_FILENO);
      std::vector<char*> argv;
      std::string binary = ADIT_SERVER_BINARY;
      argv.push_back(binary.data());
      for (auto& a : args) argv.push_back(a.data());
      argv.push_back(nullptr);
      execv(binary.c_str(), argv.data());
      _exit(127);
    }
    close(out[1]);
    stdout_fd_ = out[0];
  }
  ~ServerProcess() {
    if (pid_ > 0) Kill(SIGKILL);
    if (stdout_fd_ >= 0) close(stdout_fd_);
  }

  // Reads stdout lines until "adit-server listening on HOST:PORT" (deadline 20 s); returns
  // HOST:PORT, or "" when the process exits first or the deadline passes.
  std::string WaitForAddress() {
    const std::string marker = "adit-server listening on ";
    if (!WaitForLine(marker)) return "";
    const size_t pos = output_.find(marker);
    const size_t end = output_.find('\n', pos);
    return output_.substr(pos + marker.size(), end - pos - marker.size());
  }

  // Reads stdout until a line containing `prefix` (deadline 20 s); false if none.
  bool WaitForLine(const std::string& prefix) {
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(20);
    for (;;) {
      const size_t pos = output_.find(prefix);
      if (pos != std::string::npos && output_.find('\n', pos) != std::string::npos) return true;
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
          deadline - std::chrono::steady_clock::now());
      if (left.count() <= 0) return false;
      pollfd p{stdout_fd_, POLLIN, 0};
      if (poll(&p, 1, int(left.count())) <= 0) return false;
      char chunk[512];
      const ssize_t n = read(stdout_fd_, chunk, sizeof(chunk));
      if (n <= 0) return false;  // the server exited
      output_.append(chunk, size_t(n));
    }
  }
  const std::string& output() const { return output_; }

  // Sends `signal` and reaps the process; returns its wait status.
  int Kill(int signal) {
    if (pid_ <= 0) return -1;
    kill(pid_, signal);
    int status = 0;
    waitpid(pid_, &status, 0);
    pid_ = -1;
    return status;
  }

 private:
  pid_t pid_ = -1;
  int stdout_fd_ = -1;
  std::string output_;
};

std::vector<std::string> ServerArgs(const TempDir& dir) {
  return {"--data", dir.file("data"), "--listen", "127.0.0.1:0", "--tokens", dir.file("tokens")};
}

void WriteTokens(const TempDir& dir) {
  std::ofstream(dir.file("tokens")) << "tok-alpha robot alpha\ntok-admin admin\n";
}

TEST(ServerProcessTest, EveryAcknowledgedSubmapSurvivesSigkill) {
  TempDir dir;
  WriteTokens(dir);
  constexpr int kSubmaps = 30;
  std::vector<adit::v1::Submap> sent;
  for (int i = 0; i < kSubmaps; ++i) sent.push_back(MakeSubmap("alpha", i));

  std::vector<int64_t> acked;
  {
    ServerProcess server(ServerArgs(dir));
    const std::string address = server.WaitForAddress();
    ASSERT_FALSE(address.empty()) << "adit-server did not start";
    EXPECT_FALSE(absl::StrContains(server.output(), "loopback clients only"));
    auto stub = adit::v1::RobotService::NewStub(testing::InsecureChannel(address));
    auto context = Context("tok-alpha");
    auto stream = stub->UploadSubmaps(context.get());
    // Send everything without waiting, then read acknowledgements; kill in the middle.
    for (const auto& s : sent) {
      adit::v1::UploadSubmapsRequest request;
      *request.mutable_submap() = s;
      ASSERT_TRUE(stream->Write(request));
    }
    for (int i = 0; i < kSubmaps * 2 / 3; ++i) {
      adit::v1::UploadSubmapsResponse response;
      ASSERT_TRUE(stream->Read(&response));
      ASSERT_EQ(response.code(), 0) << response.message();
      EXPECT_FALSE(response.duplicate());
      acked.push_back(response.index());
    }
    const int status = server.Kill(SIGKILL);
    EXPECT_TRUE(WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL);
    context->TryCancel();
  }
  ASSERT_EQ(acked.size(), size_t(kSubmaps * 2 / 3));
  for (size_t i = 0; i < acked.size(); ++i) EXPECT_EQ(acked[i], int64_t(i));

  // With the server dead, the store itself holds every acknowledged submap, byte-identical.
  int64_t stored = 0;
  {
    auto store = SubmapStore::Open(dir.file("data"));
    ASSERT_TRUE(store.ok()) << store.status();
    stored = (*store)->submap_count();
    EXPECT_GE(stored, int64_t(acked.size()));
    for (int64_t index : acked) {
      auto bytes = (*store)->GetSubmapBytes(0, index);
      ASSERT_TRUE(bytes.ok()) << index;
      EXPECT_EQ(*bytes, sent[size_t(index)].SerializeAsString()) << index;
    }
  }

  // Restart on the same directory.
  ServerProcess server(ServerArgs(dir));
  const std::string address = server.WaitForAddress();
  ASSERT_FALSE(address.empty());
  EXPECT_TRUE(absl::StrContains(server.output(), "restored " + std::to_string(stored)))
      << server.output();
  auto channel = testing::InsecureChannel(address);
  auto map = adit::v1::MapService::NewStub(channel);
  auto robot = adit::v1::RobotService::NewStub(channel);
  {
    adit::v1::GetGraphResponse graph;
    auto ctx = Context("tok-admin");
    ASSERT_TRUE(map->GetGraph(ctx.get(), {}, &graph).ok());
    // Served once the decided submaps are in the graph; those the graph had not decided when
    // it was killed are searched behind them while serving.
    EXPECT_LE(graph.nodes_size(), stored);
  }
  for (int64_t index : acked) {
    adit::v1::GetSubmapRequest req;
    req.set_robot("alpha");
    req.set_index(index);
    adit::v1::GetSubmapResponse resp;
    auto ctx = Context("tok-admin");
    ASSERT_TRUE(map->GetSubmap(ctx.get(), req, &resp).ok()) << index;
    EXPECT_EQ(resp.submap().SerializeAsString(), sent[size_t(index)].SerializeAsString());
  }
  {  // The robot asks where to resume.
    adit::v1::RegisterRobotRequest req;
    req.set_robot("alpha");
    adit::v1::RegisterRobotResponse resp;
    auto ctx = Context("tok-alpha");
    ASSERT_TRUE(robot->RegisterRobot(ctx.get(), req, &resp).ok());
    EXPECT_EQ(resp.next_submap_index(), stored);
  }
  // The client resends everything it has not seen acknowledged... and, to be safe, all of it:
  // stored ones come back as duplicates, the rest is stored now.
  auto up = testing::Upload(*robot, "tok-alpha", sent);
  ASSERT_TRUE(up.status.ok()) << up.status.error_message();
  ASSERT_EQ(up.acks.size(), size_t(kSubmaps));
  for (int i = 0; i < kSubmaps; ++i) {
    EXPECT_EQ(up.acks[size_t(i)].code(), 0) << up.acks[size_t(i)].message();
    EXPECT_EQ(up.acks[size_t(i)].duplicate(), i < stored) << i;
  }
  adit::v1::ListRobotsResponse robots;
  auto ctx = Context("tok-admin");
  ASSERT_TRUE(map->ListRobots(ctx.get(), {}, &robots).ok());
  ASSERT_EQ(robots.robots_size(), 1);
  EXPECT_EQ(robots.robots(0).submaps(), kSubmaps);
  {  // Every one of them reaches the graph.
    adit::v1::FinishTrajectoryRequest req;
    req.set_robot("alpha");
    adit::v1::FinishTrajectoryResponse resp;
    auto finish = Context("tok-alpha");
    ASSERT_TRUE(robot->FinishTrajectory(finish.get(), req, &resp).ok());
    EXPECT_EQ(resp.submaps(), kSubmaps);
  }

  // A clean shutdown on SIGTERM.
  const int status = server.Kill(SIGTERM);
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << status;
}

TEST(ServerProcessTest, HealthCheckModeAndStartErrors) {
  TempDir dir;
  WriteTokens(dir);
  ServerProcess server(ServerArgs(dir));
  const std::string address = server.WaitForAddress();
  ASSERT_FALSE(address.empty());
  const std::string probe = std::string(ADIT_SERVER_BINARY) + " --health-check " + address +
                            " > /dev/null 2>&1";
  EXPECT_EQ(std::system(probe.c_str()), 0);
  // A second server on the same data directory is refused with a clear error.
  {
    std::vector<std::string> args = ServerArgs(dir);
    ServerProcess second(args);
    EXPECT_EQ(second.WaitForAddress(), "");
  }
  server.Kill(SIGTERM);
  EXPECT_NE(std::system(probe.c_str()), 0);
}

// The exit status and stderr of `adit-server ARGS`.
std::pair<int, std::string> RunServer(const TempDir& dir, const std::string& args) {
  const std::string err = dir.file("stderr");
  const int status =
      std::system((std::string(ADIT_SERVER_BINARY) + " " + args + " > /dev/null 2> " + err).c_str());
  std::ifstream in(err);
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1,
          std::string(std::istreambuf_iterator<char>(in), {})};
}

TEST(ServerProcessTest, OneOfDataAndStoreAndTheStoresErrorNamesTheUriWithoutThePassword) {
  TempDir dir;
  const auto [neither, neither_err] = RunServer(dir, "--listen 127.0.0.1:0");
  EXPECT_EQ(neither, 2);
  EXPECT_THAT(neither_err, ::testing::HasSubstr("give one of --data DIR (SQLite) and --store"));
  const auto [both, both_err] =
      RunServer(dir, "--data " + dir.file("data") + " --store postgresql:///x --listen 127.0.0.1:0");
  EXPECT_EQ(both, 2);
  // No PostgreSQL server listens in `dir`: a start error naming the URI and the reason.
  const std::string uri = "'postgresql://adit:s3cret@/maps?host=" + dir.path() + "'";
  const auto [unreachable, unreachable_err] = RunServer(dir, "--store " + uri + " --listen 127.0.0.1:0");
  EXPECT_EQ(unreachable, 1);
  EXPECT_THAT(unreachable_err,
              ::testing::HasSubstr("postgresql://adit@/maps?host=" + dir.path() + ": cannot connect"));
  EXPECT_THAT(unreachable_err, ::testing::Not(::testing::HasSubstr("s3cret")));
}

TEST(ServerProcessTest, SigtermBeforeTheServerIsReadyExitsPromptlyWithZero) {
  TempDir dir;
  WriteTokens(dir);
  { ASSERT_TRUE(SubmapStore::Open(dir.file("data")).ok()); }
  // Another connection holds the database's write lock: the server's start waits for it (up
  // to SQLite's busy timeout, 10 s), as it would in a long restore.
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open((dir.file("data") + "/adit.sqlite3").c_str(), &db), SQLITE_OK);
  ASSERT_EQ(sqlite3_exec(db, "BEGIN IMMEDIATE", nullptr, nullptr, nullptr), SQLITE_OK);
  ServerProcess server(ServerArgs(dir));
  ASSERT_TRUE(server.WaitForLine("adit-server: opening the store in "));
  const auto t0 = std::chrono::steady_clock::now();
  const int status = server.Kill(SIGTERM);
  const double exit_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  sqlite3_close(db);
  ASSERT_TRUE(WIFEXITED(status)) << status;
  EXPECT_EQ(WEXITSTATUS(status), 0);
  EXPECT_LT(exit_s, 5.0);  // not after the 10 s busy timeout
  EXPECT_FALSE(absl::StrContains(server.output(), "listening on")) << server.output();
}

}  // namespace
}  // namespace adit::server
