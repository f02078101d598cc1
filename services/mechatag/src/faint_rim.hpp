#pragma once
// A faint hole's rim from its whole circumference at once (internal to the
// detector): where a rim's edge is too faint for any ray to find it (a few
// grey levels under a noise sigma of ten), the edge along all of the rim
// together still stands well above the noise. Used for the partner of a hole
// whose rim was found, with the shape that rim predicts.

#include <algorithm>
#include <optional>

#include <opencv2/core.hpp>

#include "raf/mechatag/detector.hpp"
#include "raf/mechatag/ellipse.hpp"

namespace raf::mechatag::detail {

// Where an edge outside a rim is looked for, px, by the outermost-edge check
// (the detector's sector by sector, a faint rim's along the whole rim): from
// kOuterEdgeFrom to max(11 px, a quarter of the rim's minor radius).
constexpr double kOuterEdgeFrom = 3;
inline double outer_edge_reach_px(const EllipseParams& e) {
  return std::max(11.0, std::min(e.a, e.b) / 4);
}

struct FaintRim {
  EllipseParams ellipse;    // the predicted shape where the edge along it is strongest
  FaintRimFigures figures;  // what the detector checks (detector.hpp)
  double sector_share = 0;  // share of the sectors whose own edge is significant
  double rms_px = 0;        // those sectors' edges about the ellipse (their mean removed)
};

struct FaintRimParams {
  double search_px = 8;            // how far from the predicted centre the search goes
  double max_scale_change = 0.04;  // of the predicted size
  int sectors = 24;
};

// The rim of the shape `predicted` (a partner's, from its found hole) near
// its centre in `gray` (8-bit), or nothing when the image does not hold it
// (too near its border) or the strongest edge is at the search's limits (in
// size or place: the shape is not the rim's, or no rim is near).
std::optional<FaintRim> faint_rim_near(const cv::Mat& gray, const EllipseParams& predicted,
                                       const FaintRimParams& params);

}  // namespace raf::mechatag::detail
