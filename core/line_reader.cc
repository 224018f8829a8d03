#include "core/line_reader.h"

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <fstream>

#include <zlib.h>

#include "absl/strings/str_cat.h"

namespace adit::core {

// Decoded bytes in chunks: Append adds up to `max` bytes to `out` and returns how many, 0 at the
// end; an error message once the bytes cannot be decoded (the bytes before it are returned first).
class LineReader::Source {
 public:
  virtual ~Source() = default;
  virtual absl::StatusOr<size_t> Append(std::string* out, size_t max) = 0;
};

namespace {

constexpr size_t kChunkBytes = size_t{1} << 17;

// A file through zlib's gz* functions (plain files are read as they are).
class GzFileSource : public LineReader::Source {
 public:
  explicit GzFileSource(gzFile gz) : gz_(gz), buffer_(new char[kChunkBytes]) {}
  ~GzFileSource() override { gzclose(gz_); }
  absl::StatusOr<size_t> Append(std::string* out, size_t max) override {
    const int got = gzread(gz_, buffer_.get(), unsigned(std::min(max, kChunkBytes)));
    int err = Z_OK;
    const char* message = gzerror(gz_, &err);
    if (got > 0) {
      out->append(buffer_.get(), size_t(got));
      return size_t(got);
    }
    // gzread reports a truncated member (Z_BUF_ERROR) as the end of the file: an error here.
    if (got < 0 || (err != Z_OK && err != Z_STREAM_END)) return absl::DataLossError(message);
    return size_t{0};
  }

 private:
  gzFile gz_;
  std::unique_ptr<char[]> buffer_;  // not zero-filled
};

// Bytes in memory that are not gzip: returned as they are.
class PlainBytesSource : public LineReader::Source {
 public:
  explicit PlainBytesSource(std::string bytes) : bytes_(std::move(bytes)) {}
  absl::StatusOr<size_t> Append(std::string* out, size_t max) override {
    const size_t k = std::min(max, bytes_.size() - at_);
    out->append(bytes_, at_, k);
    at_ += k;
    return k;
  }

 private:
  std::string bytes_;
  size_t at_ = 0;
};

bool StartsGzipMember(const unsigned char* p, size_t n) {
  return n >= 2 && p[0] == 0x1f && p[1] == 0x8b;
}

// gzip bytes in memory, decoded like gzread: members one after another, bytes after the last
// member that do not start another ignored; a corrupt or truncated member is an error.
class GzipBytesSource : public LineReader::Source {
 public:
  explicit GzipBytesSource(std::string bytes) : bytes_(std::move(bytes)) {
    strm_.next_in = reinterpret_cast<unsigned char*>(bytes_.data());
    strm_.avail_in = unsigned(bytes_.size());
    if (inflateInit2(&strm_, 15 + 16) != Z_OK) error_ = "cannot initialise zlib";
  }
  ~GzipBytesSource() override { inflateEnd(&strm_); }
  absl::StatusOr<size_t> Append(std::string* out, size_t max) override {
    unsigned char chunk[16384];
    strm_.next_out = chunk;
    strm_.avail_out = unsigned(std::min(max, sizeof(chunk)));
    const unsigned asked = strm_.avail_out;
    while (strm_.avail_out > 0 && error_.empty() && !done_) {
      if (!in_member_) {
        if (!StartsGzipMember(strm_.next_in, strm_.avail_in)) {
          done_ = true;  // the end, or trailing bytes that start no member
          break;
        }
        inflateReset(&strm_);
        in_member_ = true;
      }
      const int r = inflate(&strm_, Z_NO_FLUSH);
      if (r == Z_STREAM_END) {
        in_member_ = false;
      } else if (r == Z_BUF_ERROR && strm_.avail_in == 0) {
        error_ = "unexpected end of file";
      } else if (r != Z_OK && r != Z_BUF_ERROR) {
        error_ = strm_.msg != nullptr ? strm_.msg : "invalid compressed data";
      }
    }
    const size_t got = asked - strm_.avail_out;
    if (got == 0 && !error_.empty()) return absl::DataLossError(error_);
    out->append(reinterpret_cast<const char*>(chunk), got);
    return got;
  }

