// The one codec of the wire contract: every message is validated against its
// JSON Schema in proto/schemas (embedded at build time) before it is decoded,
// so the schemas are what is enforced.
#pragma once

#include <concepts>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>

#include "raf/result.hpp"

// std::optional <-> JSON null (absent keys decode as nullopt too).
namespace nlohmann {
template <class T>
struct adl_serializer<std::optional<T>> {
  static void to_json(json& j, const std::optional<T>& v) {
    if (v) {
      j = *v;
    } else {
      j = nullptr;
    }
  }
  static void from_json(const json& j, std::optional<T>& v) {
    if (j.is_null()) {
      v.reset();
    } else {
      v = j.get<T>();
    }
  }
};
}  // namespace nlohmann

namespace raf::proto {

using Json = nlohmann::json;

// Default ceiling for one message; sockets set the same as ZMQ_MAXMSGSIZE.
inline constexpr std::size_t kDefaultMaxBytes = 8 * 1024 * 1024;

// A message that does not decode is an Error whose message is
// "field: reason" (field is a dotted path, or "(message)" when the whole
// message is at fault) and whose code is TooLarge (over the size limit) or
// Invalid (not JSON, another schema, a field the schema refuses).

// "raf.detections/1" -> name "raf.detections", major 1.
struct SchemaId {
  std::string name;
  int major = 0;
  std::string str() const { return name + "/" + std::to_string(major); }
};

// Names of every schema in proto/schemas.
std::vector<std::string> schema_names();
// The schema document, e.g. for "raf.detections/1".
const Json* schema_document(const std::string& schema_id);

// Validates a parsed document against the named schema.
raf::Status validate(const Json& doc, const SchemaId& expected);

// Parses bytes without looking at the schema: size, nesting depth, JSON.
raf::Result<Json> parse_bounded(std::string_view bytes, std::size_t max_bytes = kDefaultMaxBytes);

// Parses bytes and validates them: size, JSON, schema name and major version,
// then the schema itself.
raf::Result<Json> parse_and_validate(std::string_view bytes, const SchemaId& expected,
                                     std::size_t max_bytes = kDefaultMaxBytes);

// Reads just the "schema" field, for routing a message before decoding it.
std::optional<SchemaId> peek_schema(const Json& doc);

// Every integer of `original` that the typed value kept (`reencoded` is the
// value encoded again): nlohmann's get<int>() truncates 4294967297 to 1, so
// a number the struct's field cannot hold must be an error, not a wrap.
// Ok when every integer survived.
raf::Status integers_kept(const Json& original, const Json& reencoded);

// A message type that still reads an older major version declares
//   static constexpr int kOldestReadableMajor = N;
//   static Json upgrade(Json doc, int major);  // a valid older doc -> current
template <class T>
concept ReadsOlderMajors = requires(Json doc) {
  { T::kOldestReadableMajor } -> std::convertible_to<int>;
  { T::upgrade(doc, 1) } -> std::same_as<Json>;
};

// Validates a parsed document of T's schema. An older major that T still
// reads is validated against its own schema, then upgraded and validated
// again as the current one, so both halves of the check are the schemas'.
template <class T>
raf::Result<Json> current_document(Json doc) {
  if constexpr (ReadsOlderMajors<T>) {
    const auto got = peek_schema(doc);
    if (got && got->name == T::kSchema.name && got->major >= T::kOldestReadableMajor &&
        got->major < T::kSchema.major) {
      if (auto ok = validate(doc, *got); !ok) return ok.error();
      Json upgraded = T::upgrade(std::move(doc), got->major);
      if (auto ok = validate(upgraded, T::kSchema); !ok) return ok.error();
      return upgraded;
    }
  }
  if (auto ok = validate(doc, T::kSchema); !ok) return ok.error();
  return doc;
}

// Typed decode of a document already parsed (e.g. a message inside a
// recording's line), checked exactly as decode() checks bytes.
template <class T>
raf::Result<T> decode_document(Json doc) {
  auto current = current_document<T>(std::move(doc));
  if (!current) return current.error();
  try {
    T value = current->template get<T>();
    if (auto kept = integers_kept(*current, Json(value)); !kept) return kept.error();
    return value;
  } catch (const Json::exception& e) {
    return raf::make_error(std::string("(message): ") + e.what(), raf::ErrorCode::Invalid);
  }
}

// Typed decode: T must have `static inline const SchemaId kSchema` and
// nlohmann from_json/to_json.
template <class T>
raf::Result<T> decode(std::string_view bytes, std::size_t max_bytes = kDefaultMaxBytes) {
  auto doc = parse_bounded(bytes, max_bytes);
  if (!doc) return doc.error();
  return decode_document<T>(std::move(*doc));
}

template <class T>
Json to_json_doc(const T& msg) {
  Json j = msg;
  j["schema"] = T::kSchema.str();
  return j;
}

template <class T>
std::string encode(const T& msg) {
  return to_json_doc(msg).dump();
}

}  // namespace raf::proto
