// raf-annotate: draws what raf-camera saw onto its frames: detected markers
// with ids, the field's zones projected with the frame's camera pose, and
// each part's field position with its id and smoothing state.
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "raf/field.hpp"
#include "raf/proto/detections.hpp"
#include "raf/runtime.hpp"

namespace fs = std::filesystem;

namespace {

struct Intrinsics {
  cv::Mat K, dist;
};

raf::Result<Intrinsics> load_intrinsics(const std::string& file) {
  cv::FileStorage fsr(file, cv::FileStorage::READ);
  if (!fsr.isOpened()) return raf::make_error(file + ": cannot open");
  Intrinsics in;
  fsr["camera_matrix"] >> in.K;
  fsr["distortion_coefficients"] >> in.dist;
  if (in.K.rows != 3 || in.K.cols != 3)
    return raf::make_error(file + ": camera_matrix: missing or not 3x3");
  if (in.dist.empty()) in.dist = cv::Mat::zeros(1, 5, CV_64F);
  return in;
}

cv::Scalar color_of(const std::string& state) {
  if (state == "stationary") return {60, 200, 60};
  if (state == "moving") return {0, 200, 255};
  if (state == "invalid") return {0, 0, 255};
  return {255, 200, 0};
}

void draw_markers(cv::Mat& img, const raf::proto::Detections& d) {
  for (const auto& m : d.markers) {
    std::vector<cv::Point> pts;
    for (const auto& c : m.corners_px) pts.emplace_back(cvRound(c[0]), cvRound(c[1]));
    const cv::Scalar col = m.kind == "part" ? cv::Scalar(255, 0, 255) : cv::Scalar(255, 160, 0);
    cv::polylines(img, pts, true, col, 2, cv::LINE_AA);
    cv::circle(img, pts[0], 4, {0, 0, 255}, -1, cv::LINE_AA);  // first corner (top-left)
    cv::putText(img, std::to_string(m.id), pts[0] + cv::Point(4, -4), cv::FONT_HERSHEY_SIMPLEX, 0.6,
                col, 2, cv::LINE_AA);
  }
}

void draw_zones_and_parts(cv::Mat& img, const raf::proto::Detections& d, const raf::Field& field,
                          const Intrinsics& in) {
  if (!d.pose_valid || !d.camera_pose) return;
  const cv::Vec3d rvec(d.camera_pose->rvec.data()), tvec(d.camera_pose->tvec_mm.data());
  for (const auto& z : field.zones) {
    std::vector<cv::Point3d> corners = {{z.min_mm.x(), z.min_mm.y(), 0},
                                        {z.max_mm.x(), z.min_mm.y(), 0},
                                        {z.max_mm.x(), z.max_mm.y(), 0},
                                        {z.min_mm.x(), z.max_mm.y(), 0}};
    std::vector<cv::Point2d> px;
    cv::projectPoints(corners, rvec, tvec, in.K, in.dist, px);
    std::vector<cv::Point> poly(px.begin(), px.end());
    cv::polylines(img, poly, true, {200, 200, 0}, 1, cv::LINE_AA);
    cv::putText(img, z.name, poly[3] + cv::Point(3, 14), cv::FONT_HERSHEY_SIMPLEX, 0.45,
                {200, 200, 0}, 1, cv::LINE_AA);
  }
  for (const auto& p : d.parts) {
    std::vector<cv::Point2d> px;
    cv::projectPoints(std::vector<cv::Point3d>{{p.x_mm, p.y_mm, p.z_mm}}, rvec, tvec, in.K, in.dist,
                      px);
    const cv::Point c(cvRound(px[0].x), cvRound(px[0].y));
    cv::drawMarker(img, c, color_of(p.smoothing), cv::MARKER_CROSS, 24, 2, cv::LINE_AA);
    char label[96];
    std::snprintf(label, sizeof label, "%d (%.0f, %.0f) %s", p.id, p.x_mm, p.y_mm,
                  p.smoothing.c_str());
    cv::putText(img, label, c + cv::Point(12, 18), cv::FONT_HERSHEY_SIMPLEX, 0.6,
                color_of(p.smoothing), 2, cv::LINE_AA);
  }
  char text[128];
  std::snprintf(text, sizeof text, "frame %lld  pose: %d markers, reprojection %.2f px",
                static_cast<long long>(d.frame), d.camera_pose->markers_used,
                d.camera_pose->reprojection_error_px);
  cv::putText(img, text, {20, 40}, cv::FONT_HERSHEY_SIMPLEX, 1.0, {0, 0, 0}, 4, cv::LINE_AA);
  cv::putText(img, text, {20, 40}, cv::FONT_HERSHEY_SIMPLEX, 1.0, {255, 255, 255}, 2, cv::LINE_AA);
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"Draw raf-camera's detections, zones and part positions onto its frames"};
  raf::CommonOptions common;
  raf::add_common_options(app, common);
  std::string frames_dir, detections_file, intrinsics_file, out_dir;
  int every = 1;
  std::string format = "jpg";
  app.add_option("--frames", frames_dir, "Folder with the frames (the detections' source_name)")
      ->required();
  app.add_option("--detections", detections_file, "raf-camera --jsonl output")->required();
  app.add_option("--intrinsics", intrinsics_file,
                 "OpenCV YAML with camera_matrix, distortion_coefficients")
      ->required();
  app.add_option("--out", out_dir, "Output folder")->required();
  app.add_option("--every", every, "Annotate every Nth frame")->check(CLI::PositiveNumber);
  app.add_option("--format", format, "Output image format")
      ->check(CLI::IsMember({"jpg", "png"}))
      ->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  if (!raf::setup_logging(common.log_level)) return 2;

  auto field = raf::load_field(raf::find_config_dir(common.config_dir) / "field.json");
  if (!field) return std::cerr << field.error().message << "\n", 1;
  auto intr = load_intrinsics(intrinsics_file);
  if (!intr) return std::cerr << intr.error().message << "\n", 1;
  std::ifstream in(detections_file);
  if (!in) return std::cerr << detections_file << ": cannot open\n", 1;
  fs::create_directories(out_dir);
  std::string line;
  int n = 0, written = 0, bad = 0;
  while (std::getline(in, line)) {
    if (line.empty() || n++ % every != 0) continue;
    auto d = raf::proto::decode<raf::proto::Detections>(line);
    if (!d || !d->source_name) {
      ++bad;
      continue;
    }
    const fs::path src = fs::path(frames_dir) / *d->source_name;
    cv::Mat img = cv::imread(src.string(), cv::IMREAD_COLOR);
    if (img.empty()) {
      std::cerr << src.string() << ": cannot read image\n";
      ++bad;
      continue;
    }
    draw_markers(img, *d);
    draw_zones_and_parts(img, *d, *field, *intr);
    const fs::path out =
        fs::path(out_dir) / (fs::path(*d->source_name).stem().string() + "." + format);
    if (!cv::imwrite(out.string(), img, {cv::IMWRITE_JPEG_QUALITY, 85})) {
      std::cerr << out.string() << ": cannot write image\n";
      return 1;
    }
    ++written;
  }
  std::cerr << "raf-annotate: " << written << " frames written to " << out_dir << ", " << bad
            << " lines skipped\n";
  return written > 0 ? 0 : 1;
}