 private:
  std::string bytes_;
  z_stream strm_{};
  bool in_member_ = false;
  bool done_ = false;
  std::string error_;
};

std::unique_ptr<LineReader::Source> BytesSource(std::string bytes) {
  if (StartsGzipMember(reinterpret_cast<const unsigned char*>(bytes.data()), bytes.size())) {
    return std::make_unique<GzipBytesSource>(std::move(bytes));
  }
  return std::make_unique<PlainBytesSource>(std::move(bytes));
}

// Every byte of `source`, with the errors LineReader gives (the line is the one being read).
absl::StatusOr<std::string> ReadAll(const std::string& name, LineReader::Source& source) {
  std::string text;
  while (true) {
    absl::StatusOr<size_t> got = source.Append(&text, kChunkBytes);
    if (!got.ok()) {
      const int64_t line = 1 + std::count(text.begin(), text.end(), '\n');
      return absl::DataLossError(
          absl::StrCat(name, ":", line, ": read error: ", got.status().message()));
    }
    if (*got == 0) break;
  }
  return text;
}

absl::StatusOr<gzFile> OpenGz(const std::string& path) {
  gzFile gz = gzopen(path.c_str(), "rb");
  if (gz == nullptr) {
    return absl::NotFoundError(absl::StrCat(path, ": cannot open: ", std::strerror(errno)));
  }
  gzbuffer(gz, 1 << 17);
  return gz;
}

}  // namespace

LineReader::LineReader(std::string path, std::unique_ptr<Source> source)
    : path_(std::move(path)), source_(std::move(source)) {}

LineReader::~LineReader() = default;

absl::StatusOr<std::unique_ptr<LineReader>> LineReader::Open(const std::string& path) {
  absl::StatusOr<gzFile> gz = OpenGz(path);
  if (!gz.ok()) return gz.status();
  return std::unique_ptr<LineReader>(new LineReader(path, std::make_unique<GzFileSource>(*gz)));
}

std::unique_ptr<LineReader> LineReader::FromBytes(std::string name, std::string bytes) {
  return std::unique_ptr<LineReader>(new LineReader(std::move(name), BytesSource(std::move(bytes))));
}

bool LineReader::Next(std::string_view* line) {
  if (!status_.ok()) return false;
  while (true) {
    const size_t nl = pending_.find('\n', scanned_);
    if (nl != std::string::npos) {
      line_.assign(pending_, pending_begin_, nl - pending_begin_);
      pending_begin_ = scanned_ = nl + 1;
      break;
    }
    scanned_ = pending_.size();
    if (end_) {
      if (pending_begin_ == pending_.size()) return false;
      line_.assign(pending_, pending_begin_);
      pending_begin_ = scanned_ = pending_.size();
      break;
    }
    pending_.erase(0, pending_begin_);
    scanned_ -= pending_begin_;
    pending_begin_ = 0;
    absl::StatusOr<size_t> got = source_->Append(&pending_, kChunkBytes);
    if (!got.ok()) {
      status_ = absl::DataLossError(
          absl::StrCat(path_, ":", line_number_ + 1, ": read error: ", got.status().message()));
      return false;
    }
    if (*got == 0) end_ = true;
  }
  ++line_number_;
  while (!line_.empty() && line_.back() == '\r') line_.pop_back();
  *line = line_;
  return true;
}

absl::Status LineReader::Error(std::string_view reason) const {
  return absl::InvalidArgumentError(absl::StrCat(path_, ":", line_number_, ": ", std::string(reason)));
}

absl::StatusOr<std::string> ReadTextFile(const std::string& path) {
  absl::StatusOr<gzFile> gz = OpenGz(path);
  if (!gz.ok()) return gz.status();
  GzFileSource source(*gz);
  return ReadAll(path, source);
}

absl::StatusOr<std::string> DecodeTextBytes(const std::string& name, std::string bytes) {
  std::unique_ptr<LineReader::Source> source = BytesSource(std::move(bytes));
  return ReadAll(name, *source);
}

absl::Status WriteFileAtomically(const std::string& path, std::string_view contents) {
  const std::string tmp = path + ".tmp";
  const bool gzip = path.size() > 3 && path.compare(path.size() - 3, 3, ".gz") == 0;
  if (gzip) {
    gzFile gz = gzopen(tmp.c_str(), "wb6");
    if (gz == nullptr) return absl::PermissionDeniedError(absl::StrCat(tmp, ": cannot create"));
    const bool ok = contents.empty() ||
                    gzwrite(gz, contents.data(), unsigned(contents.size())) == int(contents.size());
    if (gzclose(gz) != Z_OK || !ok) return absl::DataLossError(absl::StrCat(tmp, ": write failed"));
  } else {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) return absl::PermissionDeniedError(absl::StrCat(tmp, ": cannot create: ", std::strerror(errno)));
    out.write(contents.data(), std::streamsize(contents.size()));
    out.close();
    if (!out) return absl::DataLossError(absl::StrCat(tmp, ": write failed"));
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    return absl::DataLossError(absl::StrCat(path, ": rename failed: ", std::strerror(errno)));
  }
  return absl::OkStatus();
}

}  // namespace adit::core
