// Reads a text file line by line, plain or gzip-compressed (zlib detects which), keeping the
// 1-based line number for error messages ("intel.clf:1234: FLASER: expected 180 ranges").
// Thread-safety: none (one reader per thread).
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <string_view>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace adit::core {

class LineReader {
 public:
  static absl::StatusOr<std::unique_ptr<LineReader>> Open(const std::string& path);
  ~LineReader();
  LineReader(const LineReader&) = delete;
  LineReader& operator=(const LineReader&) = delete;

  // Next line without its trailing "\n" / "\r\n". False at end of file; a read error
  // is reported by status().
  bool Next(std::string_view* line);
  int64_t line_number() const { return line_number_; }
  const std::string& path() const { return path_; }
  const absl::Status& status() const { return status_; }

  // InvalidArgument "PATH:LINE: reason" for the current line.
  absl::Status Error(std::string_view reason) const;

 private:
  LineReader(std::string path, void* gz) : path_(std::move(path)), gz_(gz) {}
  std::string path_;
  void* gz_ = nullptr;  // gzFile
  std::string buffer_;
  int64_t line_number_ = 0;
  absl::Status status_;
};

// Writes a file atomically (temporary file + rename); gzip-compressed when `path` ends in ".gz".
absl::Status WriteFileAtomically(const std::string& path, std::string_view contents);

}  // namespace adit::core
