#include "raf/camera/intrinsics_io.hpp"

#include <opencv2/core/persistence.hpp>

#include <cmath>
#include <fstream>
#include <optional>
#include <sstream>

namespace raf::camera {

namespace {

// OpenCV's YAML parser recurses once per nesting level and a deeply nested
// file crashed raf-camera inside it: the depth (flow brackets, "- - -"
// sequences on one line, indentation) and the size are bounded first.
constexpr std::uintmax_t kMaxFileBytes = 1 << 20;
constexpr int kMaxDepth = 32;

std::optional<std::string> too_deep(const std::string& text) {
  int depth = 0;
  char quote = 0;
  std::size_t line_start = 0;
  for (std::size_t i = 0; i < text.size(); ++i) {
    const char c = text[i];
    if (quote && c != '\n') {
      if (c == quote) quote = 0;
      continue;
    }
    if (c == '\n') {
      quote = 0;  // intrinsics need no multi-line quoted text
      line_start = i + 1;
      continue;
    }
    if (c == '#' && (i == line_start || text[i - 1] == ' ')) {
      while (i + 1 < text.size() && text[i + 1] != '\n') ++i;
      continue;
    }
    if (c == '"' || c == '\'') quote = c;
    if (c == '[' || c == '{') ++depth;
    if (c == ']' || c == '}') --depth;
    if (depth > kMaxDepth) return "nested deeper than " + std::to_string(kMaxDepth) + " levels";
    if (i == line_start) {
      // Indentation and block sequence dashes at the start of a line.
      std::size_t j = i;
      int levels = 0;
      while (j < text.size() && (text[j] == ' ' || text[j] == '-')) {
        if (text[j] == '-' && j + 1 < text.size() && text[j + 1] == ' ') ++levels;
        ++j;
      }
      if (j - i > 4 * kMaxDepth || levels > kMaxDepth)
        return "nested deeper than " + std::to_string(kMaxDepth) + " levels";
    }
  }
  return std::nullopt;
}

Result<std::string> read_bounded(const std::filesystem::path& file) {
  std::error_code ec;
  const auto size = std::filesystem::file_size(file, ec);
  if (ec) return make_error(file.string() + ": cannot open intrinsics file");
  if (size > kMaxFileBytes)
    return make_error(file.string() + ": " + std::to_string(size) +
                      " bytes: too large for an intrinsics file (at most 1 MiB)");
  std::ifstream in(file, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

bool all_finite(const cv::Mat& m) {
  for (int r = 0; r < m.rows; ++r)
    for (int c = 0; c < m.cols; ++c)
      if (!std::isfinite(m.at<double>(r, c))) return false;
  return true;
}

// image_width or image_height: an integer 1..65535.
std::optional<int> image_side(const cv::FileNode& node) {
  if (!node.isInt()) return std::nullopt;
  const int v = static_cast<int>(node);
  if (v < 1 || v > 65535) return std::nullopt;
  return v;
}

}  // namespace

Result<Intrinsics> load_intrinsics(const std::filesystem::path& file) {
  Intrinsics k;
  auto text = read_bounded(file);
  if (!text) return text.error();
  if (auto why = too_deep(*text)) return make_error(file.string() + ": " + *why);
  try {
    cv::FileStorage fs(*text, cv::FileStorage::READ | cv::FileStorage::MEMORY);
    if (!fs.isOpened()) return make_error(file.string() + ": cannot open intrinsics file");
    cv::Mat m, d;
    fs["camera_matrix"] >> m;
    fs["distortion_coefficients"] >> d;
    if (m.rows != 3 || m.cols != 3) return make_error(file.string() + ": camera_matrix: not 3x3");
    if (d.empty()) d = cv::Mat::zeros(1, 5, CV_64F);
    if (d.total() != 4 && d.total() != 5 && d.total() != 8 && d.total() != 12 && d.total() != 14)
      return make_error(file.string() + ": distortion_coefficients: " + std::to_string(d.total()) +
                        " values (OpenCV takes 4, 5, 8, 12 or 14)");
    m.convertTo(m, CV_64F);
    d.convertTo(d, CV_64F);
    if (!all_finite(m))
      return make_error(file.string() + ": camera_matrix: a value is not finite (NaN or inf)");
    if (!all_finite(d))
      return make_error(file.string() +
                        ": distortion_coefficients: a value is not finite (NaN or inf)");
    if (std::abs(m.at<double>(0, 1)) > 1e-9 || m.at<double>(1, 0) != 0 || m.at<double>(2, 0) != 0 ||
        m.at<double>(2, 1) != 0 || m.at<double>(2, 2) != 1)
      return make_error(file.string() +
                        ": camera_matrix: not [fx 0 cx; 0 fy cy; 0 0 1] (skew is not modelled)");
    const auto width = image_side(fs["image_width"]);
    const auto height = image_side(fs["image_height"]);
    if (!width || !height)
      return make_error(file.string() +
                        ": image_width/image_height: missing, or not an integer 1..65535");
    double rms = 0;
    if (!fs["rms"].empty()) {
      rms = static_cast<double>(fs["rms"]);
      if (!std::isfinite(rms) || rms < 0)
        return make_error(file.string() + ": rms: not a finite value >= 0");
    }
    k = intrinsics_from(m, d, {*width, *height}, rms);
    if (auto ok = k.valid(); !ok) return make_error(file.string() + ": " + ok.error().message);
  } catch (const cv::Exception& e) {
    return make_error(file.string() + ": " + e.what());
  }
  return k;
}

Status check_frame_size(const Intrinsics& k, cv::Size frame) {
  return k.fits_frames(frame.width, frame.height);
}

Status save_intrinsics(const std::filesystem::path& file, const CalibrationResult& result) {
  try {
    cv::FileStorage fs(file.string(), cv::FileStorage::WRITE);
    if (!fs.isOpened()) return make_error(file.string() + ": cannot write");
    const Intrinsics& k = result.intrinsics;
    fs << "image_width" << k.width << "image_height" << k.height;
    fs << "camera_matrix" << cv::Mat(camera_matrix(k)) << "distortion_coefficients"
       << dist_coeffs(k);
    fs << "rms" << k.rms << "views_used" << result.views_used;
    fs << "per_view_errors"
       << "[";
    for (const auto& v : result.views)
      fs << "{"
         << "name" << v.name << "rms_px" << v.rms_px << "used" << v.used << "}";
    fs << "]";
  } catch (const cv::Exception& e) {
    return make_error(file.string() + ": " + e.what());
  }
  return Ok{};
}

}  // namespace raf::camera
