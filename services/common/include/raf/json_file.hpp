// Reading configuration JSON with errors that name the file and the offending key.
#pragma once

#include <cstdint>
#include <filesystem>
#include <initializer_list>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <utility>

#include "raf/result.hpp"

namespace raf {

using Json = nlohmann::json;

// An integer JSON value within [lo, hi], else nullopt: a float, a string or a
// number out of range (2^32 + 1 where an int is wanted) is never truncated.
std::optional<std::int64_t> json_integer_in(const Json& value, std::int64_t lo, std::int64_t hi);

// Parses a JSON file; the error names the path and the parser's reason.
Result<Json> load_json_file(const std::filesystem::path& path);

// Thrown by the typed getters below; caught at the loader's edge and turned
// into an Error "<file>: <key path>: <reason>".
struct KeyError {
  std::string key;
  std::string reason;
};

// Typed access to a member of an object, reporting the dotted key path.
class JsonReader {
 public:
  JsonReader(const Json& j, std::string path) : j_(j), path_(std::move(path)) {}

  const Json& json() const { return j_; }
  const std::string& path() const { return path_; }
  bool has(const std::string& key) const { return j_.is_object() && j_.contains(key); }

  JsonReader at(const std::string& key) const;
  JsonReader at(std::size_t index) const;
  std::size_t size() const;

  double number(const std::string& key) const;
  double number_or(const std::string& key, double fallback) const;
  int integer(const std::string& key) const;
  int integer_or(const std::string& key, int fallback) const;
  std::string string(const std::string& key) const;
  std::string string_or(const std::string& key, const std::string& fallback) const;
  bool boolean_or(const std::string& key, bool fallback) const;
  // Fails naming the first key of this object that is not in `known`: a
  // misspelt key must not be a setting that silently does nothing.
  void only_keys(std::initializer_list<const char*> known) const;
  // The value itself as a number (for array elements).
  double as_number() const;
  std::string as_string() const;

  [[noreturn]] void fail(const std::string& reason) const { throw KeyError{path_, reason}; }

 private:
  std::string child_path(const std::string& key) const;
  const Json& j_;
  std::string path_;
};

// The one place where a parse that throws KeyError (or a JSON type error)
// becomes an Error "<where>: <key path>: <reason>" (no "<where>: " when
// `where` is empty: a section whose caller names the file). Every typed
// config and every JSON document a service reads goes through it.
template <class T, class Fn>
Result<T> parse_json(const Json& document, const std::string& where, Fn&& parse) {
  const std::string prefix = where.empty() ? "" : where + ": ";
  try {
    return parse(JsonReader(document, ""));
  } catch (const KeyError& e) {
    return make_error(prefix + (e.key.empty() ? "(top level)" : e.key) + ": " + e.reason,
                      ErrorCode::Invalid);
  } catch (const Json::exception& e) {
    return make_error(prefix + e.what(), ErrorCode::Invalid);
  }
}

// parse_json over a file; the error names the file.
template <class T, class Fn>
Result<T> parse_json_file(const std::filesystem::path& file, Fn&& parse) {
  auto doc = load_json_file(file);
  if (!doc) return doc.error();
  return parse_json<T>(*doc, file.string(), std::forward<Fn>(parse));
}

}  // namespace raf
