#include "core/line_reader.h"

#include <string>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <zlib.h>

#include "core/carmen_line.h"
#include "core/carmen_reader.h"
#include "tests/core/temp_files.h"

namespace adit::core {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;

// gzip bytes of `text` (one member).
std::string Gzip(const std::string& text) {
  z_stream strm{};
  EXPECT_EQ(deflateInit2(&strm, 6, Z_DEFLATED, 15 + 16, 8, Z_DEFAULT_STRATEGY), Z_OK);
  std::string out(deflateBound(&strm, uLong(text.size())) + 32, '\0');
  strm.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(text.data()));
  strm.avail_in = uInt(text.size());
  strm.next_out = reinterpret_cast<Bytef*>(out.data());
  strm.avail_out = uInt(out.size());
  EXPECT_EQ(deflate(&strm, Z_FINISH), Z_STREAM_END);
  out.resize(strm.total_out);
  deflateEnd(&strm);
  return out;
}

struct Lines {
  std::vector<std::string> lines;
  absl::Status status;
};

Lines ReadLines(LineReader& reader) {
  Lines out;
  std::string_view line;
  while (reader.Next(&line)) out.lines.emplace_back(line);
  out.status = reader.status();
  return out;
}

Lines FromFile(const std::string& name, const std::string& bytes) {
  auto reader = LineReader::Open(testfiles::WriteTemp(name, bytes));
  EXPECT_TRUE(reader.ok()) << reader.status();
  return ReadLines(**reader);
}

Lines FromMemory(const std::string& bytes) {
  std::unique_ptr<LineReader> reader = LineReader::FromBytes("memory.txt", bytes);
  return ReadLines(*reader);
}

TEST(LineReaderTest, NulByteIsAnOrdinaryByteInFilesAndInMemory) {
  // Before: gzgets + strlen dropped the rest of the line after a NUL and merged the next line
  // into it, so the line numbers of the CARMEN reader and the line tools disagreed.
  const std::string bytes = std::string("a\0b\n", 4) + "c\r\n\nd";
  for (const Lines& got : {FromFile("nul.txt", bytes), FromMemory(bytes)}) {
    EXPECT_TRUE(got.status.ok()) << got.status;
    EXPECT_THAT(got.lines, ElementsAre(std::string("a\0b", 3), "c", "", "d"));
  }
}

TEST(LineReaderTest, GzipMembersAndTrailingBytesReadAsZlibReadsAFile) {
  const std::string bytes = Gzip("one\ntwo") + Gzip("\nthree\n") + "not gzip";
  for (const Lines& got : {FromFile("members.txt.gz", bytes), FromMemory(bytes)}) {
    EXPECT_TRUE(got.status.ok()) << got.status;
    EXPECT_THAT(got.lines, ElementsAre("one", "two", "three"));
  }
}

TEST(LineReaderTest, TruncatedGzipIsDataLossNamingTheLine) {
  const std::string whole = Gzip("first\nsecond line that is cut\n");
  const std::string bytes = whole.substr(0, whole.size() - 6);  // the trailer cut
  for (const Lines& got : {FromFile("cut.txt.gz", bytes), FromMemory(bytes)}) {
    EXPECT_EQ(got.status.code(), absl::StatusCode::kDataLoss) << got.status;
    EXPECT_THAT(std::string(got.status.message()), HasSubstr("unexpected end of file"));
  }
  const Lines memory = FromMemory(bytes);
  EXPECT_THAT(std::string(memory.status.message()), HasSubstr("memory.txt:"));
  const std::string corrupt = whole.substr(0, 12) + std::string(8, '\xff') + whole.substr(20);
  const Lines bad = FromMemory(corrupt);
  EXPECT_EQ(bad.status.code(), absl::StatusCode::kDataLoss) << bad.status;
}

TEST(LineReaderTest, LongLinesAcrossChunks) {
  const std::string longest(300000, 'x');
  const std::string bytes = longest + "\nshort\n" + longest;
  for (const Lines& got : {FromFile("long.txt", bytes), FromMemory(Gzip(bytes))}) {
    ASSERT_EQ(got.lines.size(), 3u);
    EXPECT_EQ(got.lines[0], longest);
    EXPECT_EQ(got.lines[1], "short");
    EXPECT_EQ(got.lines[2], longest);
  }
}

TEST(LineReaderTest, DecodeTextBytesGivesTheDecodedFile) {
  auto text = DecodeTextBytes("x.gz", Gzip("a\nb\n"));
  ASSERT_TRUE(text.ok()) << text.status();
  EXPECT_EQ(*text, "a\nb\n");
  auto file = ReadTextFile(testfiles::WriteTemp("decode.txt.gz", Gzip("a\nb\n")));
  ASSERT_TRUE(file.ok()) << file.status();
  EXPECT_EQ(*file, "a\nb\n");
}

TEST(LineReaderTest, CarmenReaderAndLineToolsAgreeOnLinesAfterANulByte) {
  // The reader and ForEachCarmenLine number the same lines (fuzz/fuzz_carmen.cc checks this).
  const std::string log = std::string("ODOM 1 2 3 0 0 0 1 h 1\0x\n", 25) + "\nODOM 4 5 6 0 0 0 2 h 2\n";
  CarmenReaderOptions strict;
  strict.strict = true;
  absl::StatusOr<CarmenLog> read = ReadCarmenLogBytes("nul.clf", log, strict);
  ASSERT_FALSE(read.ok());  // "1\0x" is not a number: line 1 is malformed, not merged
  EXPECT_THAT(std::string(read.status().message()), HasSubstr("nul.clf:1:"));
  const std::string good = "ODOM 1 2 3 0 0 0 1 h 1\n" + std::string("# \0\n", 4) + "ODOM 4 5 6 0 0 0 2 h 2\n";
  read = ReadCarmenLogBytes("nul.clf", good, strict);
  ASSERT_TRUE(read.ok()) << read.status();
  std::vector<int64_t> odometry_lines;
  ASSERT_TRUE(ForEachCarmenLineOfBytes("nul.clf", good, [&](const CarmenLine& line) {
                if (line.stream() == CarmenStream::kOdometry) odometry_lines.push_back(line.number());
                return absl::OkStatus();
              }).ok());
  EXPECT_EQ(read->odometry_lines, odometry_lines);
  EXPECT_THAT(odometry_lines, ElementsAre(1, 3));
}

}  // namespace
}  // namespace adit::core
