// ArUco detection that stays fast on 8 MP frames.
//
// Plain cv::aruco::detectMarkers thresholds and traces contours over every
// pixel with three window sizes; on a 3280x2464 frame that costs seconds.
// This detector does the full search on a decimated image (the markers of
// the field are still >= ~20 px there) with one threshold window sized for
// that image, then refines the corners on the full-resolution image with
// cornerSubPix. Between full searches it only looks in regions around the
// markers of the previous frame, and falls back to a full search in the same
// frame when markers go missing (a knocked camera, an occlusion).
#pragma once

#include <array>
#include <opencv2/aruco.hpp>
#include <opencv2/core.hpp>
#include <vector>

#include "raf/camera/marker_rescue.hpp"

namespace raf::camera {

struct DetectedMarker {
  int id = 0;
  std::array<cv::Point2f, 4> corners;  // OpenCV order TL, TR, BR, BL, full-resolution px
};

struct DetectorSettings {
  // Plain mode: cv::aruco::detectMarkers with default parameters on the full
  // image (plus the sub-pixel refinement). The benchmark's baseline.
  bool plain = false;
  // Full searches run on an image at most this wide (0: never decimate).
  int full_search_max_width = 1700;
  // With tracking, a full search every this many frames (1: every frame).
  int full_search_every = 15;
  bool tracking = true;
  // A tracked region is the marker's box grown by this many marker sizes on each side.
  double roi_margin = 0.4;
  // Tracking is abandoned for the frame when fewer than this fraction of the
  // previous frame's markers are found again.
  double min_tracked_fraction = 0.9;
  bool subpixel = true;
  // Full searches read the candidates cv::aruco rejected again on the
  // full-resolution frame (MarkerRescue: small, blurred, unevenly lit markers).
  bool rescue = true;
};

class MarkerDetector {
 public:
  MarkerDetector(cv::Ptr<cv::aruco::Dictionary> dictionary, DetectorSettings settings);

  // gray: CV_8UC1 full-resolution image.
  std::vector<DetectedMarker> detect(const cv::Mat& gray);
  // Forget the tracked markers (the next frame does a full search).
  void reset();

  // What the last detect() did, for tests and the benchmark.
  bool last_was_full_search() const { return last_full_; }
  int full_searches() const { return full_searches_; }
  // Markers the full searches found only by reading rejected candidates again.
  int rescued() const { return rescued_; }

 private:
  std::vector<DetectedMarker> full_search(const cv::Mat& gray);
  std::vector<DetectedMarker> tracked_search(const cv::Mat& gray);
  // `rejected`, if given, receives the candidate quads that did not decode.
  std::vector<DetectedMarker> detect_in(const cv::Mat& image,
                                        const cv::Ptr<cv::aruco::DetectorParameters>& params,
                                        std::vector<Quad>* rejected = nullptr) const;
  void add_rescued(const cv::Mat& gray, const std::vector<Quad>& rejected,
                   std::vector<DetectedMarker>& found);
  void refine_corners(const cv::Mat& gray, std::vector<DetectedMarker>& markers) const;

  cv::Ptr<cv::aruco::Dictionary> dictionary_;
  DetectorSettings settings_;
  cv::Ptr<cv::aruco::DetectorParameters> plain_params_;
  cv::Ptr<cv::aruco::DetectorParameters> full_params_;
  cv::Ptr<cv::aruco::DetectorParameters> roi_params_;
  MarkerRescue rescue_;
  std::vector<DetectedMarker> previous_;
  int frames_since_full_ = 0;
  bool last_full_ = false;
  int full_searches_ = 0;
  int rescued_ = 0;
};

}  // namespace raf::camera
