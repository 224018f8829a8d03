#include "testing/postgres_fixture.h"

#include <fcntl.h>
#include <libpq-fe.h>
#include <pwd.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>

#include <gtest/gtest.h>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/strip.h"

namespace adit::bench {
namespace {

constexpr int kPort = 5432;  // names the socket file in our own directory only
constexpr const char* kUser = "adit";
constexpr const char* kOwnerFile = "owner.pid";  // the PID of the process that started it

// The directory holding initdb and pg_ctl: PATH first, then the newest
// /usr/lib/postgresql/N/bin (Debian keeps the server binaries out of PATH).
std::string FindBinDir() {
  namespace fs = std::filesystem;
  if (const char* path = std::getenv("PATH")) {
    std::stringstream dirs(path);
    for (std::string dir; std::getline(dirs, dir, ':');) {
      if (!dir.empty() && access((fs::path(dir) / "initdb").c_str(), X_OK) == 0 &&
          access((fs::path(dir) / "pg_ctl").c_str(), X_OK) == 0) {
        return dir;
      }
    }
  }
  std::error_code ec;
  int best = -1;
  std::string found;
  for (const auto& entry : fs::directory_iterator("/usr/lib/postgresql", ec)) {
    const fs::path bin = entry.path() / "bin";
    const int version = std::atoi(entry.path().filename().c_str());
    if (version > best && access((bin / "initdb").c_str(), X_OK) == 0 &&
        access((bin / "pg_ctl").c_str(), X_OK) == 0) {
      best = version;
      found = bin.string();
    }
  }
  return found;
}

// A short directory (a Unix socket path has at most 107 bytes) under the temp dir.
absl::StatusOr<std::string> MakeDirectory() {
  std::string base = std::filesystem::temp_directory_path().string();
  if (base.size() > 60) base = "/tmp";
  std::string pattern = base + "/adit_pg_XXXXXX";
  if (mkdtemp(pattern.data()) == nullptr) {
    return absl::InternalError(absl::StrCat(pattern, ": mkdtemp: ", std::strerror(errno)));
  }
  if (getuid() == 0) {  // initdb refuses root: the cluster belongs to the postgres user
    const passwd* pg = getpwnam("postgres");
    if (pg == nullptr) {
      std::filesystem::remove_all(pattern);
      return absl::FailedPreconditionError(
          "running as root, and there is no `postgres` user to run the PostgreSQL server as: "
          "install Debian's postgresql package (scripts/install-deps.sh)");
    }
    if (chown(pattern.c_str(), pg->pw_uid, pg->pw_gid) != 0) {
      std::filesystem::remove_all(pattern);
      return absl::InternalError(absl::StrCat(pattern, ": chown: ", std::strerror(errno)));
    }
  }
  // Which process owns the cluster, so that a later start can stop it if that process died
  // without its teardown (killed by a test timeout, say).
  std::ofstream(pattern + "/" + kOwnerFile) << getpid() << "\n";
  return pattern;
}

// The directories of clusters whose owning process is gone (their owner file names a PID that
// no longer exists). A directory without the file is being set up, or not ours: left alone.
std::vector<std::string> OrphanDirectories() {
  std::vector<std::string> out;
  std::error_code ec;
  for (const char* base : {"/tmp", ""}) {
    const std::string root =
        *base ? std::string(base) : std::filesystem::temp_directory_path(ec).string();
    if (ec || (!*base && root == "/tmp")) continue;
    for (const auto& entry : std::filesystem::directory_iterator(root, ec)) {
      const std::string name = entry.path().filename().string();
      if (name.rfind("adit_pg_", 0) != 0) continue;
      std::ifstream in(entry.path() / kOwnerFile);
      pid_t pid = 0;
      if (!(in >> pid) || pid <= 0) continue;
      if (kill(pid, 0) != 0 && errno == ESRCH) out.push_back(entry.path().string());
    }
  }
  return out;
}

// The server's options; the socket in `dir` only.
std::string ServerOptions(const std::string& dir) {
  return absl::StrCat("-c listen_addresses='' -k ", dir, " -p ", kPort,
                      " -c fsync=on -c synchronous_commit=on -c max_connections=20"
                      " -c shared_buffers=16MB -c max_wal_senders=0 -c wal_level=minimal"
                      " -c recovery_init_sync_method=syncfs");
}

}  // namespace

absl::StatusOr<std::unique_ptr<PostgresServer>> PostgresServer::Start() {
  const std::string bin_dir = FindBinDir();
  if (bin_dir.empty()) {
    return absl::FailedPreconditionError(
        "PostgreSQL server binaries (initdb, pg_ctl) not found in PATH or "
        "/usr/lib/postgresql/*/bin: install Debian's postgresql package "
        "(scripts/install-deps.sh installs it)");
  }
  for (const std::string& orphan : OrphanDirectories()) {
    PostgresServer stale(bin_dir, orphan);  // its destructor stops it and removes the directory
    stale.running_ = std::filesystem::exists(orphan + "/data/postmaster.pid");
  }
  absl::StatusOr<std::string> dir = MakeDirectory();
  if (!dir.ok()) return dir.status();
  std::unique_ptr<PostgresServer> server(new PostgresServer(bin_dir, *dir));
  if (absl::Status s = server->Run("initdb", {"-D", *dir + "/data", "-U", kUser, "-A", "trust",
                                              "-E", "UTF8", "--locale=C", "--no-sync",
                                              "--no-instructions"});
      !s.ok()) {
    return s;
  }
  if (absl::Status s = server->Restart(); !s.ok()) return s;
  return server;
}

PostgresServer::PostgresServer(std::string bin_dir, std::string dir)
    : bin_dir_(std::move(bin_dir)), dir_(std::move(dir)) {}

PostgresServer::~PostgresServer() {
  // Immediate: the cluster is thrown away, so its shutdown checkpoint (seconds of fsyncs of
  // every test's database) would be wasted.
  if (running_) Stop("immediate").IgnoreError();
  std::error_code ec;
  std::filesystem::remove_all(dir_, ec);
}

absl::Status PostgresServer::Run(const std::string& program,
                                 const std::vector<std::string>& args) const {
  std::vector<std::string> argv;
  if (getuid() == 0) argv = {"runuser", "-u", "postgres", "--"};
  argv.push_back(bin_dir_ + "/" + program);
  argv.insert(argv.end(), args.begin(), args.end());
  const std::string log = dir_ + "/" + program + ".out";
  // posix_spawn, not fork: the test process may have threads (gRPC's) already.
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, STDIN_FILENO, "/dev/null", O_RDONLY, 0);
  posix_spawn_file_actions_addopen(&actions, STDOUT_FILENO, log.c_str(),
                                   O_WRONLY | O_CREAT | O_TRUNC, 0666);
  posix_spawn_file_actions_adddup2(&actions, STDOUT_FILENO, STDERR_FILENO);
  std::vector<char*> c_argv;
  for (std::string& a : argv) c_argv.push_back(a.data());
  c_argv.push_back(nullptr);
  pid_t pid = 0;
  const int spawned = posix_spawnp(&pid, c_argv[0], &actions, nullptr, c_argv.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  if (spawned != 0) {
    return absl::InternalError(absl::StrCat(c_argv[0], ": cannot run: ", std::strerror(spawned)));
  }
  int status = 0;
  while (waitpid(pid, &status, 0) < 0 && errno == EINTR) {
  }
  if (WIFEXITED(status) && WEXITSTATUS(status) == 0) return absl::OkStatus();
  std::ifstream in(log);
  std::stringstream out;
  out << in.rdbuf();
  std::string text = out.str();
  if (text.size() > 2000) text = text.substr(text.size() - 2000);
  return absl::InternalError(absl::StrCat(absl::StrJoin(argv, " "), ": exit status ",
                                          WIFEXITED(status) ? WEXITSTATUS(status) : -1, ": ",
                                          absl::StripAsciiWhitespace(text)));
}

absl::Status PostgresServer::Restart() {
  // -w: pg_ctl waits until the server accepts connections, at most -t seconds.
  absl::Status s = Run("pg_ctl", {"-D", dir_ + "/data", "-l", dir_ + "/server.log", "-w", "-t",
                                  "30", "-o", ServerOptions(dir_), "start"});
  if (!s.ok()) {
    std::ifstream in(dir_ + "/server.log");
    std::stringstream log;
    log << in.rdbuf();
    return absl::InternalError(absl::StrCat(s.message(), "; server log: ", log.str()));
  }
  running_ = true;
  return absl::OkStatus();
}

absl::Status PostgresServer::Stop(const std::string& mode) {
  running_ = false;
  return Run("pg_ctl", {"-D", dir_ + "/data", "-m", mode, "-w", "-t", "30", "stop"});
}

std::string PostgresServer::Uri(const std::string& database) const {
  return absl::StrCat("postgresql:///", database, "?host=", dir_, "&port=", kPort,
                      "&user=", kUser);
}

absl::Status PostgresServer::Exec(const std::string& database, const std::string& sql) const {
  PGconn* conn = PQconnectdb(Uri(database).c_str());
  absl::Status status;
  if (PQstatus(conn) != CONNECTION_OK) {
    status = absl::UnavailableError(absl::StrCat(Uri(database), ": ", PQerrorMessage(conn)));
  } else {
    PGresult* r = PQexec(conn, sql.c_str());
    const ExecStatusType type = PQresultStatus(r);
    if (type != PGRES_COMMAND_OK && type != PGRES_TUPLES_OK) {
      status = absl::InternalError(absl::StrCat(sql, ": ", PQresultErrorMessage(r)));
    }
    PQclear(r);
  }
  PQfinish(conn);
  return status;
}

absl::StatusOr<std::string> PostgresServer::CreateDatabase() {
  const std::string name = absl::StrCat("adit_test_", databases_++);
  if (absl::Status s = Exec("postgres", absl::StrCat("CREATE DATABASE ", name)); !s.ok()) {
    return s;
  }
  return Uri(name);
}

namespace {

std::unique_ptr<PostgresServer>* shared_server = nullptr;
absl::Status* shared_error = nullptr;

// Stops the shared server after the last test.
class StopSharedPostgres : public ::testing::Environment {
 public:
  void TearDown() override {
    if (shared_server) shared_server->reset();
  }
};
::testing::Environment* const stop_shared_postgres =
    ::testing::AddGlobalTestEnvironment(new StopSharedPostgres);

}  // namespace

absl::StatusOr<PostgresServer*> SharedPostgres() {
  if (shared_error) return *shared_error;
  if (shared_server) return shared_server->get();
  absl::StatusOr<std::unique_ptr<PostgresServer>> started = PostgresServer::Start();
  if (!started.ok()) {
    shared_error = new absl::Status(started.status());
    return *shared_error;
  }
  shared_server = new std::unique_ptr<PostgresServer>(std::move(*started));
  return shared_server->get();
}

}  // namespace adit::bench
