#include "raf/referee/rules.hpp"

#include <limits>
#include <sstream>

#include "raf/json_file.hpp"
#include "raf/parse.hpp"

namespace raf::referee {

const PartType* Rules::type(const std::string& letter) const {
  auto it = types.find(letter);
  return it == types.end() ? nullptr : &it->second;
}

double Rules::spacing_s(int round) const {
  auto it = run_start_spacing_s.find(round);
  return it == run_start_spacing_s.end() ? 0 : it->second;
}

namespace {

std::optional<std::string> optional_string(const JsonReader& r, const std::string& key) {
  if (!r.has(key) || r.json().at(key).is_null()) return std::nullopt;
  return r.string(key);
}

// A number in [lo, hi] when present, else the fallback.
double bounded_or(const JsonReader& r, const std::string& key, double fallback, double lo,
                  double hi) {
  const double v = r.number_or(key, fallback);
  if (!(v >= lo && v <= hi)) {
    std::ostringstream range;
    range << "must be " << lo << ".." << hi << ", got " << v;
    r.at(key).fail(range.str());
  }
  return v;
}

Rules parse_rules(const JsonReader& r) {
  Rules rules;
  rules.trial_duration_s = bounded_or(r, "trial_duration_s", rules.trial_duration_s, 1, 86400);
  rules.machine_processing_delay_s =
      bounded_or(r, "machine_processing_delay_s", rules.machine_processing_delay_s, 0, 3600);
  rules.placement_dwell_s = bounded_or(r, "placement_dwell_s", rules.placement_dwell_s, 0, 60);
  rules.placement_still_mm =
      bounded_or(r, "placement_still_mm", rules.placement_still_mm, 0.1, 1000);
  if (r.has("run_start_spacing_s")) {
    const auto spacing = r.at("run_start_spacing_s");
    for (const auto& [key, value] : spacing.json().items()) {
      (void)value;
      const auto round = parse_int(key, 1, std::numeric_limits<int>::max());
      if (!round) spacing.at(key).fail("key must be a round number");
      rules.run_start_spacing_s[*round] = bounded_or(spacing, key, 0, 0, 3600);
    }
  }
  if (r.has("types")) {
    rules.types.clear();
    const auto types = r.at("types");
    for (const auto& [letter, value] : types.json().items()) {
      (void)value;
      const auto t = types.at(letter);
      PartType pt;
      pt.color = t.string("color");
      pt.machine = optional_string(t, "next_machine");
      pt.becomes = optional_string(t, "becomes");
      pt.max_points = t.integer_or("max_points", 1);
      if (pt.max_points < 0 || pt.max_points > 100) t.at("max_points").fail("must be 0..100");
      rules.types[letter] = pt;
    }
  }
  return rules;
}

}  // namespace

Result<Rules> load_rules(const std::filesystem::path& file) {
  return parse_json_file<Rules>(file, parse_rules);
}

}  // namespace raf::referee
