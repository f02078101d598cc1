#include "raf/camera/intrinsics_io.hpp"

#include <opencv2/core/persistence.hpp>

namespace raf::camera {

Result<Intrinsics> load_intrinsics(const std::filesystem::path& file) {
  Intrinsics k;
  try {
    cv::FileStorage fs(file.string(), cv::FileStorage::READ);
    if (!fs.isOpened()) return make_error(file.string() + ": cannot open intrinsics file");
    cv::Mat m, d;
    fs["camera_matrix"] >> m;
    fs["distortion_coefficients"] >> d;
    if (m.rows != 3 || m.cols != 3) return make_error(file.string() + ": camera_matrix: not 3x3");
    if (d.empty()) d = cv::Mat::zeros(1, 5, CV_64F);
    if (d.total() != 4 && d.total() != 5 && d.total() != 8 && d.total() != 12 && d.total() != 14)
      return make_error(file.string() + ": distortion_coefficients: " + std::to_string(d.total()) +
                        " values (OpenCV takes 4, 5, 8, 12 or 14)");
    m.convertTo(k.camera_matrix, CV_64F);
    d.convertTo(k.dist_coeffs, CV_64F);
    k.dist_coeffs = k.dist_coeffs.reshape(1, 1);
    k.image_size = {static_cast<int>(fs["image_width"]), static_cast<int>(fs["image_height"])};
    if (k.image_size.width <= 0 || k.image_size.height <= 0)
      return make_error(file.string() + ": image_width/image_height: missing");
    if (!fs["rms"].empty()) k.rms = static_cast<double>(fs["rms"]);
    if (k.fx() <= 0 || k.fy() <= 0)
      return make_error(file.string() + ": camera_matrix: fx, fy <= 0");
  } catch (const cv::Exception& e) {
    return make_error(file.string() + ": " + e.what());
  }
  return k;
}

Status save_intrinsics(const std::filesystem::path& file, const CalibrationResult& result) {
  try {
    cv::FileStorage fs(file.string(), cv::FileStorage::WRITE);
    if (!fs.isOpened()) return make_error(file.string() + ": cannot write");
    const Intrinsics& k = result.intrinsics;
    fs << "image_width" << k.image_size.width << "image_height" << k.image_size.height;
    fs << "camera_matrix" << k.camera_matrix << "distortion_coefficients" << k.dist_coeffs;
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
