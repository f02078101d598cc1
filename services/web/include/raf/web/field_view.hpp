// The field as the browser draws it (GET /api/field): everything in field
// millimetres, markers reduced to their corners seen from above, so that the
// page needs no geometry of its own beyond a scale.
#pragma once

#include <nlohmann/json.hpp>

#include "raf/field.hpp"

namespace raf::web {

nlohmann::json field_view(const Field& field, const PartsConfig& parts);

}  // namespace raf::web
