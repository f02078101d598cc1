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

// Tracked markers are searched at about this size: enough for 5x5 bits
// (4.5 px per cell), small enough that the mosaic stays a few hundred
// thousand pixels; the corners are refined on the full frame anyway.
constexpr double kTrackedSidePx = 32.0;

// Pixel centres map as x_full + 0.5 = (x_small + 0.5) / scale.
cv::Point2f unscale(const cv::Point2f& p, double scale, cv::Point2f offset) {
  return {static_cast<float>((p.x + 0.5) / scale - 0.5) + offset.x,
          static_cast<float>((p.y + 0.5) / scale - 0.5) + offset.y};
}

}  // namespace

MarkerDetector::MarkerDetector(cv::Ptr<cv::aruco::Dictionary> dictionary, DetectorSettings settings)
    : dictionary_(std::move(dictionary)), settings_(settings), rescue_(dictionary_) {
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
  roi_params_->adaptiveThreshWinSizeMin = 11;
  roi_params_->adaptiveThreshWinSizeMax = 11;
  roi_params_->adaptiveThreshWinSizeStep = 10;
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
    const cv::Mat& image, const cv::Ptr<cv::aruco::DetectorParameters>& params,
    std::vector<Quad>* rejected) const {
  std::vector<std::vector<cv::Point2f>> corners, rejected_corners;
  std::vector<int> ids;
  if (rejected)
    cv::aruco::detectMarkers(image, dictionary_, corners, ids, params, rejected_corners);
  else
    cv::aruco::detectMarkers(image, dictionary_, corners, ids, params);
  std::vector<DetectedMarker> out(ids.size());
  for (std::size_t i = 0; i < ids.size(); ++i) {
    out[i].id = ids[i];
    for (int c = 0; c < 4; ++c) out[i].corners[c] = corners[i][c];
  }
  if (rejected)
    for (const auto& q : rejected_corners)
      if (q.size() == 4) rejected->push_back({q[0], q[1], q[2], q[3]});
  return out;
}

// The rejected candidates (full-resolution px) read again on the full frame.
void MarkerDetector::add_rescued(const cv::Mat& gray, const std::vector<Quad>& rejected,
                                 std::vector<DetectedMarker>& found) {
  std::vector<Quad> found_corners;
  std::vector<int> found_ids;
  for (const auto& m : found) {
    found_corners.push_back(m.corners);
    found_ids.push_back(m.id);
  }
  for (const RescuedMarker& r : rescue_.rescue(gray, rejected, found_corners, found_ids)) {
    found.push_back({r.id, r.corners});
    ++rescued_;
  }
}

std::vector<DetectedMarker> MarkerDetector::full_search(const cv::Mat& gray) {
  const int max_w = settings_.full_search_max_width;
  const double scale = (max_w > 0 && gray.cols > max_w) ? double(max_w) / gray.cols : 1.0;
  std::vector<DetectedMarker> found;
  std::vector<Quad> rejected;
  std::vector<Quad>* want_rejected = settings_.rescue ? &rejected : nullptr;
  if (scale < 1.0) {
    cv::Mat small;
    cv::resize(gray, small, cv::Size(), scale, scale, cv::INTER_AREA);
    found = detect_in(small, full_params_, want_rejected);
    for (auto& m : found)
      for (auto& p : m.corners) p = unscale(p, scale, {0, 0});
    for (auto& q : rejected)
      for (auto& p : q) p = unscale(p, scale, {0, 0});
  } else {
    found = detect_in(gray, full_params_, want_rejected);
  }
  if (settings_.rescue) add_rescued(gray, rejected, found);
  if (settings_.subpixel) refine_corners(gray, found);
  return found;
}

// The regions around the previous markers are scaled so that each marker
// is ~32 px wide and packed into one mosaic, searched with a single
// detectMarkers call: per-call overhead (allocation, thread start-up) would
// otherwise dominate for dozens of small regions.
std::vector<DetectedMarker> MarkerDetector::tracked_search(const cv::Mat& gray) {
  const cv::Rect image_rect(0, 0, gray.cols, gray.rows);
  struct Tile {
    cv::Rect source;  // in the frame
    cv::Rect placed;  // in the mosaic
    double scale;
  };
  std::vector<Tile> tiles;
  const int gap = 6, row_width = 1024;
  int x = gap, y = gap, row_height = 0;
  double smallest = 1e9;  // the smallest marker side in the mosaic, px
  for (const auto& m : previous_) {
    const double side = side_px(m);
    const double grow = settings_.roi_margin * side + 4;
    const cv::Rect2d b = bounds(m);
    cv::Rect r(
        cv::Point(int(std::floor(b.x - grow)), int(std::floor(b.y - grow))),
        cv::Point(int(std::ceil(b.x + b.width + grow)), int(std::ceil(b.y + b.height + grow))));
    r &= image_rect;
    if (r.area() <= 0) continue;
    const double scale = std::min(1.0, kTrackedSidePx / std::max(1.0, side));
    smallest = std::min(smallest, side * scale);
    const cv::Size size(std::max(1, int(std::lround(r.width * scale))),
                        std::max(1, int(std::lround(r.height * scale))));
    if (x + size.width + gap > row_width && x > gap) x = gap, y += row_height + gap, row_height = 0;
    tiles.push_back({r, cv::Rect(cv::Point(x, y), size), scale});
    x += size.width + gap;
    row_height = std::max(row_height, size.height);
  }
  if (tiles.empty()) return {};
  int width = 0;
  for (const auto& t : tiles) width = std::max(width, t.placed.x + t.placed.width + gap);
  cv::Mat mosaic(y + row_height + gap, width, CV_8UC1, cv::Scalar(128));
  for (const auto& t : tiles) {
    cv::Mat dst = mosaic(t.placed);
    if (t.scale < 1.0)
      cv::resize(gray(t.source), dst, t.placed.size(), 0, 0, cv::INTER_AREA);
    else
      gray(t.source).copyTo(dst);
  }
  // The perimeter gate follows the smallest marker expected (it may have
  // shrunk a little since the last frame), not the mosaic's size.
  auto params = cv::makePtr<cv::aruco::DetectorParameters>(*roi_params_);
  params->minMarkerPerimeterRate = 0.6 * 4 * smallest / std::max(mosaic.cols, mosaic.rows);
  std::vector<DetectedMarker> found;
  for (auto m : detect_in(mosaic, params)) {
    const cv::Point2f c = (m.corners[0] + m.corners[2]) * 0.5f;
    const auto tile = std::find_if(tiles.begin(), tiles.end(),
                                   [&](const Tile& t) { return t.placed.contains(c); });
    if (tile == tiles.end()) continue;
    const cv::Point2f offset(float(tile->source.x), float(tile->source.y));
    for (auto& p : m.corners)
      p = unscale(p - cv::Point2f(float(tile->placed.x), float(tile->placed.y)), tile->scale,
                  offset);
    // Neighbouring regions may both see one marker; keep it once.
    const bool duplicate = std::any_of(found.begin(), found.end(), [&](const DetectedMarker& f) {
      return f.id == m.id && cv::norm(f.corners[0] - m.corners[0]) < 3;
    });
    if (!duplicate) found.push_back(m);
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
