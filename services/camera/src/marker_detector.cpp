#include "raf/camera/marker_detector.hpp"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>

namespace raf::camera {

namespace {

double side_px(const DetectedMarker& m) {
  double sum = 0;
  for (int i = 0; i < 4; ++i) sum += cv::norm(m.corners[i] - m.corners[(i + 1) % 4]);
  return sum / 4;
}

cv::Rect2d bounds(const DetectedMarker& m) {
  float x0 = m.corners[0].x, x1 = x0, y0 = m.corners[0].y, y1 = y0;
  for (const auto& p : m.corners) {
    x0 = std::min(x0, p.x), x1 = std::max(x1, p.x);
    y0 = std::min(y0, p.y), y1 = std::max(y1, p.y);
  }
  return {x0, y0, x1 - x0, y1 - y0};
}

// A region to search again, and the smallest marker expected in it (which
// decides how far the region may be scaled down).
struct Region {
  cv::Rect rect;
  double min_side_px;
};

// Pixel centres map as x_full + 0.5 = (x_small + 0.5) / scale.
cv::Point2f unscale(const cv::Point2f& p, double scale, cv::Point2f offset) {
  return {static_cast<float>((p.x + 0.5) / scale - 0.5) + offset.x,
          static_cast<float>((p.y + 0.5) / scale - 0.5) + offset.y};
}

}  // namespace

MarkerDetector::MarkerDetector(cv::Ptr<cv::aruco::Dictionary> dictionary, DetectorSettings settings)
    : dictionary_(std::move(dictionary)), settings_(settings) {
  plain_params_ = cv::aruco::DetectorParameters::create();
  // Full search on the decimated image: markers there are 12-80 px wide, so
  // two threshold windows cover them instead of the default three.
  full_params_ = cv::aruco::DetectorParameters::create();
  full_params_->adaptiveThreshWinSizeMin = 7;
  full_params_->adaptiveThreshWinSizeMax = 23;
  full_params_->adaptiveThreshWinSizeStep = 16;
  full_params_->minMarkerPerimeterRate = 0.02;
  // A tracked region holds a marker of known size scaled to ~48 px: its
  // perimeter is a large fraction of the region's size.
  roi_params_ = cv::aruco::DetectorParameters::create();
  roi_params_->adaptiveThreshWinSizeMin = 7;
  roi_params_->adaptiveThreshWinSizeMax = 23;
  roi_params_->adaptiveThreshWinSizeStep = 16;
  roi_params_->minMarkerPerimeterRate = 0.3;
  roi_params_->minDistanceToBorder = 1;
}

void MarkerDetector::reset() {
  previous_.clear();
  frames_since_full_ = 0;
}

std::vector<DetectedMarker> MarkerDetector::detect(const cv::Mat& gray) {
  std::vector<DetectedMarker> found;
  last_full_ = true;
  if (settings_.plain) {
    found = detect_in(gray, plain_params_);
    if (settings_.subpixel) refine_corners(gray, found);
    ++full_searches_;
    return found;
  }
  const bool may_track = settings_.tracking && !previous_.empty() &&
                         frames_since_full_ + 1 < std::max(1, settings_.full_search_every);
  if (may_track) {
    found = tracked_search(gray);
    const double kept = double(found.size()) / double(previous_.size());
    last_full_ = kept < settings_.min_tracked_fraction;
  }
  if (last_full_) {
    found = full_search(gray);
    frames_since_full_ = 0;
    ++full_searches_;
  } else {
    ++frames_since_full_;
  }
  previous_ = found;
  return found;
}

std::vector<DetectedMarker> MarkerDetector::detect_in(
    const cv::Mat& image, const cv::Ptr<cv::aruco::DetectorParameters>& params) const {
  std::vector<std::vector<cv::Point2f>> corners;
  std::vector<int> ids;
  cv::aruco::detectMarkers(image, dictionary_, corners, ids, params);
  std::vector<DetectedMarker> out(ids.size());
  for (std::size_t i = 0; i < ids.size(); ++i) {
    out[i].id = ids[i];
    for (int c = 0; c < 4; ++c) out[i].corners[c] = corners[i][c];
  }
  return out;
}

std::vector<DetectedMarker> MarkerDetector::full_search(const cv::Mat& gray) {
  const int max_w = settings_.full_search_max_width;
  const double scale = (max_w > 0 && gray.cols > max_w) ? double(max_w) / gray.cols : 1.0;
  std::vector<DetectedMarker> found;
  if (scale < 1.0) {
    cv::Mat small;
    cv::resize(gray, small, cv::Size(), scale, scale, cv::INTER_AREA);
    found = detect_in(small, full_params_);
    for (auto& m : found)
      for (auto& p : m.corners) p = unscale(p, scale, {0, 0});
  } else {
    found = detect_in(gray, full_params_);
  }
  if (settings_.subpixel) refine_corners(gray, found);
  return found;
}

std::vector<DetectedMarker> MarkerDetector::tracked_search(const cv::Mat& gray) {
  const cv::Rect image_rect(0, 0, gray.cols, gray.rows);
  std::vector<Region> regions;
  for (const auto& m : previous_) {
    const double side = side_px(m);
    const double grow = settings_.roi_margin * side + 8;
    cv::Rect2d b = bounds(m);
    cv::Rect r(
        cv::Point(int(std::floor(b.x - grow)), int(std::floor(b.y - grow))),
        cv::Point(int(std::ceil(b.x + b.width + grow)), int(std::ceil(b.y + b.height + grow))));
    r &= image_rect;
    if (r.area() > 0) regions.push_back({r, side});
  }
  std::vector<DetectedMarker> found;
  // Regions are not merged: on a dense field they chain into one region as
  // large as the image. A marker seen by two regions is kept once.
  for (const auto& region : regions) {
    // Markers are decoded as well at ~48 px as at 200 px, and faster.
    const double scale = std::min(1.0, 48.0 / std::max(1.0, region.min_side_px));
    cv::Mat crop = gray(region.rect), input = crop;
    if (scale < 1.0) cv::resize(crop, input, cv::Size(), scale, scale, cv::INTER_AREA);
    const cv::Point2f offset(float(region.rect.x), float(region.rect.y));
    for (auto m : detect_in(input, roi_params_)) {
      for (auto& p : m.corners) p = unscale(p, scale, offset);
      // Neighbouring regions may both see one marker; keep it once.
      const bool duplicate = std::any_of(found.begin(), found.end(), [&](const DetectedMarker& f) {
        return f.id == m.id && cv::norm(f.corners[0] - m.corners[0]) < 3;
      });
      if (!duplicate) found.push_back(m);
    }
  }
  if (settings_.subpixel) refine_corners(gray, found);
  return found;
}

void MarkerDetector::refine_corners(const cv::Mat& gray,
                                    std::vector<DetectedMarker>& markers) const {
  const cv::TermCriteria criteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 30, 0.01);
  for (auto& m : markers) {
    // The window stays within one cell of the marker so that the inner
    // pattern's edges do not pull the corner.
    const int half = std::clamp(int(side_px(m) / 10.0), 2, 6);
    std::vector<cv::Point2f> pts(m.corners.begin(), m.corners.end());
    bool inside = true;
    for (const auto& p : pts)
      inside = inside && p.x >= half + 1 && p.y >= half + 1 && p.x < gray.cols - half - 1 &&
               p.y < gray.rows - half - 1;
    if (!inside) continue;
    cv::cornerSubPix(gray, pts, cv::Size(half, half), cv::Size(-1, -1), criteria);
    for (int c = 0; c < 4; ++c) m.corners[c] = pts[c];
  }
}

}  // namespace raf::camera
