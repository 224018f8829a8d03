#include "testing/source_dir.h"

namespace adit::bench {
const char* SourceDir() { return ADIT_SOURCE_DIR_PATH; }
}  // namespace adit::bench
