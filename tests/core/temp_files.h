// Files for the core tests: a temporary file written with exact bytes, and a file's text read
// back (gzip-decompressed when it is compressed).
// Thread-safety: free functions; distinct names per test keep tests apart.
#pragma once

#include <fstream>
#include <string>

#include <gtest/gtest.h>
#include <zlib.h>

namespace adit::core::testfiles {

// TempDir()/adit_NAME.
inline std::string TempPath(const std::string& name) { return ::testing::TempDir() + "/adit_" + name; }

// Writes `contents` to TempPath(name) and returns the path.
inline std::string WriteTemp(const std::string& name, const std::string& contents) {
  const std::string path = TempPath(name);
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out << contents;
  return path;
}

// The decompressed (or plain) contents; "" when the file cannot be opened.
inline std::string ReadText(const std::string& path) {
  gzFile gz = gzopen(path.c_str(), "rb");
  std::string text;
  if (gz == nullptr) return text;
  char chunk[1 << 15];
  int n;
  while ((n = gzread(gz, chunk, sizeof(chunk))) > 0) text.append(chunk, size_t(n));
  gzclose(gz);
  return text;
}

}  // namespace adit::core::testfiles
