#pragma once
// A faint hole's rim from its whole circumference at once (internal to the
// detector): where a rim's edge is too faint for any ray to find it (a few
// grey levels under a noise sigma of ten), the edge along all of the rim
// together still stands well above the noise. Used for the partner of a hole
// whose rim was found, with the shape that rim predicts.

#include <limits>
#include <optional>

#include <opencv2/core.hpp>

#include "raf/mechatag/ellipse.hpp"

namespace raf::mechatag::detail {

struct FaintRim {
  EllipseParams ellipse;  // the predicted shape where the edge along it is strongest
  // The edge along the rim against the noise: the excess of the sectors'
  // chi-square (their mean edge over its noise, squared and summed) over its
  // expectation without an edge, in its own standard deviations.
  double significance = 0;
  double spread = 0;        // share of the sectors the edge is spread over (1: evenly)
  double sector_share = 0;  // share of the sectors whose own edge is significant
  double rms_px = 0;        // those sectors' edges about the ellipse (their mean removed)
  // The centre's standard error from those sectors' edges (larger axis), px;
  // infinite with fewer than four.
  double centre_sigma_px = std::numeric_limits<double>::infinity();
  // The strongest edge from 3 px to max(11 px, a quarter of the radius)
  // outside the rim against the rim's own, both along the whole rim (the
  // square root of their chi-square excesses): the detector's outermost-edge
  // check, which for a faint rim cannot be taken sector by sector (each
  // sector's edge is at the noise).
  double outer_edge_ratio = 0;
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
