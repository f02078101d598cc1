// The MechaTag detector: the paper's closed loop (threshold, median, Canny,
// innermost contours, convex hull, area and circularity, the first feedback,
// the marker-dependent spatial filter, the restricted evaluation, the second
// feedback) on a reduced image, then ours at full resolution: sub-pixel rim
// points, a robust ellipse fit, perspective-correct centres and the 6-DoF
// pose when the intrinsics are known, a confidence. Pure: no I/O.
#pragma once

#include <atomic>
#include <limits>
#include <memory>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <vector>

#include "raf/intrinsics_cv.hpp"
#include "raf/mechatag/config.hpp"
#include "raf/mechatag/ellipse.hpp"
#include "raf/mechatag/pose.hpp"
#include "raf/proto/mechatag.hpp"

namespace raf::mechatag {

// The configured camera, for requests that carry no intrinsics: its focal
// length, the centre of its pixel grid, no distortion.
Intrinsics default_intrinsics(const CameraDefaults& c);

struct StageTimes {
  double preprocess_ms = 0;  // pyramid (+ local contrast when used)
  double loop_ms = 0;        // the paper's closed loop
  double subpixel_ms = 0;    // rim points and ellipse fits
  double pose_ms = 0;        // pose and centre correction
  double total_ms = 0;
};

// A faint rim's figures, found from its whole circumference at once
// (config: faint_partners; services/mechatag/src/faint_rim.hpp).
struct FaintRimFigures {
  // The edge along the rim against the noise: the excess of the sectors'
  // chi-square (their mean edge over its noise, squared and summed) over its
  // expectation without an edge, in its own standard deviations.
  double significance = 0;
  double spread = 0;  // share of the sectors the edge is spread over (1: evenly)
  // The centre's standard error from the sectors with an edge of their own
  // (larger axis), px; infinite with fewer than four.
  double centre_sigma_px = std::numeric_limits<double>::infinity();
  // The strongest edge from 3 px to max(11 px, a quarter of the radius)
  // outside the rim against the rim's own, both along the whole rim (the
  // square root of their chi-square excesses): the outermost-edge check,
  // which for a faint rim cannot be taken sector by sector (each sector's
  // edge is at the noise).
  double outer_edge_ratio = 0;
};

struct HoleDetection {
  std::string role;               // "small" or "large"
  cv::Point2d center_px;          // perspective-correct when intrinsics are known
  cv::Point2d ellipse_center_px;  // the centre of the fitted image ellipse
  EllipseParams ellipse;
  double area_px = 0;
  double circularity = 0;   // 4 pi A / P^2 of the sub-pixel rim polygon
  double eccentricity = 0;  // c / a of the fitted ellipse
  double fit_rms_px = 0;
  double coverage = 0;                  // share of 5-degree sectors with rim points
  std::vector<cv::Point2d> rim_points;  // inliers, image pixels
  // The centre's standard error from its rim's sectors (the larger axis,
  // px; centre_standard_error; infinite when they cannot pin it); 0 when not
  // measured (no pose, or a faint rim, whose figures carry their own).
  double centre_sigma_px = 0;
  // A faint partner's rim, from its whole circumference at once; coverage is
  // then the share of its sectors with an edge of their own, rim_points the
  // fitted ellipse's.
  std::optional<FaintRimFigures> faint;
};

struct DetectionResult {
  bool found = false;
  std::string failure;               // why not, when not found
  std::vector<HoleDetection> holes;  // [small, large] when found
  std::optional<MarkerPoseEstimate> pose;
  std::string center_model = "ellipse";  // or "pole" (perspective-correct)
  int iterations = 0;
  int threshold = 0;            // of the successful iteration
  bool local_contrast = false;  // the CLAHE image was needed
  // Where the accepted rims came from: "contours" (the loop's pair, gradient
  // maxima round its contours), "loop rays" (the same pair, rims along rays)
  // or "circles" (circles voted on the reduced image, rims along rays).
  std::string seed;
  double confidence = 0;
  StageTimes times;
};

class Detector {
 public:
  explicit Detector(MechaTagConfig config);
  const MechaTagConfig& config() const { return config_; }

  // 8-bit grey or BGR image; intrinsics enable the centre correction and pose.
  // Thread-safe; remembers the loop's last successful threshold, tried first
  // next time (it saves iterations; the rims are refined at full resolution
  // from whichever threshold found the pair).
  DetectionResult detect(const cv::Mat& image,
                         const std::optional<Intrinsics>& intrinsics = std::nullopt) const;

 private:
  MechaTagConfig config_;
  // The last successful loop: its threshold, or -threshold - 1 for the CLAHE loop.
  std::shared_ptr<std::atomic<int>> loop_hint_;
  // The circles seeded the last found marker (the loop did not): try them first.
  std::shared_ptr<std::atomic<bool>> circles_first_;
};

proto::MechaTagResult to_proto(const DetectionResult& r);

}  // namespace raf::mechatag
