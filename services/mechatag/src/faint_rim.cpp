#include "faint_rim.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include <opencv2/imgproc.hpp>

#include "sampling.hpp"

namespace raf::mechatag::detail {

namespace {

// The gradient's smoothing, px: about the blur of a rendered or lensed rim,
// so that the derivative is the edge's matched filter.
constexpr double kGradientSigma = 1.5;

// The pixels within `reach` of `c` on each axis.
cv::Rect square_round(cv::Point2d c, double reach) {
  return cv::Rect(cv::Point(static_cast<int>(c.x - reach), static_cast<int>(c.y - reach)),
                  cv::Point(static_cast<int>(c.x + reach) + 1, static_cast<int>(c.y + reach) + 1));
}

// The predicted rim as rays: each one's point relative to the centre and
// its outward normal, and its sector.
struct RimRays {
  EllipseParams shape;  // the predicted rim
  std::vector<cv::Point2d> at, normal;
  std::vector<int> sector;
  std::vector<double> sector_arc_px;
};

RimRays rim_rays(const EllipseParams& e, int sectors) {
  RimRays r;
  r.shape = e;
  const int n = std::clamp(static_cast<int>(e.perimeter()), 64, 2048);
  EllipseParams at_origin = e;
  at_origin.center = {0, 0};
  r.sector_arc_px.assign(sectors, 0.0);
  for (int i = 0; i < n; ++i) {
    const double t = 2 * CV_PI * i / n;
    r.at.push_back(at_origin.at(t));
    r.normal.push_back(at_origin.normal_at(t));
    r.sector.push_back(i * sectors / n);
  }
  for (int i = 0; i < n; ++i) r.sector_arc_px[r.sector[i]] += cv::norm(r.at[(i + 1) % n] - r.at[i]);
  return r;
}

// The image's gradient round the hole, smoothed, and its noise (the spread
// of one component in `noise_box`: edges are a small share of the pixels).
struct Gradient {
  cv::Mat gx, gy;
  cv::Point2d origin;
  double noise = 1;
};

Gradient gradient_round(const cv::Mat& gray, const cv::Rect& box, const cv::Rect& noise_box) {
  Gradient g;
  cv::Mat roi, smooth;
  gray(box).convertTo(roi, CV_32F);
  cv::GaussianBlur(roi, smooth, cv::Size(0, 0), kGradientSigma);
  cv::Sobel(smooth, g.gx, CV_32F, 1, 0, 3, 1.0 / 8);
  cv::Sobel(smooth, g.gy, CV_32F, 0, 1, 3, 1.0 / 8);
  g.origin = cv::Point2d(box.x, box.y);
  cv::Mat magnitude = cv::abs(g.gx((noise_box & box) - box.tl()));
  std::vector<float> v(magnitude.begin<float>(), magnitude.end<float>());
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  // At least the quantisation's half a grey level (a clean render has none).
  const double floor = 0.5 / std::sqrt(8 * CV_PI * std::pow(kGradientSigma, 4));
  g.noise = std::max(floor, 1.4826 * v[v.size() / 2]);
  return g;
}

// The edge across the rim at `offset` px outside it, per sector (mean over
// its rays), for the rim at centre `c` and scale `s`.
std::vector<double> sector_edges(const Gradient& g, const RimRays& rays, cv::Point2d c, double s,
                                 double offset, int sectors, std::size_t every = 1) {
  std::vector<double> sum(sectors, 0.0);
  std::vector<int> count(sectors, 0);
  for (std::size_t i = 0; i < rays.at.size(); i += every) {
    const cv::Point2d q = c + s * rays.at[i] + offset * rays.normal[i] - g.origin;
    sum[rays.sector[i]] +=
        sample_at(g.gx, q.x, q.y) * rays.normal[i].x + sample_at(g.gy, q.x, q.y) * rays.normal[i].y;
    ++count[rays.sector[i]];
  }
  for (int k = 0; k < sectors; ++k) sum[k] = count[k] ? sum[k] / count[k] : 0;
  return sum;
}

double strength(const std::vector<double>& edges) {
  double s = 0;
  for (const double e : edges) s += e * e;
  return s;
}

// The predicted rim's centre and scale where the edge along it is strongest.
struct Placement {
  cv::Point2d centre;
  double scale = 1;
};

// Over a grid of centres at the predicted size (every other ray: the
// gradient is smooth over more than that); then the size and the centre
// together (at a wrong size the best centre leans to the rim's stronger
// side), climbing on a half-pixel grid and 2 % of size until the best stays
// inside its window; then every ray, a quarter pixel and 1 % round that, and
// a parabola on each axis. Nothing when the optimum is at the search's
// limits: the predicted shape is not the rim's (an anchor's rim seen in
// part), or no rim is near.
std::optional<Placement> strongest_placement(const Gradient& g, const RimRays& rays,
                                             const EllipseParams& predicted,
                                             const FaintRimParams& params) {
  const int sectors = params.sectors;
  Placement best_at{predicted.center, 1};
  double best = -1;
  auto consider = [&](cv::Point2d c, double s, std::size_t every) {
    const double v = strength(sector_edges(g, rays, c, s, 0, sectors, every));
    if (v > best) best = v, best_at = {c, s};
  };
  for (double dy = -params.search_px; dy <= params.search_px; dy += 1)
    for (double dx = -params.search_px; dx <= params.search_px; dx += 1)
      consider(predicted.center + cv::Point2d(dx, dy), 1, 2);
  for (int climb = 0; climb < 6; ++climb) {
    const cv::Point2d from = best_at.centre;
    for (double ds = -params.max_scale_change; ds <= params.max_scale_change + 1e-9; ds += 0.02)
      for (double dy = -1; dy <= 1; dy += 0.5)
        for (double dx = -1; dx <= 1; dx += 0.5) consider(from + cv::Point2d(dx, dy), 1 + ds, 2);
    const cv::Point2d moved = best_at.centre - from;
    if (std::max(std::abs(moved.x), std::abs(moved.y)) < 0.99) break;
  }
  const Placement half_pixel = best_at;
  best = -1;
  for (double ds = -0.01; ds <= 0.01 + 1e-9; ds += 0.01)
    for (double dy = -0.25; dy <= 0.25; dy += 0.25)
      for (double dx = -0.25; dx <= 0.25; dx += 0.25)
        consider(half_pixel.centre + cv::Point2d(dx, dy), half_pixel.scale + ds, 1);
  auto along = [&](cv::Point2d step) {
    const double a =
        strength(sector_edges(g, rays, best_at.centre - step, best_at.scale, 0, sectors));
    const double c =
        strength(sector_edges(g, rays, best_at.centre + step, best_at.scale, 0, sectors));
    const double denom = a - 2 * best + c;
    return denom < 0 ? std::clamp((a - c) / (2 * denom), -0.5, 0.5) : 0.0;
  };
  best_at.centre += 0.25 * cv::Point2d(along({0.25, 0}), along({0, 0.25}));
  const cv::Point2d moved = best_at.centre - predicted.center;
  if (std::abs(best_at.scale - 1) > params.max_scale_change - 0.005 ||
      std::max(std::abs(moved.x), std::abs(moved.y)) > params.search_px)
    return std::nullopt;
  return best_at;
}

// The sectors' mean edges over their noise, squared and summed.
double chi_square(const std::vector<double>& edges, const std::vector<double>& se) {
  double chi2 = 0;
  for (std::size_t k = 0; k < edges.size(); ++k) chi2 += (edges[k] / se[k]) * (edges[k] / se[k]);
  return chi2;
}

// The strongest edge outside the placed rim against its own (FaintRimFigures):
// the same chi-square on rims concentric with it, every half pixel outward.
double outer_edge_ratio(const Gradient& g, const RimRays& rays, const Placement& at,
                        const std::vector<double>& se, double rim_chi2) {
  const double sectors = static_cast<double>(se.size());
  if (rim_chi2 <= sectors) return std::numeric_limits<double>::infinity();
  double outer_excess = 0;
  const double reach = outer_edge_reach_px(rays.shape) * at.scale;
  for (double offset = kOuterEdgeFrom; offset <= reach + 1e-9; offset += 0.5) {
    const std::vector<double> outside =
        sector_edges(g, rays, at.centre, at.scale, offset, static_cast<int>(se.size()));
    outer_excess = std::max(outer_excess, chi_square(outside, se) - sectors);
  }
  return std::sqrt(outer_excess / (rim_chi2 - sectors));
}

// The edge's significance, spread and outer edge at the placement (into
// `out`); each sector's mean edge and its noise: the smoothed gradient's,
// over the arc's independent stretches (the smoothing's correlation length
// along the rim).
void edge_statistics(const Gradient& g, const RimRays& rays, const Placement& at, int sectors,
                     FaintRim& out, std::vector<double>& edges, std::vector<double>& se) {
  const double correlation_px = 2 * std::sqrt(CV_PI) * kGradientSigma;
  edges = sector_edges(g, rays, at.centre, at.scale, 0, sectors);
  se.assign(sectors, 0.0);
  for (int k = 0; k < sectors; ++k)
    se[k] = g.noise / std::sqrt(std::max(1.0, at.scale * rays.sector_arc_px[k] / correlation_px));
  const double chi2 = chi_square(edges, se);
  out.figures.significance = (chi2 - sectors) / std::sqrt(2.0 * sectors);
  out.figures.outer_edge_ratio = outer_edge_ratio(g, rays, at, se, chi2);
  // How many sectors the edge is spread over (the participation ratio of
  // their shares of the chi-square): an arc of another edge crossing the
  // circle (a plate's border) is strong on a few.
  double sum_sq = 0;
  for (int k = 0; k < sectors; ++k) sum_sq += std::pow(edges[k] / se[k], 4);
  out.figures.spread = sum_sq > 0 ? chi2 * chi2 / sum_sq / sectors : 0;
}

struct SectorEdge {
  int sector = 0;
  double offset_px = 0;  // of its own edge, outward from the placed rim
};

// Each significant sector's own edge (3 noise sigmas): the peak of its mean
// profile across the rim, within 3 px.
std::vector<SectorEdge> own_edges(const Gradient& g, const RimRays& rays, const Placement& at,
                                  const std::vector<double>& edges, const std::vector<double>& se) {
  constexpr double kStep = 0.25;
  constexpr int kHalf = 12;
  const int sectors = static_cast<int>(edges.size());
  std::vector<std::vector<double>> profile(2 * kHalf + 1);
  for (int j = -kHalf; j <= kHalf; ++j)
    profile[j + kHalf] = sector_edges(g, rays, at.centre, at.scale, j * kStep, sectors);
  std::vector<SectorEdge> out;
  for (int k = 0; k < sectors; ++k) {
    if (std::abs(edges[k]) < 3 * se[k]) continue;
    const double sign = edges[k] > 0 ? 1 : -1;
    int peak = kHalf;
    for (int j = 1; j < 2 * kHalf; ++j)
      if (sign * profile[j][k] > sign * profile[peak][k]) peak = j;
    if (peak == 0 || peak == 2 * kHalf) continue;
    const double a = sign * profile[peak - 1][k], b = sign * profile[peak][k],
                 c = sign * profile[peak + 1][k];
    const double denom = a - 2 * b + c;
    const double sub = denom < 0 ? std::clamp((a - c) / (2 * denom), -0.5, 0.5) : 0.0;
    out.push_back({k, (peak - kHalf + sub) * kStep});
  }
  return out;
}

// The middle ray of a sector.
int middle_ray(const RimRays& rays, int sector, int sectors) {
  const int n = static_cast<int>(rays.at.size());
  return std::min(n - 1, static_cast<int>((sector + 0.5) * n / sectors));
}

// The centre's standard error from the sectors' own edges, each along its
// sector's middle normal (centre_sigma_from_offsets).
double centre_sigma(const RimRays& rays, const std::vector<SectorEdge>& own, int sectors) {
  std::vector<cv::Point2d> normals;
  std::vector<double> offsets;
  for (const SectorEdge& e : own) {
    normals.push_back(rays.normal[middle_ray(rays, e.sector, sectors)]);
    offsets.push_back(e.offset_px);
  }
  return centre_sigma_from_offsets(normals, offsets);
}

}  // namespace

std::optional<FaintRim> faint_rim_near(const cv::Mat& gray, const EllipseParams& predicted,
                                       const FaintRimParams& params) {
  const int sectors = params.sectors;
  // A shape that is no ellipse, or one larger than the image, holds no rim
  // (and its box would overflow an int).
  const double extent = std::max(gray.cols, gray.rows);
  if (!(predicted.a > 1 && predicted.b > 1 && predicted.a < extent && predicted.b < extent) ||
      !std::isfinite(predicted.center.x) || !std::isfinite(predicted.center.y) ||
      std::abs(predicted.center.x) > 4 * extent || std::abs(predicted.center.y) > 4 * extent ||
      sectors < 4 || gray.type() != CV_8UC1)
    return std::nullopt;
  // The search's reach (where the noise is measured) and the outer edge's
  // (the gradient's support).
  const double search_reach =
      std::max(predicted.a, predicted.b) * (1 + params.max_scale_change) + params.search_px + 8;
  const double reach =
      search_reach + outer_edge_reach_px(predicted) * (1 + params.max_scale_change);
  const cv::Rect box = square_round(predicted.center, reach) & cv::Rect(0, 0, gray.cols, gray.rows);
  if (box.width < 2 * reach || box.height < 2 * reach) return std::nullopt;  // at the border
  const Gradient g = gradient_round(gray, box, square_round(predicted.center, search_reach));
  const RimRays rays = rim_rays(predicted, sectors);
  const auto at = strongest_placement(g, rays, predicted, params);
  if (!at) return std::nullopt;

  FaintRim out;
  out.ellipse = predicted;
  out.ellipse.center = at->centre;
  out.ellipse.a *= at->scale;
  out.ellipse.b *= at->scale;
  std::vector<double> edges, se;
  edge_statistics(g, rays, *at, sectors, out, edges, se);
  const std::vector<SectorEdge> own = own_edges(g, rays, *at, edges, se);
  out.sector_share = static_cast<double>(own.size()) / sectors;
  if (own.empty()) return out;
  double mean = 0;
  for (const SectorEdge& e : own) mean += e.offset_px;
  mean /= static_cast<double>(own.size());
  double ss = 0;
  for (const SectorEdge& e : own) ss += (e.offset_px - mean) * (e.offset_px - mean);
  out.rms_px = std::sqrt(ss / static_cast<double>(own.size()));
  out.figures.centre_sigma_px = centre_sigma(rays, own, sectors);
  return out;
}

}  // namespace raf::mechatag::detail
