// Choosing calibration views from a live source: a frame becomes a view
// when the board is found, sharp, has been still for a few frames (a
// hand-held board in motion smears its corners) and adds something the
// views taken so far lack: image cells not yet covered, or a new tilt.
#pragma once

#include <opencv2/core.hpp>
#include <optional>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "raf/camera/calibration.hpp"

namespace raf::camera {

struct ViewSelectionSettings {
  int still_frames = 3;                // found in this many consecutive frames...
  double still_px = 1.0;               // ...with no corner moving more than this between two
  double max_edge_width_px = 6.0;      // sharpness: the board's black/white edges at most this wide
  int grid_cols = 16, grid_rows = 12;  // coverage cells over the image
  int min_new_cells = 4;               // a view adds this many cells...
  double tilt_bin_deg = 15;            // ...or a tilt (about x, about y) in a new bin of this size
};

struct ViewVerdict {
  bool accepted = false;
  std::string reason;  // why not, or what it added
  int new_cells = 0;
  bool new_tilt = false;
  double edge_width_px = 0;
  bool tilt_known = true;  // false: no pose from the corners (collinear), tilt 0/0 and unused
  double tilt_x_deg = 0, tilt_y_deg = 0;  // the board's normal about x and y, roughly
};

// Edge width of the board in px: the image's contrast over its steepest
// gradients in the board's bounding box, the wider of x and y (about 2 for
// a sharp step edge, larger with defocus or motion blur).
double board_edge_width_px(const cv::Mat& gray, const std::vector<cv::Point2f>& corners);

class ViewSelector {
 public:
  ViewSelector(cv::Size image_size, ViewSelectionSettings settings);

  // A frame without the board: stillness starts again.
  void board_lost() { still_run_ = 0, last_corners_.clear(); }
  // A frame where the board was found; gray is that frame.
  ViewVerdict offer(const cv::Mat& gray, const CalibrationView& view);

  double coverage() const {
    return double(covered_.size()) / double(settings_.grid_cols * settings_.grid_rows);
  }
  int accepted() const { return accepted_; }

 private:
  bool still(const std::vector<cv::Point2f>& corners);
  std::set<int> cells_of(const std::vector<cv::Point2f>& corners) const;
  // The board's tilt about x and y in degrees (a rough pose is enough);
  // nullopt when the corners give no finite pose.
  std::optional<std::pair<double, double>> tilt_deg(const CalibrationView& view) const;

  cv::Size size_;
  ViewSelectionSettings settings_;
  std::vector<cv::Point2f> last_corners_;
  int still_run_ = 0;
  std::set<int> covered_;
  std::set<std::pair<int, int>> tilts_;
  int accepted_ = 0;
};

}  // namespace raf::camera
