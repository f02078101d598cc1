#include "raf/json_file.hpp"

#include <fstream>
#include <sstream>

namespace raf {

Result<Json> load_json_file(const std::filesystem::path& path) {
  std::ifstream in(path);
  if (!in) return make_error(path.string() + ": cannot open file");
  std::stringstream buffer;
  buffer << in.rdbuf();
  try {
    return Json::parse(buffer.str());
  } catch (const Json::parse_error& e) {
    return make_error(path.string() + ": not valid JSON: " + e.what());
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
  if (!v.json().is_number_integer()) v.fail("expected an integer");
  return v.json().get<int>();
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
