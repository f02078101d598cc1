// raf-report-smooth: replays the raw part positions of a detections
// recording (raf-tap lines or raf-camera --jsonl lines) through the camera's
// PartSmoother with each method, so that one recording gives the raw, IIR
// and Kalman series of the accuracy report. One JSON line per frame out:
// {"frame", "t_capture_ns", "pose_valid", "parts": [{"id", "raw_x", "raw_y",
// "iir_x", "iir_y", "iir_state", "kalman_x", "kalman_y", "kalman_state",
// "recorded_x", "recorded_y", "recorded_state"}]}.
#include <CLI/CLI.hpp>
#include <fstream>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>
#include <string>

#include "raf/camera/smoothing.hpp"
#include "raf/json_file.hpp"
#include "raf/runtime.hpp"

namespace {

using nlohmann::json;
using raf::camera::PartSmoother;
using raf::camera::SmoothingSettings;

// A raf-tap line wraps the message: {"topic", "msg"}; raf-camera --jsonl
// writes the message itself. Anything else (another topic, a broken line)
// is not a detections message.
const json* detections_of(const json& line) {
  if (line.contains("msg") && line.contains("topic"))
    return line["topic"] == "detections" && line["msg"].is_object() ? &line["msg"] : nullptr;
  return line.value("schema", "") == "raf.detections/1" ? &line : nullptr;
}

bool is_number(const json& part, const char* key) {
  return part.contains(key) && part[key].is_number();
}

json replay(const json& msg, std::map<std::string, PartSmoother>& smoothers) {
  const auto t_ns = msg.value("t_capture_ns", std::int64_t{0});
  json out = {{"frame", msg.value("frame", -1)},
              {"t_capture_ns", t_ns},
              {"pose_valid", msg.value("pose_valid", false)},
              {"parts", json::array()}};
  if (msg.contains("camera_pose") && msg["camera_pose"].is_object()) {
    const auto& pose = msg["camera_pose"];
    out["reprojection_error_px"] = pose.value("reprojection_error_px", json());
    out["position_mm"] = pose.value("position_mm", json());
  }
  if (!msg.contains("parts") || !msg["parts"].is_array()) return out;
  for (const auto& p : msg["parts"]) {
    if (!p.is_object() || !is_number(p, "id") || !is_number(p, "raw_x") || !is_number(p, "raw_y"))
      continue;
    const int id = p["id"].get<int>();
    const double x = p["raw_x"], y = p["raw_y"];
    const double yaw = p.value("yaw_deg", 0.0);
    json row = {{"id", id},
                {"raw_x", x},
                {"raw_y", y},
                {"recorded_x", p.value("x", x)},
                {"recorded_y", p.value("y", y)},
                {"recorded_state", p.value("state", "")}};
    for (auto& [method, smoother] : smoothers) {
      const auto s = smoother.update(id, x, y, yaw, t_ns);
      row[method + "_x"] = s.x;
      row[method + "_y"] = s.y;
      row[method + "_state"] = s.state;
    }
    out["parts"].push_back(row);
  }
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{
      "Replay a detections recording's raw part positions through the IIR and Kalman smoothers"};
  raf::CommonOptions common;
  raf::add_common_options(app, common);
  std::string in_path, out_path;
  app.add_option("detections", in_path, "detections JSON lines (raf-tap or raf-camera --jsonl)")
      ->required();
  app.add_option("--out", out_path, "output JSON lines (default: stdout)");
  CLI11_PARSE(app, argc, argv);
  if (!raf::setup_logging(common.log_level)) {
    std::cerr << "unknown log level '" << common.log_level << "'\n";
    return 2;
  }
  const auto services_path = raf::find_config_dir(common.config_dir) / "services.json";
  const auto services = raf::load_json_file(services_path);
  if (!services) {
    std::cerr << services.error().message << "\n";
    return 1;
  }
  json smoothing = json::object();
  if (services->contains("camera") && (*services)["camera"].contains("smoothing"))
    smoothing = (*services)["camera"]["smoothing"];
  std::map<std::string, PartSmoother> smoothers;
  for (const std::string method : {"iir", "kalman"}) {
    auto settings = SmoothingSettings::from_json(smoothing);
    if (!settings) {
      std::cerr << services_path.string() << ": " << settings.error().message << "\n";
      return 1;
    }
    settings->method = method;
    smoothers.emplace(method, PartSmoother(*settings));
  }
  std::ifstream in(in_path);
  if (!in) {
    std::cerr << in_path << ": cannot open\n";
    return 1;
  }
  std::ofstream file;
  if (!out_path.empty()) {
    file.open(out_path);
    if (!file) {
      std::cerr << out_path << ": cannot write\n";
      return 1;
    }
  }
  std::ostream& out = out_path.empty() ? std::cout : file;
  std::string line;
  long frames = 0, skipped = 0;
  while (std::getline(in, line)) {
    if (line.empty()) continue;
    const json j = json::parse(line, nullptr, false);
    const json* msg = j.is_discarded() ? nullptr : detections_of(j);
    if (!msg) {
      ++skipped;
      continue;
    }
    try {
      out << replay(*msg, smoothers).dump() << "\n";
      ++frames;
    } catch (const json::exception& e) {  // a field of the wrong type: not a frame we can use
      std::cerr << in_path << ": skipped a line: " << e.what() << "\n";
      ++skipped;
    }
  }
  std::cerr << in_path << ": " << frames << " frames replayed, " << skipped
            << " other lines skipped\n";
  return frames > 0 ? 0 : 1;
}
