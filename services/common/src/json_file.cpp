#include "raf/json_file.hpp"

#include <limits>

#include "raf/text_file.hpp"

namespace raf {

std::optional<std::int64_t> json_integer_in(const Json& value, std::int64_t lo, std::int64_t hi) {
  if (!value.is_number_integer()) return std::nullopt;
  if (value.is_number_unsigned()) {
    const auto u = value.get<std::uint64_t>();
    if (hi < 0 || u > static_cast<std::uint64_t>(hi)) return std::nullopt;
    const auto v = static_cast<std::int64_t>(u);
    return v < lo ? std::nullopt : std::optional<std::int64_t>(v);
  }
  const auto v = value.get<std::int64_t>();
  if (v < lo || v > hi) return std::nullopt;
  return v;
}

Result<Json> load_json_file(const std::filesystem::path& path) {
  auto text = read_text_file(path);
  if (!text) return text.error();
  try {
    return Json::parse(*text);
  } catch (const Json::parse_error& e) {
    return make_error(path.string() + ": not valid JSON: " + e.what(), ErrorCode::Invalid);
  }
}

std::string JsonReader::child_path(const std::string& key) const {
  return path_.empty() ? key : path_ + "." + key;
}

JsonReader JsonReader::at(const std::string& key) const {
  if (!j_.is_object()) fail("expected an object");
  auto it = j_.find(key);
  if (it == j_.end()) throw KeyError{child_path(key), "missing"};
  return JsonReader(*it, child_path(key));
}

JsonReader JsonReader::at(std::size_t index) const {
  if (!j_.is_array()) fail("expected an array");
  if (index >= j_.size()) fail("index " + std::to_string(index) + " out of range");
  return JsonReader(j_[index], path_ + "[" + std::to_string(index) + "]");
}

std::size_t JsonReader::size() const {
  if (!j_.is_array() && !j_.is_object()) fail("expected an array or object");
  return j_.size();
}

void JsonReader::only_keys(std::initializer_list<const char*> known) const {
  if (!j_.is_object()) fail("expected an object");
  for (const auto& [key, value] : j_.items()) {
    (void)value;
    bool listed = false;
    for (const char* k : known) listed = listed || key == k;
    if (!listed) throw KeyError{child_path(key), "unknown key"};
  }
}

double JsonReader::as_number() const {
  if (!j_.is_number()) fail("expected a number, got " + std::string(j_.type_name()));
  return j_.get<double>();
}

std::string JsonReader::as_string() const {
  if (!j_.is_string()) fail("expected a string, got " + std::string(j_.type_name()));
  return j_.get<std::string>();
}

double JsonReader::number(const std::string& key) const {
  return at(key).as_number();
}

double JsonReader::number_or(const std::string& key, double fallback) const {
  return has(key) ? number(key) : fallback;
}

int JsonReader::integer(const std::string& key) const {
  JsonReader v = at(key);
  if (!v.json().is_number_integer())
    v.fail("expected an integer, got " + std::string(v.json().type_name()));
  auto value =
      json_integer_in(v.json(), std::numeric_limits<int>::min(), std::numeric_limits<int>::max());
  if (!value) v.fail("integer " + v.json().dump() + " out of range");
  return static_cast<int>(*value);
}

int JsonReader::integer_or(const std::string& key, int fallback) const {
  return has(key) ? integer(key) : fallback;
}

std::string JsonReader::string(const std::string& key) const {
  return at(key).as_string();
}

std::string JsonReader::string_or(const std::string& key, const std::string& fallback) const {
  return has(key) ? string(key) : fallback;
}

bool JsonReader::boolean_or(const std::string& key, bool fallback) const {
  if (!has(key)) return fallback;
  JsonReader v = at(key);
  if (!v.json().is_boolean()) v.fail("expected true or false");
  return v.json().get<bool>();
}

}  // namespace raf
