#include "raf/proto/codec.hpp"

#include <map>
#include <memory>
#include <mutex>
#include <valijson/adapters/nlohmann_json_adapter.hpp>
#include <valijson/schema.hpp>
#include <valijson/schema_parser.hpp>
#include <valijson/validation_results.hpp>
#include <valijson/validator.hpp>

namespace raf::proto {

namespace detail {
const std::vector<std::pair<const char*, const char*>>& embedded_schemas();
}

namespace {

struct CompiledSchema {
  Json document;
  std::unique_ptr<valijson::Schema> schema;
};

// Schema id ("raf.detections/1") -> compiled schema; built once, read-only after.
const std::map<std::string, CompiledSchema>& registry() {
  static const std::map<std::string, CompiledSchema> schemas = [] {
    std::map<std::string, CompiledSchema> out;
    for (const auto& [file, text] : detail::embedded_schemas()) {
      CompiledSchema c;
      c.document = Json::parse(text);
      c.schema = std::make_unique<valijson::Schema>();
      valijson::SchemaParser parser(valijson::SchemaParser::kDraft7);
      valijson::adapters::NlohmannJsonAdapter adapter(c.document);
      parser.populateSchema(adapter, *c.schema);
      std::string id = c.document.at("$id").get<std::string>();
      out.emplace(id, std::move(c));
    }
    return out;
  }();
  return schemas;
}

// valijson's context is like ["<root>", "[parts]", "[0]", "[x]"]; make "parts[0].x".
std::string field_path(const std::vector<std::string>& context) {
  std::string path;
  for (const auto& part : context) {
    if (part == "<root>" || part.size() < 2) continue;
    std::string inner = part.substr(1, part.size() - 2);
    bool index = !inner.empty() && std::all_of(inner.begin(), inner.end(), ::isdigit);
    if (index) {
      path += "[" + inner + "]";
    } else {
      path += (path.empty() ? "" : ".") + inner;
    }
  }
  return path.empty() ? "(message)" : path;
}

// nlohmann's parser recurses; a hostile "[[[[..." could exhaust the stack, so
// the nesting depth is bounded before parsing (outside strings).
constexpr int kMaxDepth = 64;
bool nesting_within_limit(std::string_view bytes) {
  int depth = 0;
  bool in_string = false, escaped = false;
  for (char c : bytes) {
    if (in_string) {
      if (escaped) {
        escaped = false;
      } else if (c == '\\') {
        escaped = true;
      } else if (c == '"') {
        in_string = false;
      }
    } else if (c == '"') {
      in_string = true;
    } else if (c == '[' || c == '{') {
      if (++depth > kMaxDepth) return false;
    } else if (c == ']' || c == '}') {
      --depth;
    }
  }
  return true;
}

raf::Error fail(raf::ErrorCode code, const std::string& field, const std::string& reason) {
  return raf::make_error(field + ": " + reason, code);
}

bool is_negative(const Json& j) {
  return j.is_number_integer() && !j.is_number_unsigned() && j.get<std::int64_t>() < 0;
}

bool same_integer(const Json& a, const Json& b) {
  if (is_negative(a) != is_negative(b)) return false;
  if (is_negative(a)) return a.get<std::int64_t>() == b.get<std::int64_t>();
  return a.get<std::uint64_t>() == b.get<std::uint64_t>();
}

raf::Status compare_integers(const Json& original, const Json& kept, const std::string& path) {
  if (original.is_number_integer()) {
    // A field of floating type holds any integer the schema allows; only an
    // integer field can wrap.
    if (kept.is_number_integer() && !same_integer(original, kept))
      return fail(raf::ErrorCode::Invalid, path.empty() ? "(message)" : path,
                  "integer " + original.dump() + " out of range");
    return raf::Ok{};
  }
  if (original.is_object() && kept.is_object()) {
    for (const auto& [key, value] : original.items()) {
      auto it = kept.find(key);
      if (it == kept.end()) continue;
      if (auto ok = compare_integers(value, *it, path.empty() ? key : path + "." + key); !ok)
        return ok;
    }
  } else if (original.is_array() && kept.is_array()) {
    for (std::size_t i = 0; i < original.size() && i < kept.size(); ++i)
      if (auto ok = compare_integers(original[i], kept[i], path + "[" + std::to_string(i) + "]");
          !ok)
        return ok;
  }
  return raf::Ok{};
}

}  // namespace

raf::Status integers_kept(const Json& original, const Json& reencoded) {
  return compare_integers(original, reencoded, "");
}

std::vector<std::string> schema_names() {
  std::vector<std::string> names;
  for (const auto& [id, _] : registry()) names.push_back(id);
  return names;
}

const Json* schema_document(const std::string& schema_id) {
  auto it = registry().find(schema_id);
  return it == registry().end() ? nullptr : &it->second.document;
}

std::optional<SchemaId> peek_schema(const Json& doc) {
  if (!doc.is_object()) return std::nullopt;
  auto it = doc.find("schema");
  if (it == doc.end() || !it->is_string()) return std::nullopt;
  const std::string s = it->get<std::string>();
  auto slash = s.rfind('/');
  if (slash == std::string::npos || slash + 1 >= s.size()) return std::nullopt;
  std::string digits = s.substr(slash + 1);
  if (!std::all_of(digits.begin(), digits.end(), ::isdigit) || digits.size() > 6)
    return std::nullopt;
  return SchemaId{s.substr(0, slash), std::stoi(digits)};
}

raf::Status validate(const Json& doc, const SchemaId& expected) {
  if (!doc.is_object()) return fail(raf::ErrorCode::Invalid, "(message)", "expected a JSON object");
  auto got = peek_schema(doc);
  if (!got) {
    return fail(raf::ErrorCode::Invalid, "schema",
                doc.contains("schema") ? "not of the form name/major" : "missing");
  }
  if (got->name != expected.name) {
    return fail(raf::ErrorCode::Invalid, "schema",
                "expected " + expected.str() + ", got " + got->str());
  }
  if (got->major != expected.major) {
    return fail(raf::ErrorCode::Invalid, "schema",
                "unsupported major version " + std::to_string(got->major) + " (this build speaks " +
                    expected.str() + ")");
  }
  auto it = registry().find(expected.str());
  if (it == registry().end())
    return fail(raf::ErrorCode::Invalid, "schema", "no schema compiled for " + expected.str());
  valijson::Validator validator(valijson::Validator::kStrongTypes);
  valijson::ValidationResults results;
  valijson::adapters::NlohmannJsonAdapter target(doc);
  if (validator.validate(*it->second.schema, target, &results)) return raf::Ok{};
  // The deepest error is the most specific one (valijson reports parents too).
  valijson::ValidationResults::Error best;
  std::size_t depth = 0;
  valijson::ValidationResults::Error e;
  while (results.popError(e)) {
    if (e.context.size() >= depth) {
      depth = e.context.size();
      best = e;
    }
  }
  return fail(raf::ErrorCode::Invalid, field_path(best.context), best.description);
}

raf::Result<Json> parse_bounded(std::string_view bytes, std::size_t max_bytes) {
  if (bytes.size() > max_bytes) {
    return fail(raf::ErrorCode::TooLarge, "(message)",
                std::to_string(bytes.size()) + " bytes, more than the limit of " +
                    std::to_string(max_bytes));
  }
  if (!nesting_within_limit(bytes)) {
    return fail(raf::ErrorCode::Invalid, "(message)",
                "nested deeper than " + std::to_string(kMaxDepth) + " levels");
  }
  Json doc = Json::parse(bytes, nullptr, /*allow_exceptions=*/false);
  if (doc.is_discarded()) return fail(raf::ErrorCode::Invalid, "(message)", "not valid JSON");
  return doc;
}

raf::Result<Json> parse_and_validate(std::string_view bytes, const SchemaId& expected,
                                     std::size_t max_bytes) {
  auto doc = parse_bounded(bytes, max_bytes);
  if (!doc) return doc.error();
  if (auto ok = validate(*doc, expected); !ok) return ok.error();
  return doc;
}

}  // namespace raf::proto
