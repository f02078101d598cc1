#include "raf/camera/change_detector.hpp"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>

namespace raf::camera {

namespace {

// The frame's gain against the background: the median ratio over cells
// bright enough to measure it. A median, so that a robot or a part moving
// over a third of the image does not move it.
double median_gain(const cv::Mat& grid, const cv::Mat& background) {
  std::vector<float> ratios;
  ratios.reserve(grid.total());
  for (int y = 0; y < grid.rows; ++y) {
    const float* g = grid.ptr<float>(y);
    const float* b = background.ptr<float>(y);
    for (int x = 0; x < grid.cols; ++x)
      if (b[x] > 20) ratios.push_back(g[x] / b[x]);
  }
  if (ratios.empty()) return 1.0;
  auto mid = ratios.begin() + std::ptrdiff_t(ratios.size() / 2);
  std::nth_element(ratios.begin(), mid, ratios.end());
  return *mid;
}

}  // namespace

void ChangeDetector::reset() {
  background_.release();
  previous_.release();
  searched_.release();
  frame_size_ = {};
  t_last_ns_ = 0;
}

Changes ChangeDetector::update(const cv::Mat& gray, std::int64_t t_ns) {
  // An exact integer factor: OpenCV's fast box average (a fractional one
  // costs ten times more); the few columns and rows left over are ignored.
  // A large factor is slow too (13 on an 8 MP frame: ~13 ms), so the frame
  // is first halved (2 x 2 means, vectorised) while the factor would be 8
  // or more: cells of 14 px instead of 13 there.
  int halvings = 0;
  int factor = std::max(1, int(std::ceil(double(gray.cols) / settings_.grid_width)));
  while (factor >= 8) {
    ++halvings;
    factor = std::max(1, int(std::ceil(double(gray.cols >> halvings) / settings_.grid_width)));
  }
  const int cell = factor << halvings;
  factor_ = cell;
  const cv::Size grid_size(std::max(1, gray.cols / cell), std::max(1, gray.rows / cell));
  cv::Mat src = gray(cv::Rect(0, 0, std::min(gray.cols, grid_size.width * cell),
                              std::min(gray.rows, grid_size.height * cell)));
  for (int h = 0; h < halvings; ++h) {
    cv::Mat half;
    cv::resize(src, half, cv::Size(src.cols / 2, src.rows / 2), 0, 0, cv::INTER_AREA);
    src = half;
  }
  cv::Mat small, grid;
  cv::resize(src, small, grid_size, 0, 0, cv::INTER_AREA);
  small.convertTo(grid, CV_32F);

  Changes out;
  if (background_.empty() || gray.size() != frame_size_ || t_ns < t_last_ns_) {
    background_ = grid.clone();
    previous_ = grid.clone();
    searched_ = grid.clone();
    frame_size_ = gray.size();
    t_last_ns_ = t_ns;
    out.first = true;
    out.changed_fraction = 1;
    return out;
  }
  const double gain = median_gain(grid, background_);
  cv::Mat from_background, from_previous, changed;
  cv::absdiff(grid, background_ * gain, from_background);
  cv::absdiff(grid, previous_, from_previous);
  cv::threshold(cv::max(from_background, from_previous), changed, settings_.threshold, 255,
                cv::THRESH_BINARY);
  changed.convertTo(changed, CV_8U);
  out.changed_fraction = double(cv::countNonZero(changed)) / double(changed.total());
  if (out.camera_moved(settings_)) {
    // A new view: it is the background from now on (the caller searches
    // the whole frame), not "changed" for the seconds it would take to fade in.
    background_ = grid.clone();
    previous_ = grid;
    t_last_ns_ = t_ns;
    return out;
  }

  // To search: the cells that differ from when they were last searched
  // (with the frame's gain against them divided out). One cell of growth
  // joins the cells of one object and covers a marker edge that changed by
  // less than the threshold.
  cv::Mat from_searched, pending;
  cv::absdiff(grid, searched_ * median_gain(grid, searched_), from_searched);
  cv::threshold(from_searched, pending, settings_.threshold, 255, cv::THRESH_BINARY);
  pending.convertTo(pending, CV_8U);
  cv::Mat grown, labels, stats, centroids;
  cv::dilate(settings_.since_searched ? pending : changed, grown, cv::Mat());
  const int n = cv::connectedComponentsWithStats(grown, labels, stats, centroids, 8, CV_32S);
  const double sx = cell, sy = cell;
  const cv::Rect frame(0, 0, gray.cols, gray.rows);
  for (int i = 1; i < n; ++i) {
    const cv::Rect cells(stats.at<int>(i, cv::CC_STAT_LEFT), stats.at<int>(i, cv::CC_STAT_TOP),
                         stats.at<int>(i, cv::CC_STAT_WIDTH), stats.at<int>(i, cv::CC_STAT_HEIGHT));
    const cv::Rect px(cv::Point(int(std::floor(cells.x * sx)), int(std::floor(cells.y * sy))),
                      cv::Point(int(std::ceil((cells.x + cells.width) * sx)),
                                int(std::ceil((cells.y + cells.height) * sy))));
    out.regions.push_back(px & frame);
  }

  // Capture time, not frames: the same background at 2 fps and at 30 fps.
  // Cells that did not change since the previous frame follow faster: where
  // a robot was and has gone, the floor is the background again within a
  // second instead of leaving a trail to search; what moves keeps the slow
  // rate, so that a slowly moving thing still stands out.
  const double dt_s = double(t_ns - t_last_ns_) * 1e-9;
  const auto rate = [&](double tau_s) {
    return std::clamp(1.0 - std::exp(-dt_s / std::max(1e-3, tau_s)), 0.0, 1.0);
  };
  cv::Mat still;
  cv::threshold(from_previous, still, settings_.threshold, 255, cv::THRESH_BINARY_INV);
  still.convertTo(still, CV_8U);
  cv::accumulateWeighted(grid, background_, rate(settings_.background_time_constant_s));
  cv::accumulateWeighted(grid, background_, rate(settings_.settled_time_constant_s), still);
  previous_ = grid;
  t_last_ns_ = t_ns;
  return out;
}

void ChangeDetector::mark_searched(const std::vector<cv::Rect>& areas, int margin) {
  if (searched_.empty()) return;
  const cv::Rect grid(0, 0, searched_.cols, searched_.rows);
  for (const auto& a : areas) {
    // Whole cells only.
    const int x0 = (a.x + margin + factor_ - 1) / factor_,
              y0 = (a.y + margin + factor_ - 1) / factor_;
    const int x1 = (a.x + a.width - margin) / factor_, y1 = (a.y + a.height - margin) / factor_;
    if (x1 <= x0 || y1 <= y0) continue;
    const cv::Rect cells = cv::Rect(x0, y0, x1 - x0, y1 - y0) & grid;
    if (cells.area() > 0) previous_(cells).copyTo(searched_(cells));
  }
}

void ChangeDetector::mark_all_searched() {
  if (!previous_.empty()) searched_ = previous_.clone();
}

}  // namespace raf::camera
