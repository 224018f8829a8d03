// The libFuzzer targets of fuzz/ as plain functions: each fuzz_*.cc defines one, and its
// LLVMFuzzerTestOneInput calls it unless ADIT_FUZZ_REPLAY is defined. The corpus replay test
// (tests/fuzz/corpus_replay_test.cc) links them all with ADIT_FUZZ_REPLAY and runs every file of
// fuzz/corpus/<target>/ through its target.
//
// A target feeds its bytes to the product's real entry point (the same function the CLI or the
// server calls, over bytes in memory instead of a file), then checks what the product promises
// about the result: every accepted value finite and within its bounds, round trips exact,
// the different readers of one format agreeing. A broken promise prints what broke and aborts
// (libFuzzer saves the input as a crash; the replay test dies with the message). Targets
// write no file, never exit and keep no state between inputs.
// Thread-safety: the targets are reentrant.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string_view>

namespace adit::fuzz {

// CARMEN logs: core::ReadCarmenLogBytes (lenient and strict) and core::ForEachCarmenLineOfBytes
// with CarmenLine::AppendWithPose (what `adit log perturb` / `adit log split` do).
int FuzzCarmen(const uint8_t* data, size_t size);
// Pose graphs: core::ReadPoseGraphBytes in each format, and the g2o write/read round trip.
int FuzzG2o(const uint8_t* data, size_t size);
// Relations files: core::ReadRelationsBytes and core::EvaluateRelations on what it read.
int FuzzRelations(const uint8_t* data, size_t size);
// Submap uploads: an adit.v1.UploadSubmapsRequest as the server receives it (raw protobuf, or a
// request built field by field from the bytes), through proto_convert::FromProto with the
// server's limits, then the store-and-restore path (serialise, parse, FromProto with the
// restore's wide limits, CheckCoordinateBounds).
int FuzzSubmap(const uint8_t* data, size_t size);

// Prints "fuzz check failed: FILE:LINE: WHAT" to stderr and aborts.
[[noreturn]] void CheckFailed(const char* file, int line, std::string_view what);

}  // namespace adit::fuzz

#define ADIT_FUZZ_CHECK(condition, what)                                             \
  do {                                                                               \
    if (!(condition)) ::adit::fuzz::CheckFailed(__FILE__, __LINE__, (what));         \
  } while (false)
