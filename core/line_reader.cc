#include "core/line_reader.h"

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <fstream>

#include <zlib.h>

#include "absl/strings/str_cat.h"

namespace adit::core {

absl::StatusOr<std::unique_ptr<LineReader>> LineReader::Open(const std::string& path) {
  gzFile gz = gzopen(path.c_str(), "rb");
  if (gz == nullptr) {
    return absl::NotFoundError(absl::StrCat(path, ": cannot open: ", std::strerror(errno)));
  }
  gzbuffer(gz, 1 << 17);
  return std::unique_ptr<LineReader>(new LineReader(path, gz));
}

LineReader::~LineReader() {
  if (gz_ != nullptr) gzclose(static_cast<gzFile>(gz_));
}

bool LineReader::Next(std::string_view* line) {
  if (gz_ == nullptr || !status_.ok()) return false;
  gzFile gz = static_cast<gzFile>(gz_);
  buffer_.clear();
  char chunk[8192];
  bool got_any = false;
  while (gzgets(gz, chunk, sizeof(chunk)) != nullptr) {
    got_any = true;
    const size_t n = std::strlen(chunk);
    buffer_.append(chunk, n);
    if (n > 0 && chunk[n - 1] == '\n') break;
  }
  if (!got_any) {
    int err = 0;
    const char* msg = gzerror(gz, &err);
    if (err != Z_OK && err != Z_STREAM_END) {
      status_ = absl::DataLossError(absl::StrCat(path_, ":", line_number_ + 1, ": read error: ", msg));
    }
    return false;
  }
  ++line_number_;
  while (!buffer_.empty() && (buffer_.back() == '\n' || buffer_.back() == '\r')) buffer_.pop_back();
  *line = buffer_;
  return true;
}

absl::Status LineReader::Error(std::string_view reason) const {
  return absl::InvalidArgumentError(absl::StrCat(path_, ":", line_number_, ": ", std::string(reason)));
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
