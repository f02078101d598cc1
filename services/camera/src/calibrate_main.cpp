// raf-calibrate: camera intrinsics from a folder of chessboard or ChArUco
// images, written as OpenCV YAML, with a JSON summary on stdout.
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <iostream>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <regex>

#include "raf/camera/calibration.hpp"
#include "raf/camera/image_files.hpp"
#include "raf/camera/intrinsics_io.hpp"
#include "raf/runtime.hpp"

namespace {

using raf::camera::CalibrationSettings;
using raf::camera::CalibrationView;

bool parse_board(const std::string& text, CalibrationSettings& s) {
  std::smatch m;
  if (!std::regex_match(text, m, std::regex(R"((\d+)[xX](\d+))"))) return false;
  s.cols = std::stoi(m[1]);
  s.rows = std::stoi(m[2]);
  return s.cols >= 2 && s.rows >= 2;
}

nlohmann::json summary(const raf::camera::CalibrationResult& r,
                       const std::vector<std::string>& not_found, const std::string& out) {
  const auto& k = r.intrinsics;
  nlohmann::json j = {{"rms", k.rms},
                      {"fx", k.fx()},
                      {"fy", k.fy()},
                      {"cx", k.cx()},
                      {"cy", k.cy()},
                      {"views_used", r.views_used},
                      {"image_width", k.image_size.width},
                      {"image_height", k.image_size.height},
                      {"rejected_views", r.rejected},
                      {"views_not_found", not_found},
                      {"out", out}};
  j["distortion_coefficients"] =
      std::vector<double>(k.dist_coeffs.begin<double>(), k.dist_coeffs.end<double>());
  for (const auto& v : r.views)
    j["per_view_errors"].push_back({{"name", v.name}, {"rms_px", v.rms_px}, {"used", v.used}});
  return j;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"Camera intrinsics from chessboard or ChArUco images (OpenCV YAML out)"};
  raf::CommonOptions common;
  raf::add_common_options(app, common);
  std::string pattern, board, images, out, dictionary = "DICT_6X6_250";
  CalibrationSettings s;
  app.add_option("--pattern", pattern, "chessboard or charuco")
      ->required()
      ->check(CLI::IsMember({"chessboard", "charuco"}));
  app.add_option("--board", board,
                 "COLSxROWS: inner corners of a chessboard, squares of a ChArUco board")
      ->required();
  app.add_option("--square-mm", s.square_mm, "Square size in mm")
      ->required()
      ->check(CLI::PositiveNumber);
  app.add_option("--marker-mm", s.marker_mm, "ChArUco marker size in mm")
      ->check(CLI::PositiveNumber);
  app.add_option("--dictionary", dictionary, "ChArUco dictionary, e.g. DICT_6X6_250");
  app.add_option("--images", images, "Folder of images (png, jpg, ...)")->required();
  app.add_option("--out", out, "Output intrinsics (OpenCV YAML)")->required();
  app.add_option("--reject-factor", s.reject_factor,
                 "Reject a view whose error is above this many times the median");
  CLI11_PARSE(app, argc, argv);
  if (!raf::setup_logging(common.log_level)) {
    std::cerr << "unknown log level '" << common.log_level << "'\n";
    return 2;
  }
  raf::install_shutdown_handlers();
  s.pattern =
      pattern == "charuco" ? raf::camera::Pattern::Charuco : raf::camera::Pattern::Chessboard;
  s.dictionary = dictionary;
  if (!parse_board(board, s)) {
    std::cerr << "--board: expected COLSxROWS (e.g. 9x6), got '" << board << "'\n";
    return 2;
  }
  if (s.pattern == raf::camera::Pattern::Charuco &&
      !(s.marker_mm > 0 && s.marker_mm < s.square_mm)) {
    std::cerr << "--marker-mm: a ChArUco board needs 0 < marker < square\n";
    return 2;
  }

  auto files = raf::camera::list_images(images);
  if (!files) {
    std::cerr << files.error().message << "\n";
    return 1;
  }
  std::vector<CalibrationView> views;
  std::vector<std::string> not_found;
  cv::Size size;
  for (std::size_t i = 0; i < files->size() && !raf::shutdown_requested(); ++i) {
    const auto& file = (*files)[i];
    const std::string name = file.filename().string();
    std::cerr << "[" << i + 1 << "/" << files->size() << "] " << name << ": ";
    auto image = raf::camera::read_image(file, cv::IMREAD_GRAYSCALE);
    if (!image) {
      std::cerr << image.error().message << "\n";
      not_found.push_back(name);
      continue;
    }
    if (size.area() == 0) size = image->size();
    if (image->size() != size) {
      std::cerr << "size " << image->cols << "x" << image->rows << " differs from the first image ("
                << size.width << "x" << size.height << "), skipped\n";
      not_found.push_back(name);
      continue;
    }
    auto view = raf::camera::detect_calibration_view(*image, name, s);
    if (!view) {
      std::cerr << view.error().message << "\n";
      not_found.push_back(name);
      continue;
    }
    std::cerr << view->image_px.size() << " corners\n";
    views.push_back(std::move(*view));
  }
  std::cerr << "calibrating on " << views.size() << " views...\n";
  auto result = raf::camera::calibrate(views, size, s);
  if (!result) {
    std::cerr << "calibration failed: " << result.error().message << "\n";
    return 1;
  }
  for (const auto& name : result->rejected) {
    for (const auto& v : result->views)
      if (v.name == name)
        std::cerr << "rejected " << name << ": " << v.rms_px << " px, far above the other views\n";
  }
  if (auto saved = raf::camera::save_intrinsics(out, *result); !saved) {
    std::cerr << saved.error().message << "\n";
    return 1;
  }
  std::cerr << "RMS " << result->intrinsics.rms << " px over " << result->views_used
            << " views, written to " << out << "\n";
  std::cout << summary(*result, not_found, out).dump() << std::endl;
  return 0;
}
