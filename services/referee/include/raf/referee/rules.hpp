// The scoring rules as data (config/rules.json): durations, dwell, the part
// types and which machine turns each into the next one.
#pragma once

#include <filesystem>
#include <map>
#include <optional>
#include <string>

#include "raf/result.hpp"

namespace raf::referee {

struct PartType {
  std::string color;                   // "Red", "Green", "Blue"
  std::optional<std::string> machine;  // machine type that processes it ("A", "B"); none: final
  std::optional<std::string> becomes;  // type after processing
  int max_points = 1;
};

struct Rules {
  double trial_duration_s = 600;
  std::map<int, double> run_start_spacing_s{{1, 0}, {2, 60}, {3, 60}};
  double machine_processing_delay_s = 30;
  // A part counts as placed after its centre stayed inside a zone, within
  // placement_still_mm of where it stopped, for this long: a part carried
  // through a zone never scores.
  double placement_dwell_s = 1.0;
  double placement_still_mm = 20.0;
  std::map<std::string, PartType> types{
      {"R", {"Red", "A", "G", 3}}, {"G", {"Green", "B", "B", 2}}, {"B", {"Blue", {}, {}, 1}}};

  const PartType* type(const std::string& letter) const;
  double spacing_s(int round) const;
};

// Defaults above, the file on top of them; errors name the file and key.
Result<Rules> load_rules(const std::filesystem::path& file);

}  // namespace raf::referee
