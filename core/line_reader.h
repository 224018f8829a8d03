// Reads a text file line by line, plain or gzip-compressed (zlib detects which), keeping the
// 1-based line number for error messages ("intel.clf:1234: FLASER: expected 180 ranges").
// FromBytes reads the bytes of such a file from memory the same way (the fuzz targets in fuzz/
// and tests use it); its `name` stands for the path in every message.
// Lines end at "\n" (a NUL byte is an ordinary byte); trailing "\r"s are dropped. gzip: members
// are read one after another and bytes after the last member that do not start another are
// ignored (as zlib's gzread does); a truncated or corrupt member is DataLoss
// "PATH:LINE: read error: ..." naming the line that could not be read.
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
  // `bytes` as a file holds them (plain or gzip); `name` is used as the path in messages.
  static std::unique_ptr<LineReader> FromBytes(std::string name, std::string bytes);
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

  // Decoded bytes (a gzip file decompressed), in chunks; defined in line_reader.cc.
  class Source;

 private:
  LineReader(std::string path, std::unique_ptr<Source> source);
  std::string path_;
  std::unique_ptr<Source> source_;
  std::string pending_;   // decoded bytes from pending_begin_ on are not yet returned as lines
  size_t pending_begin_ = 0;
  size_t scanned_ = 0;    // pending_[pending_begin_, scanned_) holds no "\n"
  bool end_ = false;      // the source has no more bytes
  std::string line_;
  int64_t line_number_ = 0;
  absl::Status status_;
};

// The whole decoded text of a file (plain or gzip) / of bytes as a file holds them, with the
// errors of LineReader ("PATH: cannot open", "PATH:LINE: read error: ...").
absl::StatusOr<std::string> ReadTextFile(const std::string& path);
absl::StatusOr<std::string> DecodeTextBytes(const std::string& name, std::string bytes);

// Writes a file atomically (temporary file + rename); gzip-compressed when `path` ends in ".gz".
absl::Status WriteFileAtomically(const std::string& path, std::string_view contents);

}  // namespace adit::core
