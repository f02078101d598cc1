#include "raf/camera/calibration.hpp"

#include <algorithm>
#include <opencv2/aruco/charuco.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include "raf/camera/dictionary.hpp"

namespace raf::camera {

namespace {

cv::Mat to_gray(const cv::Mat& image) {
  if (image.channels() == 1) return image;
  cv::Mat gray;
  cv::cvtColor(image, gray, image.channels() == 4 ? cv::COLOR_BGRA2GRAY : cv::COLOR_BGR2GRAY);
  return gray;
}

Result<CalibrationView> detect_chessboard(const cv::Mat& gray, const std::string& name,
                                          const CalibrationSettings& s) {
  const cv::Size pattern(s.cols, s.rows);
  std::vector<cv::Point2f> corners;
  const int flags =
      cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE | cv::CALIB_CB_FAST_CHECK;
  if (!cv::findChessboardCorners(gray, pattern, corners, flags))
    return make_error(name + ": chessboard " + std::to_string(s.cols) + "x" +
                      std::to_string(s.rows) + " not found");
  cv::cornerSubPix(gray, corners, cv::Size(11, 11), cv::Size(-1, -1),
                   cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 30, 1e-4));
  CalibrationView view{name, {}, corners};
  for (int r = 0; r < s.rows; ++r)
    for (int c = 0; c < s.cols; ++c)
      view.object_mm.emplace_back(float(c * s.square_mm), float(r * s.square_mm), 0.f);
  return view;
}

Result<CalibrationView> detect_charuco(const cv::Mat& gray, const std::string& name,
                                       const CalibrationSettings& s) {
  auto dictionary = dictionary_by_name(s.dictionary);
  if (!dictionary) return dictionary.error();
  auto board = cv::aruco::CharucoBoard::create(s.cols, s.rows, float(s.square_mm),
                                               float(s.marker_mm), *dictionary);
  std::vector<std::vector<cv::Point2f>> marker_corners;
  std::vector<int> marker_ids;
  auto params = cv::aruco::DetectorParameters::create();
  cv::aruco::detectMarkers(gray, *dictionary, marker_corners, marker_ids, params);
  if (marker_ids.empty()) return make_error(name + ": no ChArUco markers found");
  std::vector<cv::Point2f> corners;
  std::vector<int> ids;
  cv::aruco::interpolateCornersCharuco(marker_corners, marker_ids, gray, board, corners, ids);
  if (static_cast<int>(ids.size()) < s.min_charuco_corners)
    return make_error(name + ": only " + std::to_string(ids.size()) + " ChArUco corners (need " +
                      std::to_string(s.min_charuco_corners) + ")");
  CalibrationView view{name, {}, corners};
  for (int id : ids) view.object_mm.push_back(board->chessboardCorners[id]);
  return view;
}

struct Solution {
  Intrinsics intrinsics;
  std::vector<double> per_view;
  std::vector<cv::Mat> rvecs, tvecs;  // each used view's board pose
  cv::Mat std_intrinsic;              // OpenCV's order: fx fy cx cy k1 k2 p1 p2 k3 ...
};

// calibrateCamera with the standard deviations is calibrateCameraExtended:
// the deviations come from the same Levenberg-Marquardt Jacobian.
Solution solve(const std::vector<const CalibrationView*>& views, cv::Size size) {
  std::vector<std::vector<cv::Point3f>> object;
  std::vector<std::vector<cv::Point2f>> image;
  for (const auto* v : views) object.push_back(v->object_mm), image.push_back(v->image_px);
  Solution s;
  cv::Mat std_extrinsic, per_view;
  cv::Mat k, dist;
  s.intrinsics.rms = cv::calibrateCamera(object, image, size, k, dist, s.rvecs, s.tvecs,
                                         s.std_intrinsic, std_extrinsic, per_view, 0);
  const double rms = s.intrinsics.rms;
  s.intrinsics = intrinsics_from(k, dist, size, rms);
  for (int i = 0; i < per_view.rows; ++i) s.per_view.push_back(per_view.at<double>(i));
  return s;
}

// The view's corners reprojected by the model minus the detected ones; the
// RMS of their lengths is the view's error.
void fill_residuals(const CalibrationView& v, const Intrinsics& k, const cv::Mat& rvec,
                    const cv::Mat& tvec, ViewError& e) {
  std::vector<cv::Point2f> projected;
  cv::projectPoints(v.object_mm, rvec, tvec, camera_matrix(k), dist_coeffs(k), projected);
  double sum = 0;
  e.image_px = v.image_px;
  e.residual_px.clear();
  for (std::size_t i = 0; i < projected.size(); ++i) {
    const cv::Point2f d = projected[i] - v.image_px[i];
    e.residual_px.push_back(d);
    sum += d.dot(d);
  }
  e.rms_px = projected.empty() ? 0 : std::sqrt(sum / double(projected.size()));
}

std::vector<ParameterStd> parameters_of(const Solution& s) {
  static const char* const names[] = {"fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3"};
  const auto& k = s.intrinsics;
  std::vector<double> values = {k.fx, k.fy, k.cx, k.cy};
  for (std::size_t i = 0; i < 5 && i < k.dist.size(); ++i) values.push_back(k.dist[i]);
  std::vector<ParameterStd> out;
  for (std::size_t i = 0; i < values.size() && i < s.std_intrinsic.total(); ++i)
    out.push_back({names[i], values[i], s.std_intrinsic.at<double>(static_cast<int>(i))});
  return out;
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : (v[n / 2 - 1] + v[n / 2]) / 2;
}

}  // namespace

