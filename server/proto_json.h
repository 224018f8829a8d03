// Protobuf messages as JSON, written directly: the same JSON as protobuf's MessageToJsonString
// with preserve_proto_field_names and always_print_primitive_fields (every scalar and repeated
// field printed, messages only when set; 64-bit integers as strings, bytes as base64, enums by
// name, NaN and infinities as strings), numbers in their shortest round-trip form. Debian's
// protobuf 3.21 prints JSON by serialising the message to binary and re-reading it through a type
// resolver: for /api/watch's update of 100 000 poses that took 5.3 s and ~210 MB for a 9.7 MB
// body; this writer appends to one string (about the body's size) in ~0.1 s.
// Thread-safety: reentrant.
#pragma once

#include <string>

namespace google::protobuf {
class Message;
}  // namespace google::protobuf

namespace adit::server {

// Appends the JSON of `message` to `out`.
void AppendProtoJson(const google::protobuf::Message& message, std::string* out);

}  // namespace adit::server
