// ADIT_FUZZ_CHECK's failure path (fuzz/fuzz_targets.h).
// Thread-safety: reentrant (writes one message to stderr, then aborts).
#include <cstdio>
#include <cstdlib>
#include <string>

#include "fuzz/fuzz_targets.h"

namespace adit::fuzz {

void CheckFailed(const char* file, int line, std::string_view what) {
  const std::string message(what);
  std::fprintf(stderr, "fuzz check failed: %s:%d: %s\n", file, line, message.c_str());
  std::fflush(stderr);
  std::abort();
}

}  // namespace adit::fuzz
