#include "core/process_memory.h"

#include <malloc.h>
#include <sys/resource.h>

#include <fstream>
#include <string>

namespace adit::core {

double PeakRssMb() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return double(usage.ru_maxrss) / 1024.0;  // KiB on Linux
}

double CurrentRssMb() {
  std::ifstream status("/proc/self/status");
  std::string key;
  while (status >> key) {
    if (key == "VmRSS:") {
      double kb = 0;
      status >> kb;
      return kb / 1024.0;
    }
    status.ignore(1 << 12, '\n');
  }
  return 0;
}

void ReturnLargeAllocationsToSystem() {
  // A fixed M_MMAP_THRESHOLD also disables the dynamic adjustment (mallopt(3)).
  mallopt(M_MMAP_THRESHOLD, 1 << 20);
}

}  // namespace adit::core
