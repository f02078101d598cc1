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
#include <optional>
#include <string>

#include "raf/camera/smoothing.hpp"
#include "raf/json_file.hpp"
#include "raf/proto/detections.hpp"
#include "raf/runtime.hpp"

namespace {

using nlohmann::json;
using raf::camera::PartSmoother;
using raf::camera::SmoothingSettings;
using raf::proto::Detections;

// A raf-tap line wraps the message: {"topic", "msg"}; raf-camera --jsonl
// writes the message itself. Either is decoded by the wire's own codec, so
// raf.detections/1 recordings are read as well as /2. Anything else (another
// topic, a broken or invalid line) is not a frame.
std::optional<Detections> detections_of(const json& line) {
  const json* msg = &line;
  if (line.contains("msg") && line.contains("topic")) {
    if (line["topic"] != "detections") return std::nullopt;
    msg = &line["msg"];
  }
  auto decoded = raf::proto::decode_document<Detections>(*msg);
  if (!decoded) return std::nullopt;
  return std::move(*decoded);
}

json replay(const Detections& msg, std::map<std::string, PartSmoother>& smoothers) {
  json out = {{"frame", msg.frame},
              {"t_capture_ns", msg.t_capture_ns},
              {"pose_valid", msg.pose_valid},
              {"parts", json::array()}};
  if (msg.camera_pose) {
    out["reprojection_error_px"] = msg.camera_pose->reprojection_error_px;
    out["position_mm"] = msg.camera_pose->position_mm;
  }
  for (const auto& p : msg.parts) {
    if (!p.raw_x_mm || !p.raw_y_mm) continue;  // no raw measurement: nothing to replay
    const double x = *p.raw_x_mm, y = *p.raw_y_mm;
    json row = {{"id", p.id},           {"raw_x", x},           {"raw_y", y},
                {"recorded_x", p.x_mm}, {"recorded_y", p.y_mm}, {"recorded_state", p.smoothing}};
    for (auto& [method, smoother] : smoothers) {
      const auto s = smoother.update(p.id, x, y, p.yaw_deg, msg.t_capture_ns);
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
    const auto msg = j.is_discarded() ? std::nullopt : detections_of(j);
    if (!msg) {
      ++skipped;
      continue;
    }
    out << replay(*msg, smoothers).dump() << "\n";
    ++frames;
  }
  std::cerr << in_path << ": " << frames << " frames replayed, " << skipped
            << " other lines skipped\n";
  return frames > 0 ? 0 : 1;
}
