// The benchmark logs of slam_bench and rbpf_bench: ../shared/data/carmen/{intel,aces,fr079}.clf.gz
// with their .relations when no --log is given, and the check that --relations pair with --log.
// Thread-safety: a pure function.
#pragma once

#include <filesystem>
#include <iostream>
#include <string>
#include <vector>

#include "testing/source_dir.h"

namespace adit::bench {

// Fills the defaults when `logs` is empty; false (with a message on stderr) when `relations` is
// neither empty nor one per log.
inline bool ResolveBenchmarkLogs(std::vector<std::string>* logs, std::vector<std::string>* relations) {
  const std::filesystem::path data = std::filesystem::path(ADIT_SOURCE_DIR) / ".." / "shared" / "data" / "carmen";
  if (logs->empty()) {
    for (const char* name : {"intel", "aces", "fr079"}) {
      logs->push_back((data / (std::string(name) + ".clf.gz")).string());
      relations->push_back((data / (std::string(name) + ".relations")).string());
    }
  }
  if (!relations->empty() && relations->size() != logs->size()) {
    std::cerr << "error: give one --relations per --log, or none (no accuracy figures)\n";
    return false;
  }
  return true;
}

}  // namespace adit::bench
