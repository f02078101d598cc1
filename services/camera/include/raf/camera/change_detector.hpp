// Where a static camera's image changed: a decimated running average of the
// frame (the background, adapting to slow changes of light) and the previous
// frame, both compared with the new one on a coarse grid, tell whether the
// camera moved. New and moved markers appear where the image changed, so
// the detector searches there in the same frame instead of waiting for a
// whole-frame search; the regions to search are the cells that differ from
// what they were when a search last covered them (against the background, a
// part put down would be searched again in every frame for seconds; against
// the previous frame alone, a slow change would never show). A search finds
// the same in the same pixels, so what was searched and has not changed
// since needs no search.
#pragma once

#include <cstdint>
#include <opencv2/core.hpp>
#include <vector>

namespace raf::camera {

struct ChangeSettings {
  // The grid: the frame box-averaged to at most this many cells across
  // (1640 px -> 7 px cells, 3280 -> 14 px): noise averages out, a marker
  // (>= 21 px) still covers several cells.
  int grid_width = 256;
  // A cell changed when it differs from the background or from the previous
  // frame by more than this many grey levels (after the frame's overall gain
  // against the background is divided out, so a slow change of exposure is
  // not a change).
  double threshold = 10;
  // The background follows the image with this time constant, in capture
  // time: something put down stays "changed" for several seconds, a slow
  // change of light is absorbed.
  double background_time_constant_s = 3.0;
  // ...and a cell that did not change since the previous frame with this
  // one (what a robot uncovered becomes background again quickly).
  double settled_time_constant_s = 0.5;
  // More than this fraction of the cells changed: the camera moved (or the
  // light switched); the caller searches the whole frame.
  double moved_fraction = 0.35;
  // The regions to search are the cells changed since a search last covered
  // them; false: the cells changed against the background or the previous
  // frame (searched again in every frame until the background absorbs them).
  bool since_searched = true;
};

struct Changes {
  bool first = false;           // no background yet (first frame, new size, time went back)
  double changed_fraction = 0;  // of the grid's cells
  // Areas in frame pixels whose cells differ from when a search last covered
  // them (connected cells, one cell grown).
  std::vector<cv::Rect> regions;
  bool camera_moved(const ChangeSettings& s) const {
    return first || changed_fraction > s.moved_fraction;
  }
};

class ChangeDetector {
 public:
  explicit ChangeDetector(ChangeSettings settings = {}) : settings_(settings) {}
  // gray: CV_8UC1 full frame; t_ns: its capture time. Updates the background.
  Changes update(const cv::Mat& gray, std::int64_t t_ns);
  // The last frame was searched in these areas (frame px), in full: the
  // cells more than `margin` px inside them (a marker near an area's edge
  // may reach out of it) now stand as searched with that frame's values.
  void mark_searched(const std::vector<cv::Rect>& areas, int margin);
  // The last frame had a whole-frame search.
  void mark_all_searched();
  void reset();
  const ChangeSettings& settings() const { return settings_; }

 private:
  ChangeSettings settings_;
  cv::Mat background_;  // CV_32F, grid size
  cv::Mat previous_;    // CV_32F, grid size
  cv::Mat searched_;    // CV_32F, grid size: each cell when a search last covered it
  int factor_ = 1;      // frame px per cell
  cv::Size frame_size_;
  std::int64_t t_last_ns_ = 0;
};

}  // namespace raf::camera
