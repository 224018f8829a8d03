#include "server/proto_json.h"

#include <charconv>
#include <cmath>
#include <cstdint>
#include <string_view>

#include <google/protobuf/descriptor.h>
#include <google/protobuf/message.h>

#include "absl/strings/escaping.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace adit::server {
namespace {

using google::protobuf::FieldDescriptor;
using google::protobuf::Message;
using google::protobuf::Reflection;

void AppendString(std::string_view s, std::string* out) {
  out->push_back('"');
  for (const char c : s) {
    switch (c) {
      case '"': out->append("\\\""); break;
      case '\\': out->append("\\\\"); break;
      case '\n': out->append("\\n"); break;
      case '\r': out->append("\\r"); break;
      case '\t': out->append("\\t"); break;
      case '\b': out->append("\\b"); break;
      case '\f': out->append("\\f"); break;
      default:
        if (static_cast<unsigned char>(c) < 0x20) {
          absl::StrAppendFormat(out, "\\u%04x", static_cast<unsigned char>(c));
        } else {
          out->push_back(c);
        }
    }
  }
  out->push_back('"');
}

template <typename Float>
void AppendFloat(Float v, std::string* out) {
  if (std::isnan(v)) {
    out->append("\"NaN\"");
  } else if (std::isinf(v)) {
    out->append(v > 0 ? "\"Infinity\"" : "\"-Infinity\"");
  } else {
    char buffer[32];
    const std::to_chars_result r = std::to_chars(buffer, buffer + sizeof(buffer), v);
    out->append(buffer, r.ptr);
  }
}

// One value of `field` (element `index` when repeated, else -1).
void AppendValue(const Message& m, const Reflection& r, const FieldDescriptor& field, int index,
                 std::string* out) {
  const bool rep = index >= 0;
  switch (field.cpp_type()) {
    case FieldDescriptor::CPPTYPE_INT32:
      absl::StrAppend(out, rep ? r.GetRepeatedInt32(m, &field, index) : r.GetInt32(m, &field));
      break;
    case FieldDescriptor::CPPTYPE_UINT32:
      absl::StrAppend(out, rep ? r.GetRepeatedUInt32(m, &field, index) : r.GetUInt32(m, &field));
      break;
    case FieldDescriptor::CPPTYPE_INT64:
      absl::StrAppend(out, "\"", rep ? r.GetRepeatedInt64(m, &field, index) : r.GetInt64(m, &field),
                      "\"");
      break;
    case FieldDescriptor::CPPTYPE_UINT64:
      absl::StrAppend(out, "\"",
                      rep ? r.GetRepeatedUInt64(m, &field, index) : r.GetUInt64(m, &field), "\"");
      break;
    case FieldDescriptor::CPPTYPE_DOUBLE:
      AppendFloat(rep ? r.GetRepeatedDouble(m, &field, index) : r.GetDouble(m, &field), out);
      break;
    case FieldDescriptor::CPPTYPE_FLOAT:
      AppendFloat(rep ? r.GetRepeatedFloat(m, &field, index) : r.GetFloat(m, &field), out);
      break;
    case FieldDescriptor::CPPTYPE_BOOL:
      out->append((rep ? r.GetRepeatedBool(m, &field, index) : r.GetBool(m, &field)) ? "true"
                                                                                     : "false");
      break;
    case FieldDescriptor::CPPTYPE_ENUM: {
      const int number = rep ? r.GetRepeatedEnumValue(m, &field, index) : r.GetEnumValue(m, &field);
      const google::protobuf::EnumValueDescriptor* value =
          field.enum_type()->FindValueByNumber(number);
      if (value != nullptr) {
        AppendString(value->name(), out);
      } else {
        absl::StrAppend(out, number);
      }
      break;
    }
    case FieldDescriptor::CPPTYPE_STRING: {
      std::string scratch;
      const std::string& s = rep ? r.GetRepeatedStringReference(m, &field, index, &scratch)
                                 : r.GetStringReference(m, &field, &scratch);
      if (field.type() == FieldDescriptor::TYPE_BYTES) {
        out->push_back('"');
        out->append(absl::Base64Escape(s));
        out->push_back('"');
      } else {
        AppendString(s, out);
      }
      break;
    }
    case FieldDescriptor::CPPTYPE_MESSAGE:
      AppendProtoJson(rep ? r.GetRepeatedMessage(m, &field, index) : r.GetMessage(m, &field), out);
      break;
  }
}

}  // namespace

void AppendProtoJson(const Message& message, std::string* out) {
  const google::protobuf::Descriptor& descriptor = *message.GetDescriptor();
  const Reflection& reflection = *message.GetReflection();
  out->push_back('{');
  bool first = true;
  for (int i = 0; i < descriptor.field_count(); ++i) {  // declaration order (JSON has none)
    const FieldDescriptor* field = descriptor.field(i);
    const bool presence = !field->is_repeated() && field->has_presence();
    if (presence && !reflection.HasField(message, field)) continue;  // messages, optionals
    if (!first) out->push_back(',');
    first = false;
    AppendString(field->name(), out);
    out->push_back(':');
    if (field->is_map()) {
      // Not used by the messages served; printed as protobuf does (keys as strings).
      out->push_back('{');
      const int n = reflection.FieldSize(message, field);
      for (int i = 0; i < n; ++i) {
        const Message& entry = reflection.GetRepeatedMessage(message, field, i);
        const FieldDescriptor* key = entry.GetDescriptor()->map_key();
        const FieldDescriptor* value = entry.GetDescriptor()->map_value();
        if (i > 0) out->push_back(',');
        std::string key_text;
        AppendValue(entry, *entry.GetReflection(), *key, -1, &key_text);
        if (key_text.empty() || key_text.front() != '"') key_text = absl::StrCat("\"", key_text, "\"");
        out->append(key_text);
        out->push_back(':');
        AppendValue(entry, *entry.GetReflection(), *value, -1, out);
      }
      out->push_back('}');
    } else if (field->is_repeated()) {
      out->push_back('[');
      const int n = reflection.FieldSize(message, field);
      for (int i = 0; i < n; ++i) {
        if (i > 0) out->push_back(',');
        AppendValue(message, reflection, *field, i, out);
      }
      out->push_back(']');
    } else {
      AppendValue(message, reflection, *field, -1, out);
    }
  }
  out->push_back('}');
}

}  // namespace adit::server
