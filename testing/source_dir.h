// The source tree's root, for tests and benchmarks that read data/, config/ or ../shared/data.
// It is compiled into one object (testing/source_dir.cc) rather than passed as a -D to every
// test, so that objects of different checkouts hash alike in ccache (base_dir rewrites paths in
// include options, never inside -D values).
// Thread-safety: a constant.
#pragma once

namespace adit::bench {
const char* SourceDir();
}  // namespace adit::bench

#define ADIT_SOURCE_DIR ::adit::bench::SourceDir()