Result<CalibrationView> detect_calibration_view(const cv::Mat& image, const std::string& name,
                                                const CalibrationSettings& settings) {
  if (image.empty()) return make_error(name + ": empty image");
  const cv::Mat gray = to_gray(image);
  return settings.pattern == Pattern::Chessboard ? detect_chessboard(gray, name, settings)
                                                 : detect_charuco(gray, name, settings);
}

Result<CalibrationResult> calibrate(const std::vector<CalibrationView>& views, cv::Size image_size,
                                    const CalibrationSettings& settings) {
  if (static_cast<int>(views.size()) < std::max(settings.min_views, 2))
    return make_error("only " + std::to_string(views.size()) + " usable views (need " +
                      std::to_string(std::max(settings.min_views, 2)) + ")");
  std::vector<const CalibrationView*> used;
  for (const auto& v : views) used.push_back(&v);
  CalibrationResult result;
  Solution s = solve(used, image_size);
  // Reject the worst view while it is far above the others, and solve again.
  while (static_cast<int>(used.size()) > settings.min_views) {
    const auto worst = std::max_element(s.per_view.begin(), s.per_view.end());
    const double limit =
        std::max(settings.reject_factor * median(s.per_view), settings.reject_min_px);
    if (*worst <= limit) break;
    const auto index = static_cast<std::size_t>(worst - s.per_view.begin());
    result.rejected.push_back(used[index]->name);
    used.erase(used.begin() + static_cast<std::ptrdiff_t>(index));
    s = solve(used, image_size);
  }
  result.intrinsics = s.intrinsics;
  result.views_used = static_cast<int>(used.size());
  result.parameters = parameters_of(s);
  // Every view's error and residuals in the final model (the rejected ones
  // too, posed by PnP in that model, so that a user sees how far off they are).
  for (const auto& v : views) {
    std::size_t index = 0;
    while (index < used.size() && used[index] != &v) ++index;
    ViewError e{v.name, 0, index < used.size(), {}, {}};
    if (e.used) {
      fill_residuals(v, s.intrinsics, s.rvecs[index], s.tvecs[index], e);
      e.rms_px = s.per_view[index];  // OpenCV's own figure (equal to the residuals' RMS)
    } else {
      cv::Mat rvec, tvec;
      cv::solvePnP(v.object_mm, v.image_px, camera_matrix(s.intrinsics), dist_coeffs(s.intrinsics),
                   rvec, tvec);
      fill_residuals(v, s.intrinsics, rvec, tvec, e);
    }
    result.views.push_back(std::move(e));
  }
  return result;
}

}  // namespace raf::camera
