#include "core/pose2.h"

#include <cstdio>

namespace adit::core {

std::string Pose2::ToString() const {
  char buf[96];
  std::snprintf(buf, sizeof(buf), "(%.6f, %.6f, %.6f)", x_, y_, theta_);
  return buf;
}

}  // namespace adit::core
