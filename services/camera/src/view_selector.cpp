#include "raf/camera/view_selector.hpp"

#include <algorithm>
#include <cmath>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <tuple>

namespace raf::camera {

namespace {

float percentile(std::vector<float> values, double q) {
  if (values.empty()) return 0;
  const auto k = static_cast<std::size_t>(q * double(values.size() - 1));
  std::nth_element(values.begin(), values.begin() + std::ptrdiff_t(k), values.end());
  return values[k];
}

std::vector<float> as_vector(const cv::Mat& m) {
  cv::Mat f;
  m.convertTo(f, CV_32F);
  return std::vector<float>(f.begin<float>(), f.end<float>());
}

// Corners on (nearly) one line span no plane: IPPE then reports success
// with an arbitrary finite pose, or NaN. The corners' thinnest spread over
// their widest (principal axes) tells: a board tilted 80 degrees away still
// keeps 17 %, a line has 0.
bool spans_a_plane(const std::vector<cv::Point2f>& corners) {
  if (corners.size() < 4) return false;
  cv::Point2d mean;
  for (const auto& p : corners) mean += cv::Point2d(p);
  mean /= double(corners.size());
  double sxx = 0, syy = 0, sxy = 0;
  for (const auto& p : corners) {
    const cv::Point2d d = cv::Point2d(p) - mean;
    sxx += d.x * d.x, syy += d.y * d.y, sxy += d.x * d.y;
  }
  const double half_trace = (sxx + syy) / 2, det = sxx * syy - sxy * sxy;
  const double root = std::sqrt(std::max(0.0, half_trace * half_trace - det));
  const double widest = half_trace + root, thinnest = std::max(0.0, half_trace - root);
  return widest > 0 && std::sqrt(thinnest / widest) >= 0.01;
}

}  // namespace

double board_edge_width_px(const cv::Mat& gray, const std::vector<cv::Point2f>& corners) {
  const cv::Rect box = cv::boundingRect(corners) & cv::Rect(0, 0, gray.cols, gray.rows);
  if (box.width < 8 || box.height < 8) return 1e9;
  const cv::Mat roi = gray(box);
  const std::vector<float> levels = as_vector(roi);
  const double contrast = percentile(levels, 0.95) - percentile(levels, 0.05);
  // Per direction, since motion blur widens only the edges across the
  // motion: Sobel 3x3 scaled by 1/8 is the intensity change per pixel, and
  // the board's edges are several per cent of its box, so the 99th
  // percentile of the gradient is on them, not on noise. The wider of the
  // two directions counts.
  double widest = 0;
  for (const auto& [dx, dy] : {std::pair{1, 0}, std::pair{0, 1}}) {
    cv::Mat gradient;
    cv::Sobel(roi, gradient, CV_32F, dx, dy, 3, 1.0 / 8);
    const double steepest = percentile(as_vector(cv::abs(gradient)), 0.99);
    widest = std::max(widest, steepest > 0 ? contrast / steepest : 1e9);
  }
  return widest;
}

ViewSelector::ViewSelector(cv::Size image_size, ViewSelectionSettings settings)
    : size_(image_size), settings_(settings) {}

bool ViewSelector::still(const std::vector<cv::Point2f>& corners) {
  bool same_board = last_corners_.size() == corners.size();
  for (std::size_t i = 0; same_board && i < corners.size(); ++i)
    same_board = cv::norm(corners[i] - last_corners_[i]) <= settings_.still_px;
  still_run_ = same_board ? still_run_ + 1 : 1;
  last_corners_ = corners;
  return still_run_ >= settings_.still_frames;
}

std::set<int> ViewSelector::cells_of(const std::vector<cv::Point2f>& corners) const {
  // The board's convex hull drawn at cell resolution: the cells it covers.
  const double sx = double(settings_.grid_cols) / size_.width;
  const double sy = double(settings_.grid_rows) / size_.height;
  std::vector<cv::Point2f> hull;
  cv::convexHull(corners, hull);
  std::vector<cv::Point> cells_hull;
  for (const auto& p : hull)
    cells_hull.emplace_back(int(std::floor(p.x * sx)), int(std::floor(p.y * sy)));
  cv::Mat mask = cv::Mat::zeros(settings_.grid_rows, settings_.grid_cols, CV_8UC1);
  cv::fillConvexPoly(mask, cells_hull, cv::Scalar(1));
  std::set<int> cells;
  for (int r = 0; r < mask.rows; ++r)
    for (int c = 0; c < mask.cols; ++c)
      if (mask.at<uchar>(r, c)) cells.insert(r * settings_.grid_cols + c);
  return cells;
}

std::optional<std::pair<double, double>> ViewSelector::tilt_deg(const CalibrationView& view) const {
  // The board's normal in a guessed camera (focal length about the image
  // width): good enough to tell tilts apart, which is all binning needs.
  const double f = std::max(size_.width, size_.height);
  const cv::Matx33d k(f, 0, size_.width / 2.0, 0, f, size_.height / 2.0, 0, 0, 1);
  if (!spans_a_plane(view.image_px)) return std::nullopt;
  cv::Vec3d rvec, tvec;
  try {
    // IPPE may still report success with NaN.
    if (!cv::solvePnP(view.object_mm, view.image_px, k, cv::noArray(), rvec, tvec, false,
                      cv::SOLVEPNP_IPPE) ||
        !cv::checkRange(rvec))
      return std::nullopt;
  } catch (const cv::Exception&) {
    return std::nullopt;
  }
  cv::Matx33d r;
  cv::Rodrigues(rvec, r);
  const cv::Vec3d normal(r(0, 2), r(1, 2), r(2, 2));
  const std::pair<double, double> tilt{std::atan2(normal[1], std::abs(normal[2])) * 180 / CV_PI,
                                       std::atan2(normal[0], std::abs(normal[2])) * 180 / CV_PI};
  if (!std::isfinite(tilt.first) || !std::isfinite(tilt.second)) return std::nullopt;
  return tilt;
}

ViewVerdict ViewSelector::offer(const cv::Mat& gray, const CalibrationView& view) {
  ViewVerdict v;
  if (!still(view.image_px)) {
    v.reason = "moving";
    return v;
  }
  v.edge_width_px = board_edge_width_px(gray, view.image_px);
  if (v.edge_width_px > settings_.max_edge_width_px) {
    v.reason = "blurred";
    return v;
  }
  const std::set<int> cells = cells_of(view.image_px);
  for (int c : cells) v.new_cells += int(!covered_.count(c));
  // Without a pose the view can still add cells, never a tilt.
  const auto tilt = tilt_deg(view);
  v.tilt_known = tilt.has_value();
  std::pair<int, int> bin;
  if (tilt) {
    std::tie(v.tilt_x_deg, v.tilt_y_deg) = *tilt;
    bin = {int(std::lround(v.tilt_x_deg / settings_.tilt_bin_deg)),
           int(std::lround(v.tilt_y_deg / settings_.tilt_bin_deg))};
    v.new_tilt = !tilts_.count(bin);
  }
  if (v.new_cells < settings_.min_new_cells && !v.new_tilt) {
    v.reason = tilt ? "adds nothing" : "adds no cells, and no tilt (no pose from these corners)";
    return v;
  }
  covered_.insert(cells.begin(), cells.end());
  if (tilt) tilts_.insert(bin);
  ++accepted_;
  v.accepted = true;
  v.reason = v.new_cells >= settings_.min_new_cells ? "new cells" : "new tilt";
  return v;
}

}  // namespace raf::camera
