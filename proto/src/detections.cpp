// The detections messages' own code: reading raf.detections/1.
#include "raf/proto/detections.hpp"

#include <utility>

namespace raf::proto {

Json Detections::upgrade(Json doc, int major) {
  // raf.detections/1 -> /2: the part's lengths gain their unit, and its
  // label is named for what it is (the smoothing regime).
  if (major == 1) {
    static const std::pair<const char*, const char*> kRenamed[] = {
        {"x", "x_mm"},         {"y", "y_mm"},         {"z", "z_mm"},
        {"raw_x", "raw_x_mm"}, {"raw_y", "raw_y_mm"}, {"state", "smoothing"}};
    auto parts = doc.find("parts");
    if (parts != doc.end() && parts->is_array()) {
      for (auto& part : *parts) {
        for (const auto& [from, to] : kRenamed) {
          auto it = part.find(from);
          if (it == part.end()) continue;
          Json value = std::move(*it);
          part.erase(it);
          part[to] = std::move(value);
        }
      }
    }
  }
  doc["schema"] = Detections::kSchema.str();
  return doc;
}

}  // namespace raf::proto
