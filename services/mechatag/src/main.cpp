// raf-mechatag: with no sub-command, the service (ROUTER on services.json's
// mechatag.router_bind); `raf-mechatag detect IMAGE...` runs the detector on
// files and prints one JSON line per image.
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <fstream>
#include <iostream>
#include <opencv2/core/persistence.hpp>
#include <opencv2/imgcodecs.hpp>

#include "raf/json_file.hpp"
#include "raf/mechatag/detector.hpp"
#include "raf/mechatag/grabber.hpp"
#include "raf/mechatag/server.hpp"
#include "raf/notify.hpp"
#include "raf/runtime.hpp"

namespace {

using raf::Json;

// {fx, fy, cx, cy, dist} or an OpenCV file with camera_matrix and
// distortion_coefficients (what raf-calibrate writes).
raf::Result<raf::Intrinsics> load_intrinsics(const std::string& file) {
  auto doc = raf::load_json_file(file);
  if (doc && doc->is_object() && doc->contains("fx")) {
    try {
      return doc->get<raf::Intrinsics>();
    } catch (const Json::exception& e) {
      return raf::make_error(file + ": " + e.what());
    }
  }
  try {
    cv::FileStorage fs(file, cv::FileStorage::READ);
    cv::Mat K, d;
    if (fs.isOpened()) fs["camera_matrix"] >> K, fs["distortion_coefficients"] >> d;
    if (K.rows != 3 || K.cols != 3)
      return raf::make_error(file + ": no fx/fy/cx/cy or camera_matrix");
    return raf::intrinsics_from(K, d, {});
  } catch (const cv::Exception& e) {
    return raf::make_error(file + ": " + e.what());
  }
}

Json hole_json(const raf::mechatag::HoleDetection& h) {
  return {{"role", h.role},
          {"center_px", {h.center_px.x, h.center_px.y}},
          {"area_px", h.area_px},
          {"circularity", h.circularity},
          {"eccentricity", h.eccentricity}};
}

int run_detect(const std::vector<std::string>& images, const std::string& intrinsics_file,
               const raf::mechatag::MechaTagConfig& config) {
  std::optional<raf::Intrinsics> intrinsics;
  if (!intrinsics_file.empty()) {
    auto k = load_intrinsics(intrinsics_file);
    if (!k) {
      std::cerr << k.error().message << "\n";
      return 2;
    }
    intrinsics = *k;
  }
  const raf::mechatag::Detector detector(config);
  int failures = 0;
  for (const auto& path : images) {
    const cv::Mat img = cv::imread(path, cv::IMREAD_GRAYSCALE);
    if (img.empty()) {
      std::cout
          << Json{{"image", path}, {"error", "cannot read the image (missing or corrupt)"}}.dump()
          << std::endl;
      ++failures;
      continue;
    }
    const auto r = detector.detect(img, intrinsics);
    Json line = {{"image", path},
                 {"found", r.found},
                 {"holes", Json::array()},
                 {"iterations", r.iterations},
                 {"elapsed_ms", r.times.total_ms},
                 {"confidence", r.confidence},
                 {"center_model", r.center_model}};
    for (const auto& h : r.holes) line["holes"].push_back(hole_json(h));
    if (r.pose)
      line["pose"] = {{"rvec", {r.pose->rvec[0], r.pose->rvec[1], r.pose->rvec[2]}},
                      {"tvec_mm", {r.pose->tvec_mm[0], r.pose->tvec_mm[1], r.pose->tvec_mm[2]}}};
    if (!r.found) line["failure"] = r.failure;
    std::cout << line.dump() << std::endl;
  }
  return failures ? 1 : 0;
}

int run_service(const std::filesystem::path& config_dir,
                const raf::mechatag::MechaTagConfig& config, const Json& mechatag_doc,
                const std::string& bind_override, const std::string& camera_override, int workers,
                bool insecure) {
  auto services = raf::load_json_file(config_dir / "services.json");
  if (!services) {
    spdlog::error("{}", services.error().message);
    return 1;
  }
  auto section = raf::mechatag::parse_service_section(*services);
  if (!section) {
    spdlog::error("{}: {}", (config_dir / "services.json").string(), section.error().message);
    return 2;
  }
  raf::mechatag::ServerOptions options = section->options;
  if (!bind_override.empty()) options.bind = bind_override;
  if (auto st = raf::mechatag::load_operator_auth(*services, insecure, options); !st) {
    spdlog::error("{}", st.error().message);
    return 2;
  }
  options.workers = workers;
  const std::string spec = camera_override.empty() ? section->camera : camera_override;
  auto camera = raf::mechatag::make_grabber(spec, mechatag_doc);
  if (!camera) {
    spdlog::error("{}", camera.error().message);
    return 1;
  }
  raf::mechatag::MechaTagServer server(options, config, std::move(*camera));
  if (auto s = server.start(); !s) {
    spdlog::error("{}", s.error().message);
    return 1;
  }
  raf::notify::ready("requests on " + options.bind + ", camera " + spec);
  while (!raf::shutdown_requested()) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  spdlog::info("raf-mechatag: stopping");
  raf::notify::stopping("stopping");
  server.stop();
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app("raf-mechatag: the MechaTag two-hole marker detector and its service");
  raf::CommonOptions common;
  raf::add_common_options(app, common);
  std::string bind, camera_spec;
  int workers = 1;
  bool insecure = false;
  app.add_option("--bind", bind, "ROUTER endpoint (default: services.json mechatag.router_bind)");
  app.add_flag("--insecure", insecure, "Anyone may configure, without a key (tests only)");
  app.add_option("--camera", camera_spec,
                 "sim[:CASE], files:DIR or aravis:NAME (default: services.json)");
  app.add_option("--workers", workers, "Detection threads")
      ->check(CLI::Range(1, 64))
      ->capture_default_str();
  auto* detect =
      app.add_subcommand("detect", "Detect the marker in image files (one JSON line each)");
  std::vector<std::string> images;
  std::string intrinsics_file;
  detect->add_option("--intrinsics", intrinsics_file,
                     "Intrinsics file (JSON fx/fy/cx/cy/dist or OpenCV)");
  detect->add_option("IMAGE", images, "Image files")->required();
  CLI11_PARSE(app, argc, argv);
  if (!raf::setup_logging(common.log_level)) {
    std::cerr << "bad --log-level\n";
    return 2;
  }
  raf::install_shutdown_handlers();
  const auto config_dir = raf::find_config_dir(common.config_dir);
  auto doc = raf::load_json_file(config_dir / "mechatag.json");
  if (!doc) {
    spdlog::error("{}", doc.error().message);
    return 1;
  }
  auto config = raf::mechatag::parse_mechatag_config(*doc, (config_dir / "mechatag.json").string());
  if (!config) {
    spdlog::error("{}", config.error().message);
    return 2;
  }
  if (*detect) return run_detect(images, intrinsics_file, *config);
  return run_service(config_dir, *config, *doc, bind, camera_spec, workers, insecure);
}
