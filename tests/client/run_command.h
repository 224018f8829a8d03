// Runs a command-line tool of the build (ADIT_CLI_PATH) in a shell and captures its exit code,
// stdout and stderr; parses the last stdout line as JSON (the CLI contract).
// Thread-safety: one call at a time per process (stderr goes to a per-process temp file).
#pragma once

#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include <nlohmann/json.hpp>

namespace adit::client::testing {

struct RunResult {
  int exit_code = -1;
  std::string out;  // stdout
  std::string err;  // stderr
};

inline RunResult RunAdit(const std::string& args, const std::string& env = "") {
  const std::filesystem::path err_file =
      std::filesystem::temp_directory_path() / ("adit_cli_test_" + std::to_string(getpid()) + ".err");
  const std::string command =
      env + " " + std::string(ADIT_CLI_PATH) + " " + args + " 2>" + err_file.string();
  RunResult result;
  FILE* pipe = popen(command.c_str(), "r");
  if (pipe == nullptr) return result;
  char buffer[4096];
  size_t n;
  while ((n = fread(buffer, 1, sizeof(buffer), pipe)) > 0) result.out.append(buffer, n);
  const int status = pclose(pipe);
  result.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  std::ifstream err(err_file);
  std::stringstream ss;
  ss << err.rdbuf();
  result.err = ss.str();
  std::filesystem::remove(err_file);
  return result;
}

inline nlohmann::json LastJsonLine(const std::string& out) {
  std::istringstream in(out);
  std::string line, last;
  while (std::getline(in, line)) {
    if (!line.empty()) last = line;
  }
  return nlohmann::json::parse(last, nullptr, /*allow_exceptions=*/false);
}

}  // namespace adit::client::testing
