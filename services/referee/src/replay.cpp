#include "raf/referee/replay.hpp"

#include <limits>
#include <sstream>

#include "raf/parse.hpp"

namespace raf::referee {

Result<std::vector<proto::DrawnPart>> parse_parts_spec(const std::string& spec) {
  std::vector<proto::DrawnPart> draw;
  std::stringstream ss(spec);
  std::string item;
  while (std::getline(ss, item, ',')) {
    const auto colon = item.find(':');
    if (colon == std::string::npos) return make_error("--parts: '" + item + "': want ID:TYPE");
    proto::DrawnPart part;
    part.slot = static_cast<int>(draw.size()) + 1;
    const auto id =
        parse_int(std::string_view(item).substr(0, colon), 0, std::numeric_limits<int>::max());
    if (!id) return make_error("--parts: '" + item + "': the id is not a number");
    part.id = *id;
    part.type = item.substr(colon + 1);
    if (part.type != "R" && part.type != "G" && part.type != "B") {
      return make_error("--parts: '" + item + "': TYPE must be R, G or B");
    }
    draw.push_back(part);
  }
  if (draw.empty()) return make_error("--parts: no parts given");
  return draw;
}

DetectionsFrame to_frame(const proto::Detections& d) {
  DetectionsFrame frame;
  frame.t_ns = d.t_capture_ns > 0 ? d.t_capture_ns : d.stamp_ns;
  for (const auto& p : d.parts) {
    if (p.state == "invalid") continue;
    frame.parts.push_back({p.id, p.x, p.y});
  }
  if (d.camera_pose) frame.reprojection_error_px = d.camera_pose->reprojection_error_px;
  return frame;
}

Result<proto::Detections> parse_detections_line(const std::string& line) {
  auto doc = Json::parse(line, nullptr, false);
  if (!doc.is_object()) return make_error("not a JSON object");
  // Recordings may leave out the envelope; the payload is what is checked.
  if (!doc.contains("schema")) doc["schema"] = proto::Detections::kSchema.str();
  if (!doc.contains("seq")) doc["seq"] = 1;
  if (!doc.contains("stamp_ns")) {
    const bool stamped = doc.contains("t_capture_ns") && doc["t_capture_ns"].is_number_integer();
    doc["stamp_ns"] = stamped ? doc["t_capture_ns"] : Json(0);
  }
  auto decoded = proto::decode<proto::Detections>(doc.dump());
  if (!decoded) return make_error(decoded.error->message());
  return *decoded.value;
}

ReplayResult replay(const std::vector<std::string>& lines, int round,
                    const std::vector<proto::DrawnPart>& draw, const Context& context) {
  ReplayResult out;
  auto apply_change = [&](ChangeBody body) {
    auto applied = apply(out.state, Change{"replay", std::move(body)}, context);
    out.state = std::move(applied.state);
    for (auto& e : applied.events) out.events.push_back(std::move(e));
  };
  bool started = false;
  std::int64_t last_t = 0;
  for (std::size_t i = 0; i < lines.size(); ++i) {
    if (lines[i].find_first_not_of(" \t\r\n") == std::string::npos) continue;
    auto d = parse_detections_line(lines[i]);
    if (!d) {
      ++out.bad_lines;
      if (out.errors.size() < 10) {
        out.errors.push_back("line " + std::to_string(i + 1) + ": " + d.error().message);
      }
      continue;
    }
    auto frame = to_frame(*d);
    if (!started) {
      apply_change(TrialStarted{frame.t_ns, 1, round});
      apply_change(RunStarted{frame.t_ns, 1, round, 1, draw});
      started = true;
    }
    last_t = std::max(last_t, frame.t_ns);
    apply_change(std::move(frame));
    ++out.frames;
  }
  if (started) apply_change(RunStopped{last_t});
  return out;
}

Json replay_report(const ReplayResult& result) {
  Json j = proto::to_json_doc(to_proto(result.state));
  j["seq"] = 1;
  Json events = Json::array();
  for (const auto& e : result.events) events.push_back(Json(e));
  j["events"] = events;
  j["frames"] = result.frames;
  j["bad_lines"] = result.bad_lines;
  return j;
}

}  // namespace raf::referee
