#include "raf/mechatag/detector.hpp"

#include <algorithm>
#include <array>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include "faint_rim.hpp"
#include "sampling.hpp"

namespace raf::mechatag {

namespace {

using Clock = std::chrono::steady_clock;

double ms_since(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

// One innermost contour of the loop, with the paper's features (areas in
// full-resolution pixels).
struct Blob {
  std::vector<cv::Point> contour;  // coarse image
  cv::Point2d center;              // full resolution
  double area = 0;                 // of the convex hull
  double circularity = 0;          // 4 pi A / P^2 of the hull
  double convexity = 0;            // contour area / hull area
  double shape_error = 0;          // |P^2/A / expected - 1|
};

struct Pair {
  Blob small, large;
  double score = 0;
};

// The paper's median filter on the binary image: the median of k x k values
// that are 0 or 255 is their majority, i.e. a box mean above 127 (exactly the
// same result as cv::medianBlur, borders replicated alike, at a fraction of
// its cost: the median was two thirds of a detection's instructions).
void binary_median(cv::Mat& binary, int ksize) {
  cv::blur(binary, binary, cv::Size(ksize, ksize), cv::Point(-1, -1), cv::BORDER_REPLICATE);
  cv::threshold(binary, binary, 127, 255, cv::THRESH_BINARY);
}

std::vector<Blob> innermost_blobs(const cv::Mat& coarse, int threshold, double scale,
                                  const DetectorParams& p) {
  cv::Mat binary, edges;
  cv::threshold(coarse, binary, threshold, 255, cv::THRESH_BINARY);
  if (p.median_ksize >= 3) binary_median(binary, p.median_ksize);
  cv::Canny(binary, edges, p.canny_low, p.canny_high);
  std::vector<std::vector<cv::Point>> contours;
  std::vector<cv::Vec4i> hierarchy;
  cv::findContours(edges, contours, hierarchy, cv::RETR_TREE, cv::CHAIN_APPROX_NONE);
  const double min_coarse_area = p.min_area_px / (scale * scale);
  std::vector<Blob> out;
  for (std::size_t i = 0; i < contours.size(); ++i) {
    // Innermost: no child of a size that could matter (specks are ignored).
    bool has_child = false;
    for (int c = hierarchy[i][2]; c >= 0; c = hierarchy[c][0])
      if (std::abs(cv::contourArea(contours[c])) >= min_coarse_area) has_child = true;
    if (has_child || contours[i].size() < 8) continue;
    std::vector<cv::Point> hull;
    cv::convexHull(contours[i], hull);
    const double hull_area = cv::contourArea(hull);
    const double perimeter = cv::arcLength(hull, true);
    if (hull_area <= 0 || perimeter <= 0) continue;
    Blob b;
    b.area = hull_area * scale * scale;
    b.circularity = 4 * CV_PI * hull_area / (perimeter * perimeter);
    if (b.area < p.min_area_px || b.area > p.max_area_px || b.circularity < p.min_circularity)
      continue;
    b.convexity = std::abs(cv::contourArea(contours[i])) / hull_area;
    b.shape_error = std::abs(perimeter * perimeter / hull_area / (4 * CV_PI) - 1);
    const cv::Moments m = cv::moments(hull);
    b.center = {m.m10 / m.m00 * scale, m.m01 / m.m00 * scale};
    b.contour = std::move(contours[i]);
    out.push_back(std::move(b));
  }
  return out;
}

bool passes_restricted_evaluation(const Blob& b, const DetectorParams& p) {
  return b.circularity >= p.min_circularity && b.convexity >= p.min_convexity &&
         b.shape_error <= p.max_shape_factor_error;
}

// The marker-dependent spatial filter around a seed taken as the large hole,
// then the restricted evaluation of what lies inside it.
std::optional<Pair> evaluate_around(const Blob& seed, const std::vector<Blob>& blobs,
                                    const MarkerSpec& marker, const DetectorParams& p) {
  if (!passes_restricted_evaluation(seed, p)) return std::nullopt;
  const double ratio = marker.large().diameter_mm / marker.small().diameter_mm;
  const double r_seed = std::sqrt(seed.area / CV_PI);
  const double expected_distance = r_seed * 2 * marker.spacing_mm / marker.large().diameter_mm;
  const double roi_radius = p.roi_margin * (expected_distance + r_seed / ratio);
  const double expected_area = seed.area / (ratio * ratio);
  std::optional<Pair> best;
  for (const auto& b : blobs) {
    if (&b == &seed) continue;
    const double d = cv::norm(b.center - seed.center);
    if (d > roi_radius || !passes_restricted_evaluation(b, p)) continue;
    const double area_error = std::abs(b.area / expected_area - 1);
    const double spacing_error = std::abs(d / expected_distance - 1);
    if (area_error > p.area_ratio_tolerance || spacing_error > p.spacing_tolerance) continue;
    const double score = area_error + spacing_error + b.shape_error + seed.shape_error;
    if (!best || score < best->score) best = Pair{b, seed, score};
  }
  return best;
}

std::optional<Pair> find_pair(const std::vector<Blob>& blobs, const MarkerSpec& marker,
                              const DetectorParams& p) {
  std::vector<const Blob*> by_area;
  for (const auto& b : blobs) by_area.push_back(&b);
  std::sort(by_area.begin(), by_area.end(), [](auto* a, auto* b) { return a->area > b->area; });
  // The paper takes the largest contour; a few more seeds survive a large
  // round blob elsewhere in the scene.
  for (std::size_t i = 0; i < by_area.size() && i < 4; ++i)
    if (auto pair = evaluate_around(*by_area[i], blobs, marker, p)) return pair;
  return std::nullopt;
}

struct LoopOutcome {
  std::optional<Pair> pair;
  int iterations = 0;
  int threshold = 0;
};

// The closed loop: each iteration binarises at a higher threshold when the
// previous one found no inner contour (first feedback) or no pair passed the
// restricted evaluation (second feedback).
LoopOutcome closed_loop(const cv::Mat& coarse, double scale, const MarkerSpec& marker,
                        const DetectorParams& p, int budget, int first_threshold) {
  LoopOutcome out;
  for (int t = first_threshold; t <= p.threshold_max && out.iterations < budget;
       t += p.threshold_step) {
    ++out.iterations;
    const auto blobs = innermost_blobs(coarse, t, scale, p);
    if (blobs.empty()) continue;  // first feedback
    if (auto pair = find_pair(blobs, marker, p)) {
      out.pair = pair;
      out.threshold = t;
      return out;
    }  // else: second feedback
  }
  return out;
}

constexpr int kNoLoopHint = std::numeric_limits<int>::min();

// Holes kept as anchors for the partner search: the first clean rims of
// refused pairs (the marker has two holes; each more anchor costs its
// partners' rims and poses on a frame that is likely not found).
constexpr std::size_t kMaxAnchors = 2;

// The paper's loop on the image, and on its CLAHE image when that finds
// nothing. Frames from one camera change little: the loop (plain or CLAHE)
// and threshold that succeeded last are tried first, one iteration instead of
// climbing from threshold_start (or running the whole plain loop in vain
// before CLAHE); failing that, the loops run as the paper's.
LoopOutcome run_loops(const cv::Mat& coarse, double scale, const MechaTagConfig& config,
                      std::atomic<int>& hint_store, DetectionResult& r) {
  const DetectorParams& p = config.detector;
  cv::Mat equalised;
  auto clahe = [&]() -> const cv::Mat& {
    if (equalised.empty()) {
      const auto tc = Clock::now();
      cv::createCLAHE(p.clahe_clip, cv::Size(p.clahe_tiles, p.clahe_tiles))
          ->apply(coarse, equalised);
      r.times.preprocess_ms += ms_since(tc);
    }
    return equalised;
  };
  auto remember = [&](const LoopOutcome& o, bool local) {
    if (o.pair) hint_store.store(local ? -o.threshold - 1 : o.threshold, std::memory_order_relaxed);
  };
  const int hint = hint_store.load(std::memory_order_relaxed);
  if (hint != kNoLoopHint && (hint >= 0 || p.local_contrast)) {
    const bool local = hint < 0;
    const int threshold = local ? -hint - 1 : hint;
    if (threshold >= p.threshold_start && threshold <= p.threshold_max) {
      LoopOutcome o = closed_loop(local ? clahe() : coarse, scale, config.marker, p, 1, threshold);
      r.iterations += o.iterations;
      r.local_contrast = local;
      if (o.pair) return o;
    }
  }
  LoopOutcome loop =
      closed_loop(coarse, scale, config.marker, p, p.max_iterations, p.threshold_start);
  r.iterations += loop.iterations;
  r.local_contrast = false;
  if (!loop.pair && p.local_contrast) {
    // The paper's hard case (PMMA blind holes, no light): hole and plate
    // differ by a few grey levels; local contrast equalisation separates them.
    loop = closed_loop(clahe(), scale, config.marker, p, p.max_iterations, p.threshold_start);
    r.iterations += loop.iterations;
    r.local_contrast = true;
  }
  remember(loop, r.local_contrast);
  return loop;
}

// --- sub-pixel rim ----------------------------------------------------------

struct EdgePoint {
  cv::Point2d p;
  double magnitude = 0;
  double offset = 0;  // signed distance from the current ellipse (outside > 0)
  int sector = 0;
};

struct GradientRoi {
  cv::Rect rect;
  cv::Mat gx, gy, mag;  // CV_32F, of the ROI
};

GradientRoi gradients(const cv::Mat& gray, const EllipseParams& e, double band, double sigma) {
  const double reach = e.a + band + 4;
  cv::Rect r(cv::Point(static_cast<int>(std::floor(e.center.x - reach)),
                       static_cast<int>(std::floor(e.center.y - reach))),
             cv::Point(static_cast<int>(std::ceil(e.center.x + reach)) + 1,
                       static_cast<int>(std::ceil(e.center.y + reach)) + 1));
  r &= cv::Rect(0, 0, gray.cols, gray.rows);
  GradientRoi g;
  g.rect = r;
  if (r.width < 5 || r.height < 5) return g;
  cv::Mat f;
  gray(r).convertTo(f, CV_32F);
  if (sigma > 0) cv::GaussianBlur(f, f, cv::Size(0, 0), sigma, sigma, cv::BORDER_REPLICATE);
  cv::Sobel(f, g.gx, CV_32F, 1, 0, 1, 0.5, 0, cv::BORDER_REPLICATE);
  cv::Sobel(f, g.gy, CV_32F, 0, 1, 1, 0.5, 0, cv::BORDER_REPLICATE);
  cv::magnitude(g.gx, g.gy, g.mag);
  return g;
}

// Devernay's sub-pixel edge points: local maxima of the gradient magnitude
// along the dominant axis, refined by a parabola; only those brighter outside
// (the rim's polarity) within the band around the current ellipse.
std::vector<EdgePoint> rim_candidates(const GradientRoi& g, const EllipseParams& e, double band,
                                      double min_gradient) {
  std::vector<EdgePoint> out;
  if (g.mag.empty()) return out;
  const ConicMat conic = conic_from_ellipse(e);
  for (int y = 1; y < g.mag.rows - 1; ++y) {
    for (int x = 1; x < g.mag.cols - 1; ++x) {
      const double m = g.mag.at<float>(y, x);
      if (m < min_gradient) continue;
      const cv::Point2d p(x + g.rect.x, y + g.rect.y);
      const double ex = g.gx.at<float>(y, x), ey = g.gy.at<float>(y, x);
      if (ex * (p.x - e.center.x) + ey * (p.y - e.center.y) <= 0) continue;
      const double dist = sampson_distance(conic, p);
      if (std::abs(dist) > band) continue;
      const bool horizontal = std::abs(ex) >= std::abs(ey);
      const int dx = horizontal ? 1 : 0, dy = horizontal ? 0 : 1;
      const double ma = g.mag.at<float>(y - dy, x - dx), mb = g.mag.at<float>(y + dy, x + dx);
      if (!(m > ma && m >= mb)) continue;
      const double denom = ma - 2 * m + mb;
      const double eta = denom < 0 ? std::clamp((ma - mb) / (2 * denom), -0.5, 0.5) : 0.0;
      EdgePoint ep;
      ep.p = {p.x + eta * dx, p.y + eta * dy};
      ep.magnitude = m;
      ep.offset = sampson_distance(conic, ep.p);
      double angle = std::atan2(ep.p.y - e.center.y, ep.p.x - e.center.x) * 180 / CV_PI;
      if (angle < 0) angle += 360;
      ep.sector = std::min(359, static_cast<int>(angle));
      out.push_back(ep);
    }
  }
  return out;
}

// The rim is the outermost strong edge in each direction: a through hole
// shows its wall (a second, inner edge of the same polarity) under tilt.
std::vector<cv::Point2d> outermost_per_sector(const std::vector<EdgePoint>& pts) {
  std::array<double, 360> max_mag{}, max_offset;
  max_offset.fill(-1e9);
  for (const auto& p : pts) max_mag[p.sector] = std::max(max_mag[p.sector], p.magnitude);
  for (const auto& p : pts)
    if (p.magnitude >= 0.2 * max_mag[p.sector])
      max_offset[p.sector] = std::max(max_offset[p.sector], p.offset);
  std::vector<cv::Point2d> out;
  for (const auto& p : pts)
    if (p.magnitude >= 0.2 * max_mag[p.sector] && p.offset >= max_offset[p.sector] - 0.75)
      out.push_back(p.p);
  return out;
}

double polygon_circularity(const std::vector<cv::Point2d>& pts, const cv::Point2d& c) {
  if (pts.size() < 8) return 0;
  std::vector<std::pair<double, cv::Point2d>> sorted;
  for (const auto& p : pts) sorted.push_back({std::atan2(p.y - c.y, p.x - c.x), p});
  std::sort(sorted.begin(), sorted.end(), [](auto& a, auto& b) { return a.first < b.first; });
  double area = 0, perimeter = 0;
  for (std::size_t i = 0; i < sorted.size(); ++i) {
    const auto& a = sorted[i].second;
    const auto& b = sorted[(i + 1) % sorted.size()].second;
    area += a.x * b.y - b.x * a.y;
    perimeter += cv::norm(b - a);
  }
  area = std::abs(area) / 2;
  return perimeter > 0 ? 4 * CV_PI * area / (perimeter * perimeter) : 0;
}

double sector_coverage(const std::vector<cv::Point2d>& pts, const cv::Point2d& c) {
  std::array<bool, 72> seen{};
  for (const auto& p : pts) {
    double a = std::atan2(p.y - c.y, p.x - c.x) * 180 / CV_PI;
    if (a < 0) a += 360;
    seen[std::min(71, static_cast<int>(a / 5))] = true;
  }
  return static_cast<double>(std::count(seen.begin(), seen.end(), true)) / 72.0;
}

// A hole's sub-pixel rim: the detection and every outermost edge point
// (before the robust fit dropped any), for the wall-aware pass.
struct RefinedHole {
  HoleDetection detection;
  std::vector<cv::Point2d> edge_points;
  double tangential_sigma_px = 0;  // the rays' smoothing along the rim, last pass
};

// A hole from its robust fit: the ellipse, the inliers as its rim, their
// shape figures, and every edge point (for the wall-aware pass).
RefinedHole refined_from_fit(const RobustEllipseFit& fit, std::vector<cv::Point2d> rim) {
  RefinedHole out;
  HoleDetection& h = out.detection;
  const EllipseParams& e = fit.ellipse;
  h.ellipse = e;
  h.center_px = h.ellipse_center_px = e.center;
  for (std::size_t i = 0; i < rim.size(); ++i)
    if (fit.inlier[i]) h.rim_points.push_back(rim[i]);
  h.area_px = e.area();
  h.eccentricity = e.eccentricity();
  h.circularity = polygon_circularity(h.rim_points, e.center);
  h.fit_rms_px = fit.rms_px;
  h.coverage = sector_coverage(h.rim_points, e.center);
  out.edge_points = std::move(rim);
  return out;
}

EllipseParams ellipse_of_contour(const std::vector<cv::Point>& contour, double scale) {
  std::vector<cv::Point2f> pts;
  for (const auto& q : contour)
    pts.emplace_back(static_cast<float>(q.x * scale), static_cast<float>(q.y * scale));
  const cv::RotatedRect rr = cv::fitEllipse(pts);
  EllipseParams e;
  e.center = rr.center;
  e.a = std::max(rr.size.width, rr.size.height) / 2;
  e.b = std::min(rr.size.width, rr.size.height) / 2;
  e.angle_deg = rr.size.width >= rr.size.height ? rr.angle : rr.angle + 90;
  return e;
}

std::optional<RefinedHole> refine_hole(const cv::Mat& gray, const Blob& blob, double scale,
                                       const DetectorParams& p) {
  if (blob.contour.size() < 5) return std::nullopt;
  EllipseParams e = ellipse_of_contour(blob.contour, scale);
  double band = std::max({p.edge_band_px, 1.5 * scale + 1, 0.15 * e.a});
  std::optional<RobustEllipseFit> fit;
  std::vector<cv::Point2d> rim;
  // One gradient image for all passes: the first band is the widest and later
  // ellipses move by far less than it.
  const GradientRoi g = gradients(gray, e, band, p.edge_sigma);
  for (int pass = 0; pass <= p.refine_passes; ++pass) {
    rim = outermost_per_sector(rim_candidates(g, e, band, p.min_edge_gradient));
    fit = fit_ellipse_robust(rim, p.robust_k);
    if (!fit) return std::nullopt;
    e = fit->ellipse;
    band = p.edge_band_px;
  }
  return refined_from_fit(*fit, std::move(rim));
}

// --- the rim along rays (second seeds) --------------------------------------

// The image's noise where the hole is: the spread of horizontal pixel
// differences (edges are a small share of them; a brushed face's texture
// counts as noise, which is what it is to an edge detector).
double image_noise_sigma(const cv::Mat& roi_f32) {
  cv::Mat diff = cv::abs(roi_f32.colRange(1, roi_f32.cols) - roi_f32.colRange(0, roi_f32.cols - 1));
  std::vector<float> v(diff.begin<float>(), diff.end<float>());
  if (v.empty()) return 1;
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return std::max(0.25, 1.4826 * v[v.size() / 2] / std::sqrt(2.0));
}

// The standard deviation of the radial derivative of unit white noise after
// the anisotropic Gaussian (continuous approximation; bilinear resampling adds
// about 0.4 px of smoothing each way).
double derivative_noise_factor(double sigma_r, double sigma_t) {
  const double r = std::sqrt(sigma_r * sigma_r + 0.16), t = std::sqrt(sigma_t * sigma_t + 0.16);
  return 1.0 / std::sqrt(8 * CV_PI * r * r * r * t);
}

// The ellipse's radius in direction theta (image angle) from its centre.
double ellipse_radius(const EllipseParams& e, double theta) {
  const double phi = theta - e.angle_deg * CV_PI / 180;
  const double c = std::cos(phi) / e.a, s = std::sin(phi) / e.b;
  return 1.0 / std::sqrt(c * c + s * s);
}

// The offset (-0.5..0.5) of a peak at the middle of three samples, by a parabola.
double subsample_peak(double a, double b, double c) {
  const double denom = a - 2 * b + c;
  return denom < 0 ? std::clamp((a - c) / (2 * denom), -0.5, 0.5) : 0.0;
}

// The sample in [from, to] where sign * d2 is largest (the profile bends most
// that way).
int strongest_bend(const std::vector<double>& d2, double sign, int from, int to) {
  int best = from;
  for (int j = from; j <= to; ++j)
    if (sign * d2[j] > sign * d2[best]) best = j;
  return best;
}

// The outermost local maximum of sign * d2 in [from, to] above `floor` (the
// last bend onto the face: a wall band or a lit spot just inside the rim make
// a stronger bend further in), else the strongest.
int outermost_bend(const std::vector<double>& d2, double sign, int from, int to, double floor) {
  const int strongest = strongest_bend(d2, sign, from, to);
  const double level = std::max(floor, sign * d2[strongest] / 6);
  for (int j = to; j > from; --j)
    if (sign * d2[j] >= level && sign * d2[j] >= sign * d2[j - 1] &&
        (j + 1 >= static_cast<int>(d2.size()) || sign * d2[j] > sign * d2[j + 1]))
      return j;
  return strongest;
}

// The standard deviation of the second radial derivative of unit white noise
// after the anisotropic Gaussian (as derivative_noise_factor).
double bend_noise_factor(double sigma_r, double sigma_t) {
  const double r = std::sqrt(sigma_r * sigma_r + 0.16), t = std::sqrt(sigma_t * sigma_t + 0.16);
  return std::sqrt(3.0 / (16 * CV_PI * std::pow(r, 5) * t));
}

// The polar image (rays x samples) smoothed across the rim (sigma_r, in
// samples) and along it (sigma_t, in rays); the rays wrap round, so the angle
// axis is padded from its other end first.
cv::Mat smoothed_along_rim(const cv::Mat& polar, double sigma_r, double sigma_t) {
  const int pad = std::min(polar.rows, static_cast<int>(std::ceil(3 * sigma_t)) + 1);
  cv::Mat padded;
  cv::copyMakeBorder(polar, padded, pad, pad, 0, 0, cv::BORDER_WRAP);
  cv::GaussianBlur(padded, padded, cv::Size(0, 0), sigma_r, sigma_t, cv::BORDER_REPLICATE);
  return padded.rowRange(pad, pad + polar.rows);
}

// A hole's state across its passes: the image's noise round it, measured on
// the first pass, and the smoothing along the rim its later passes take.
struct RayState {
  double noise_sigma = 0;
  std::optional<double> tangential_sigma_px;
};

// The rays' sampling step along themselves, px.
constexpr double kRayStep = 0.5;

// Where the rim is on one ray's profile (samples, from the ray's start): the
// outermost run of |d/dr| above the floor is the rim's edge; with
// rim_face_knee and an edge rim_knee_min_snr times above the noise, the
// outermost significant bend of the profile onto the face (`knee`, with the
// edge's blur from its other bend), else the edge's peak.
struct RayEdge {
  double at = 0;
  bool knee = false;
  double blur = 0;  // samples
};

// `d` and `d2` are the caller's scratch for the profile's derivatives (at
// least `samples` long), reused from ray to ray.
std::optional<RayEdge> edge_on_ray(const float* row, int samples, double threshold,
                                   double bend_threshold, const DetectorParams& p,
                                   std::vector<double>& d, std::vector<double>& d2) {
  constexpr double kStep = kRayStep;
  double strongest = 0;
  for (int j = 1; j + 1 < samples; ++j) {
    d[j] = (row[j + 1] - row[j - 1]) / (2 * kStep);
    d2[j] = (row[j + 1] - 2 * row[j] + row[j - 1]) / (kStep * kStep);
    strongest = std::max(strongest, std::abs(d[j]));
  }
  const double floor_level = std::max(threshold, strongest / 3);
  if (strongest < threshold) return std::nullopt;
  // The outermost run of samples above the floor is the rim's edge; its
  // peak (not the run's first local maximum: noise makes those on the
  // edge's outer flank) to a sub-sample parabola.
  int j = samples - 2;
  while (j >= 1 && std::abs(d[j]) < floor_level) --j;
  if (j < 2) return std::nullopt;
  const int run_end = j;
  int peak = j;
  for (; j >= 1 && std::abs(d[j]) >= floor_level; --j)
    if (std::abs(d[j]) > std::abs(d[peak])) peak = j;
  if (peak >= samples - 2 || peak <= 1) return std::nullopt;  // the band cut the edge
  // A bend is a second derivative: far noisier than the edge's peak, so a
  // weak edge (less than rim_knee_min_snr times the noise floor) keeps its peak.
  if (!p.rim_face_knee || strongest < p.rim_knee_min_snr * threshold) {
    const double a = std::abs(d[peak - 1]), b = std::abs(d[peak]), c = std::abs(d[peak + 1]);
    return RayEdge{peak + subsample_peak(a, b, c), false, 0};
  }
  // The face's end: the outermost significant bend of the profile onto
  // the face between the edge's peak and 3 px beyond the run; the edge's
  // other bend (the strongest within 3 px inside the peak) gives its blur.
  const double sign = d[peak] > 0 ? 1.0 : -1.0;
  const int reach = static_cast<int>(3 / kStep);
  const int outer =
      outermost_bend(d2, -sign, peak, std::min(samples - 2, run_end + reach), bend_threshold);
  const int inner = strongest_bend(d2, sign, std::max(1, peak - reach), peak);
  if (outer <= 1 || outer >= samples - 2) return std::nullopt;
  const double knee =
      outer + subsample_peak(-sign * d2[outer - 1], -sign * d2[outer], -sign * d2[outer + 1]);
  const double inner_knee =
      inner + subsample_peak(sign * d2[inner - 1], sign * d2[inner], sign * d2[inner + 1]);
  return RayEdge{knee, true, (knee - inner_knee) / 2};
}

// Rim points of a hole near `e`: one ray a pixel of circumference, sampled
// every half pixel from (1 - band) to (1 + band) of the ellipse's radius,
// smoothed along the rim (tangential sigma) more than across it; on each ray
// the outermost local maximum of |d/dr| above k noise sigmas and above a
// third of the ray's strongest: beyond the top rim lies only the face, while
// inside it a wall, a cone's ring or a crescent of shade may make edges of
// either polarity.
std::vector<cv::Point2d> rim_points_on_rays(const cv::Mat& gray, const EllipseParams& e,
                                            double band, const DetectorParams& p, RayState& state) {
  double& noise_sigma = state.noise_sigma;
  const bool first_pass = !state.tangential_sigma_px.has_value();
  const double sigma_t = state.tangential_sigma_px.value_or(p.rim_tangential_sigma_px);
  constexpr double kStep = kRayStep;
  const double reach = e.a * (1 + band) + 4;
  const cv::Rect box = cv::Rect(cv::Point(static_cast<int>(std::floor(e.center.x - reach)),
                                          static_cast<int>(std::floor(e.center.y - reach))),
                                cv::Point(static_cast<int>(std::ceil(e.center.x + reach)) + 1,
                                          static_cast<int>(std::ceil(e.center.y + reach)) + 1)) &
                       cv::Rect(0, 0, gray.cols, gray.rows);
  if (box.width < 8 || box.height < 8) return {};
  cv::Mat roi;
  gray(box).convertTo(roi, CV_32F);
  const int rays = std::clamp(static_cast<int>(2 * CV_PI * e.a), 64, 2048);
  const int samples = std::max(8, static_cast<int>(2 * band * e.a / kStep) + 1);
  cv::Mat map_x(rays, samples, CV_32F), map_y(rays, samples, CV_32F);
  std::vector<double> start(rays), cos_t(rays), sin_t(rays);
  for (int i = 0; i < rays; ++i) {
    const double theta = 2 * CV_PI * i / rays;
    const double rho = ellipse_radius(e, theta);
    cos_t[i] = std::cos(theta), sin_t[i] = std::sin(theta);
    start[i] = rho * (1 - band);
    for (int j = 0; j < samples; ++j) {
      const double s = start[i] + j * kStep;
      map_x.at<float>(i, j) = static_cast<float>(e.center.x + s * cos_t[i] - box.x);
      map_y.at<float>(i, j) = static_cast<float>(e.center.y + s * sin_t[i] - box.y);
    }
  }
  cv::Mat sampled;
  cv::remap(roi, sampled, map_x, map_y, cv::INTER_LINEAR, cv::BORDER_REPLICATE);
  const cv::Mat polar = smoothed_along_rim(sampled, p.rim_radial_sigma_px / kStep, sigma_t);
  // The image's noise round the hole, measured once per hole (its first pass).
  if (noise_sigma <= 0) noise_sigma = image_noise_sigma(roi);
  const double threshold =
      p.rim_noise_k * noise_sigma * derivative_noise_factor(p.rim_radial_sigma_px, sigma_t);
  const double bend_threshold =
      p.rim_noise_k * noise_sigma * bend_noise_factor(p.rim_radial_sigma_px, sigma_t);
  // A faint edge (rim_faint_smoothing): on most rays of the seed's wide band
  // the strongest derivative is below the level where the edge's shape can be
  // told from noise (rim_knee_min_snr times the floor). The noise of a
  // derivative falls as the root of the smoothing along the rim, and that
  // smoothing costs nothing on a rim the rays cross at right angles (the
  // passes re-centre the rays, so the rim is a straight line in the polar
  // image) as long as it spans a short arc: the later passes smooth
  // rim_low_contrast_factor times as much, at most a sixth of a radian.
  if (first_pass) {
    int weak = 0;
    for (int i = 0; i < rays; ++i) {
      const float* row = polar.ptr<float>(i);
      double strongest = 0;
      for (int j = 1; j + 1 < samples; ++j)
        strongest = std::max(strongest, std::abs(row[j + 1] - row[j - 1]) / (2 * kStep));
      if (strongest < p.rim_knee_min_snr * threshold) ++weak;
    }
    const bool faint = p.rim_faint_smoothing && 2 * weak > rays;
    state.tangential_sigma_px =
        faint ? std::max(sigma_t, std::min(sigma_t * p.rim_low_contrast_factor, e.a / 6)) : sigma_t;
  }
  // Per ray: the outermost edge (or, with rim_face_knee, where the face ends
  // on it), as a distance along the ray.
  std::vector<int> ray_of;
  std::vector<double> where, blur;
  std::vector<bool> knee_ray;
  std::vector<double> d(samples), d2(samples);
  for (int i = 0; i < rays; ++i) {
    const auto edge =
        edge_on_ray(polar.ptr<float>(i), samples, threshold, bend_threshold, p, d, d2);
    if (!edge) continue;
    ray_of.push_back(i);
    where.push_back(start[i] + edge->at * kStep);
    knee_ray.push_back(edge->knee);
    if (edge->knee) blur.push_back(edge->blur * kStep);
  }
  // The edge's blur: a clean step's two bends are one blur sigma either side
  // of it; rays where the rim's edge merges with an inner one have farther
  // bends, so the lower quartile is taken.
  double sigma = 0;
  if (p.rim_face_knee && !blur.empty()) {
    std::nth_element(blur.begin(), blur.begin() + blur.size() / 4, blur.end());
    sigma = std::max(0.3, blur[blur.size() / 4]);
  }
  std::vector<cv::Point2d> out;
  out.reserve(where.size());
  for (std::size_t k = 0; k < where.size(); ++k) {
    const int i = ray_of[k];
    const double s = where[k] - (knee_ray[k] ? sigma : 0.0);
    out.push_back({e.center.x + s * cos_t[i], e.center.y + s * sin_t[i]});
  }
  return out;
}

// A hole's rim from a rough circle: rays in a wide band first (a seed from
// the reduced image is a few pixels off), then a narrow one round each fit.
std::optional<RefinedHole> refine_hole_on_rays(const cv::Mat& gray, EllipseParams e,
                                               const DetectorParams& p) {
  std::optional<RobustEllipseFit> fit;
  std::vector<cv::Point2d> rim;
  double band = 0.25;
  RayState state;
  for (int pass = 0; pass <= p.refine_passes + 1; ++pass) {
    rim = rim_points_on_rays(gray, e, band, p, state);
    if (rim.size() < 16) return std::nullopt;
    fit = fit_ellipse_robust(rim, p.robust_k);
    if (!fit || fit->ellipse.b < 3) return std::nullopt;
    const EllipseParams& f = fit->ellipse;
    const double moved = cv::norm(f.center - e.center) + std::abs(f.a - e.a) + std::abs(f.b - e.b);
    e = f;
    // Rays round a fit that no longer moves would find the same points.
    if (pass >= 1 && moved < 0.05) break;
    band = std::max(0.06, (p.edge_band_px + 1) / e.a);
  }
  RefinedHole out = refined_from_fit(*fit, std::move(rim));
  out.tangential_sigma_px = state.tangential_sigma_px.value_or(p.rim_tangential_sigma_px);
  return out;
}

struct SeedPair {
  EllipseParams small, large;
};

// An anchor's partner by its whole rim at once (faint_partners): the
// anchor's rim scaled to the partner's size (`seed`'s radius) is the shape,
// searched round the seed's centre; the rim points are that ellipse's (the
// pose takes the fit, not the sectors' noisy edges).
std::optional<RefinedHole> faint_partner(const cv::Mat& gray, const EllipseParams& anchor,
                                         const EllipseParams& seed) {
  EllipseParams predicted = anchor;
  const double scale = seed.a / std::sqrt(anchor.a * anchor.b);
  predicted.a *= scale;
  predicted.b *= scale;
  predicted.center = seed.center;
  const auto fit = detail::faint_rim_near(gray, predicted, {});
  if (!fit) return std::nullopt;
  RefinedHole out;
  HoleDetection& h = out.detection;
  h.ellipse = fit->ellipse;
  h.center_px = h.ellipse_center_px = fit->ellipse.center;
  h.rim_points =
      fit->ellipse.points(std::clamp(static_cast<int>(fit->ellipse.perimeter()), 64, 720));
  h.area_px = fit->ellipse.area();
  h.eccentricity = fit->ellipse.eccentricity();
  h.circularity = polygon_circularity(h.rim_points, h.center_px);
  h.fit_rms_px = fit->rms_px;
  h.coverage = fit->sector_share;
  h.faint = fit->figures;
  out.edge_points = h.rim_points;
  return out;
}

EllipseParams circle(cv::Point2d c, double r) {
  EllipseParams e;
  e.center = c;
  e.a = e.b = r;
  return e;
}

using detail::sample_at;

constexpr int kRingPoints = 64;

// The ring's directions, computed once: the partner search measures some
// seven hundred rings a hole, and their sines and cosines were half its cost.
const std::array<cv::Point2d, kRingPoints>& ring_directions() {
  static const std::array<cv::Point2d, kRingPoints> directions = [] {
    std::array<cv::Point2d, kRingPoints> d;
    for (int k = 0; k < kRingPoints; ++k) {
      const double t = 2 * CV_PI * k / kRingPoints;
      d[k] = {std::cos(t), std::sin(t)};
    }
    return d;
  }();
  return directions;
}

// A circle's edge contrast: the mean over its circumference of the grey one
// pixel outside less one pixel inside (signed: a hole in a face is darker),
// each point's clipped to twice the median magnitude round the circle. A
// hole's rim has its contrast round most of its circumference, while a
// circle that only crosses another hole's dark disc has it on a short arc;
// clipped, that arc cannot outweigh a faint rim all round.
double ring_contrast(const cv::Mat& f32, cv::Point2d c, double r) {
  constexpr int kPoints = kRingPoints;
  const auto& directions = ring_directions();
  std::array<double, kPoints> v{}, magnitude{};
  for (int k = 0; k < kPoints; ++k) {
    const double cx = directions[k].x, cy = directions[k].y;
    v[k] = sample_at(f32, c.x + (r + 1) * cx, c.y + (r + 1) * cy) -
           sample_at(f32, c.x + (r - 1) * cx, c.y + (r - 1) * cy);
    magnitude[k] = std::abs(v[k]);
  }
  std::nth_element(magnitude.begin(), magnitude.begin() + kPoints / 2, magnitude.end());
  const double clip = 2 * magnitude[kPoints / 2];
  double sum = 0;
  for (const double x : v) sum += std::clamp(x, -clip, clip);
  return sum / kPoints;
}

// When the voting found one hole but not its partner (a faint grey disc whose
// edge gave too few votes), the marker's geometry says where the partner can
// be: the other hole's size, at the spacing scaled by the found one's radius,
// in some direction. The direction (and, for tilt, a spacing a little short)
// whose circle has the found hole's edge contrast most strongly is the
// partner's seed; the checks on the refined rims decide whether it is one.
std::vector<SeedPair> partners_of(const cv::Mat& f, cv::Point2d c, double r, double scale,
                                  const MarkerSpec& marker, const DetectorParams& p) {
  const double ratio = marker.large().diameter_mm / marker.small().diameter_mm;
  const double per_radius =
      2 * marker.spacing_mm / (marker.small().diameter_mm + marker.large().diameter_mm);
  const double half = (scale - 1) / 2;
  const double cos_tilt = std::cos(p.max_tilt_deg * CV_PI / 180);
  std::vector<SeedPair> out;
  {
    const double own = ring_contrast(f, c, r);
    for (const double partner_scale : {ratio, 1 / ratio}) {
      const double rp = r * partner_scale;
      double best = 0;
      cv::Point2d best_c;
      for (const double shorten : {1.0, 0.5 * (1 + cos_tilt)}) {
        const double d = per_radius * (r + rp) * shorten;
        for (int k = 0; k < 180; ++k) {
          const double t = 2 * CV_PI * k / 180;
          const cv::Point2d q(c.x + d * std::cos(t), c.y + d * std::sin(t));
          const double contrast = ring_contrast(f, q, rp);
          // The same polarity as the found hole, and the strongest.
          if (contrast * own > 0 && std::abs(contrast) > std::abs(best))
            best = contrast, best_c = q;
        }
      }
      if (best == 0) continue;
      const cv::Point2d a(c.x * scale + half, c.y * scale + half);
      const cv::Point2d b(best_c.x * scale + half, best_c.y * scale + half);
      out.push_back(partner_scale > 1 ? SeedPair{circle(a, r * scale), circle(b, rp * scale)}
                                      : SeedPair{circle(b, rp * scale), circle(a, r * scale)});
    }
  }
  return out;
}

// The strongest voted circle's partners (reduced image coordinates).
std::vector<SeedPair> partner_seeds(const cv::Mat& blurred, const std::vector<cv::Vec3f>& circles,
                                    double scale, const MarkerSpec& marker,
                                    const DetectorParams& p) {
  if (circles.empty()) return {};
  cv::Mat f;
  blurred.convertTo(f, CV_32F);
  return partners_of(f, {circles[0][0], circles[0][1]}, circles[0][2], scale, marker, p);
}

// The partners of a hole whose refined rim passed its own checks in a pair
// that was refused (the votes paired it with a circle of the face's texture
// or of the plate's edge, or both seeds of a pair refined onto it): the same
// search round its refined rim (full-resolution ellipse).
std::vector<SeedPair> partners_of_rim(const cv::Mat& coarse, const EllipseParams& rim, double scale,
                                      const MarkerSpec& marker, const DetectorParams& p) {
  cv::Mat blurred, f;
  cv::GaussianBlur(coarse, blurred, cv::Size(0, 0), 1.0);
  blurred.convertTo(f, CV_32F);
  const double half = (scale - 1) / 2;
  const cv::Point2d c((rim.center.x - half) / scale, (rim.center.y - half) / scale);
  return partners_of(f, c, std::sqrt(rim.a * rim.b) / scale, scale, marker, p);
}

// Circles on the reduced image (cv::HoughCircles: gradient voting, either
// polarity), radii from the focal length, the hole sizes and the working
// range; pairs whose spacing fits the marker's (to spacing_tolerance, tilt
// included), strongest votes first. The identity is settled on the refined rims.
std::vector<SeedPair> circle_seed_pairs(const cv::Mat& coarse, double scale, double focal_px,
                                        const MarkerSpec& marker, const DetectorParams& p) {
  const double cos_tilt = std::cos(p.max_tilt_deg * CV_PI / 180);
  const double r_min = focal_px * marker.small().diameter_mm / 2 / p.max_distance_mm * cos_tilt;
  const double r_max = focal_px * marker.large().diameter_mm / 2 / p.min_distance_mm;
  cv::Mat blurred;
  cv::GaussianBlur(coarse, blurred, cv::Size(0, 0), 1.0);
  std::vector<cv::Vec3f> circles;
  cv::HoughCircles(blurred, circles, cv::HOUGH_GRADIENT, 1, std::max(2.0, r_min / scale),
                   p.hough_canny, p.hough_votes, static_cast<int>(std::floor(r_min / scale)),
                   static_cast<int>(std::ceil(r_max / scale)));
  if (circles.size() > 24) circles.resize(24);  // strongest first
  const double half = (scale - 1) / 2;          // centre of a reduced pixel, full resolution
  const double spacing_per_radius =
      2 * marker.spacing_mm / (marker.small().diameter_mm / 2 + marker.large().diameter_mm / 2) / 2;
  std::vector<std::pair<std::size_t, SeedPair>> ranked;
  for (std::size_t i = 0; i < circles.size(); ++i)
    for (std::size_t j = i + 1; j < circles.size(); ++j) {
      const cv::Point2d a(circles[i][0] * scale + half, circles[i][1] * scale + half);
      const cv::Point2d b(circles[j][0] * scale + half, circles[j][1] * scale + half);
      const double ra = circles[i][2] * scale, rb = circles[j][2] * scale;
      const double expected = spacing_per_radius * (ra + rb);
      const double d = cv::norm(a - b);
      if (std::abs(d / expected - 1) > p.spacing_tolerance + (1 - cos_tilt)) continue;
      SeedPair s = ra <= rb ? SeedPair{circle(a, ra), circle(b, rb)}
                            : SeedPair{circle(b, rb), circle(a, ra)};
      ranked.push_back({i + j, s});
    }
  std::stable_sort(ranked.begin(), ranked.end(),
                   [](const auto& x, const auto& y) { return x.first < y.first; });
  std::vector<SeedPair> out;
  for (const auto& [rank, s] : ranked) {
    if (static_cast<int>(out.size()) >= p.max_seed_pairs) break;
    out.push_back(s);
  }
  // No pair among the votes: the strongest circle's partners from the geometry.
  if (out.empty() && p.partner_seeds)
    for (const auto& s : partner_seeds(blurred, circles, scale, marker, p)) {
      if (static_cast<int>(out.size()) >= p.max_seed_pairs) break;
      out.push_back(s);
    }
  return out;
}

// --- perspective ------------------------------------------------------------

bool has_distortion(const Intrinsics& k) {
  return std::any_of(k.dist.begin(), k.dist.end(), [](double d) { return d != 0; });
}

std::vector<cv::Point2d> undistort(const std::vector<cv::Point2d>& pts, const Intrinsics& k) {
  if (!has_distortion(k) || pts.empty()) return pts;
  std::vector<cv::Point2d> out;
  cv::undistortPoints(pts, out, cv::Mat(camera_matrix(k)), k.dist, cv::noArray(),
                      cv::Mat(camera_matrix(k)));
  return out;
}

// Undistorted pixel coordinates back through the lens, in one batch.
std::vector<cv::Point2d> redistort(const std::vector<cv::Point2d>& pts, const Intrinsics& k) {
  if (!has_distortion(k) || pts.empty()) return pts;
  std::vector<cv::Point3d> rays(pts.size());
  for (std::size_t i = 0; i < pts.size(); ++i)
    rays[i] = {(pts[i].x - k.cx) / k.fx, (pts[i].y - k.cy) / k.fy, 1};
  std::vector<cv::Point2d> img;
  cv::projectPoints(rays, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0), cv::Mat(camera_matrix(k)), k.dist,
                    img);
  return img;
}

cv::Point2d redistort(const cv::Point2d& p, const Intrinsics& k) {
  return redistort(std::vector<cv::Point2d>{p}, k)[0];
}

std::vector<cv::Point2d> every_nth(const std::vector<cv::Point2d>& pts, std::size_t at_most) {
  const std::size_t stride = std::max<std::size_t>(1, pts.size() / at_most);
  std::vector<cv::Point2d> out;
  for (std::size_t i = 0; i < pts.size(); i += stride) out.push_back(pts[i]);
  return out;
}

// Where a tilted hole shows its wall, the top rim's edge (face to wall) lies
// outside the wall's far edge (wall to the dark through hole, or to the cone).
// The wall's far edge is at most the rim depth_mm below, whose image the pose
// predicts: a rim point inside that bottom rim sees no wall (a clean edge);
// one outside it by at least min_band was separated from the wall's edge by
// the outermost-edge selection; in between, the two edges merge into one
// that lies somewhere between the two rims.
bool on_clean_rim(const ConicMat& top_rim, const ConicMat& bottom_rim, const cv::Point2d& p,
                  double min_band) {
  // The band's width where the point lies: from the top rim to the bottom rim
  // along the normal (both distances signed, positive outside).
  const double band = sampson_distance(bottom_rim, p) - sampson_distance(top_rim, p);
  return band <= 0 || band >= min_band;
}

struct PoseStage {
  std::array<ConicMat, 2> conics;  // measured rims (undistorted)
  MarkerPoseEstimate pose;
  // The pose without the rims' common offset (pose_rim_bias): its tilt about
  // the line through the holes takes up the offset, so its rim images follow
  // the rim points' own shape, which the rims shaped by the pose need (a
  // shape off the points' leaks into the centre through a rim's gaps); the
  // plate's vanishing line and the reply need the plate's tilt (`pose`).
  MarkerPoseEstimate shape_pose;
  std::array<std::vector<cv::Point2d>, 2> clean;  // undistorted, after a wall-aware pass
};

// The first pose from every rim point, as the ellipse fits kept them.
std::optional<PoseStage> first_pose(const DetectionResult& r, const MarkerSpec& marker,
                                    const Intrinsics& k, const DetectorParams& p) {
  PoseStage s;
  std::array<std::vector<cv::Point2d>, 2> sparse;
  std::array<EllipseParams, 2> ellipses;
  for (int h = 0; h < 2; ++h) {
    const auto pts = undistort(r.holes[h].rim_points, k);
    // The pose needs far fewer points than the conic fit; every n-th keeps it fast.
    sparse[h] = every_nth(pts, 120);
    const auto fit = fit_ellipse_direct(pts);
    if (!fit) return std::nullopt;
    const auto e = ellipse_from_conic(*fit);
    if (!e) return std::nullopt;
    s.conics[h] = *fit;
    ellipses[h] = *e;
  }
  const auto pose = estimate_marker_pose(marker, camera_matrix(k), sparse, ellipses);
  if (!pose) return std::nullopt;
  s.pose = s.shape_pose = *pose;
  if (p.pose_rim_bias) {
    // An offset beyond max_pose_rim_bias_px is not an edge's bias on a
    // blurred rim but something else absorbed (an arc of a rim off): the
    // pose without it is kept.
    const std::array<RimObservations, 2> obs{RimObservations{sparse[0], {}, {}},
                                             RimObservations{sparse[1], {}, {}}};
    const auto biased = refine_marker_pose(marker, camera_matrix(k), obs, *pose, PoseOptions{true});
    if (biased && std::abs(biased->rim_bias_px) <= p.max_pose_rim_bias_px) s.pose = *biased;
  }
  return s;
}

// The wall's far edge is the strongest edge wherever the wall shows: a pass
// that takes every point as on the through opening (inside both rims) needs no
// classification and brings a pose biased by the wall near the truth.
bool opening_pass(PoseStage& s, const std::array<std::vector<cv::Point2d>, 2>& undistorted,
                  const MarkerSpec& marker, const Intrinsics& k) {
  std::array<RimObservations, 2> obs;
  for (int h = 0; h < 2; ++h) {
    obs[h].on_opening = every_nth(undistorted[h], 120);
    obs[h].on_rim = {};
  }
  const auto pose = refine_marker_pose(marker, camera_matrix(k), obs, s.pose);
  if (!pose) return false;
  s.pose = *pose;
  return true;
}

// One wall-aware pass: the edge points split, under the current pose, into
// those on the top rim and those within the wall's band; the pose refined
// from both. False: too few points on the rims (of both, or of one when
// one_rim_enough).
bool wall_aware_pass(PoseStage& s, const std::array<std::vector<cv::Point2d>, 2>& undistorted,
                     const MarkerSpec& marker, const Intrinsics& k, const DetectorParams& p,
                     bool one_rim_enough) {
  std::array<RimObservations, 2> obs;
  std::array<std::vector<cv::Point2d>, 2> clean;
  for (int h = 0; h < 2; ++h) {
    const ConicMat bottom =
        predicted_rim(marker, h, camera_matrix(k), s.pose.rvec, s.pose.tvec_mm, marker.depth_mm);
    const ConicMat top = predicted_rim(marker, h, camera_matrix(k), s.pose.rvec, s.pose.tvec_mm);
    std::vector<cv::Point2d> within;
    for (const auto& pt : undistorted[h])
      (on_clean_rim(top, bottom, pt, p.wall_min_band_px) ? clean[h] : within).push_back(pt);
    if (clean[h].size() + within.size() < 24) return false;
    obs[h] = {every_nth(clean[h], 120), every_nth(within, 60), {}};
  }
  // One hole may show its wall all round (a band too narrow to split
  // anywhere): it then only bounds the pose, the other hole's rim fixes it.
  const bool both = clean[0].size() >= 24 && clean[1].size() >= 24;
  if (!both && !(one_rim_enough && (clean[0].size() >= 24 || clean[1].size() >= 24))) return false;
  const auto pose = refine_marker_pose(marker, camera_matrix(k), obs, s.pose);
  if (!pose) return false;
  s.pose = *pose;
  s.clean = std::move(clean);
  return true;
}

// The plate tilted by `deg` about a camera axis through the marker's origin.
MarkerPoseEstimate tilted(const MarkerPoseEstimate& pose, const cv::Vec3d& axis, double deg) {
  cv::Matx33d turn;
  cv::Rodrigues(axis * (deg * CV_PI / 180), turn);
  MarkerPoseEstimate out = pose;
  cv::Rodrigues(turn * pose.R(), out.rvec);
  return out;
}

// The wall-aware passes from several starts; the pose that explains its
// points best wins. The split into rim and wall points depends on the pose, so
// a start far off (the wall biases the first pose by degrees when the plate
// faces the camera) can settle on a wrong split: the opening's pose is a
// second start, and tilts of the best one more when it still fits poorly.
std::optional<PoseStage> wall_aware_pose(const PoseStage& first,
                                         const std::array<std::vector<cv::Point2d>, 2>& pts,
                                         const MarkerSpec& marker, const Intrinsics& k,
                                         const DetectorParams& p) {
  std::optional<PoseStage> best;
  bool one_rim_enough = false;
  auto run = [&](PoseStage s) {
    bool refined = false;
    for (int pass = 0;
         pass < p.wall_passes && wall_aware_pass(s, pts, marker, k, p, one_rim_enough); ++pass)
      refined = true;
    if (refined && (!best || s.pose.rms_px < best->pose.rms_px)) best = std::move(s);
  };
  auto good_enough = [&] { return best && best->pose.rms_px <= p.wall_rms_gate_px; };
  PoseStage opening = first;
  const bool have_opening = opening_pass(opening, pts, marker, k);
  // Both rims clean somewhere first; then (a hole whose band is narrow all
  // round) one.
  for (bool relaxed : {false, true}) {
    one_rim_enough = relaxed;
    run(first);
    if (have_opening) run(opening);
    if (good_enough()) return best;
    const PoseStage seed = best ? *best : first;
    for (double ring : {1.0, 2.0})
      for (const cv::Vec3d& axis : {cv::Vec3d(1, 0, 0), cv::Vec3d(0, 1, 0)})
        for (double sign : {-1.0, 1.0}) {
          PoseStage s = seed;
          s.pose = tilted(seed.pose, axis, sign * ring * p.wall_restart_deg);
          run(s);
          if (good_enough()) return best;
        }
  }
  return best;
}

// The angle between the plate's normal and the line of sight to it, degrees.
double tilt_deg(const MarkerPoseEstimate& pose) {
  const double z = cv::norm(pose.tvec_mm);
  const cv::Vec3d n = pose.normal(), view = -pose.tvec_mm / std::max(z, 1e-9);
  return std::acos(std::clamp(std::abs(n.dot(view)), 0.0, 1.0)) * 180 / CV_PI;
}

// Whether the wall-aware passes could bring this first pose into the working
// range: they move it by the wall's bias, a few degrees, from restarts at most
// two wall_restart_deg away. A pair whose first pose is far outside (a shade
// and a hole seen as an edge-on plate) is refused by the checks on that pose
// without the passes' cost.
bool wall_passes_can_reach_range(const MarkerPoseEstimate& pose, const DetectorParams& p) {
  const double z = cv::norm(pose.tvec_mm);
  const double reach_deg = 4 * p.wall_restart_deg;
  return tilt_deg(pose) <= p.max_tilt_deg + reach_deg && z >= 0.5 * p.min_distance_mm &&
         z <= 2 * p.max_distance_mm;
}

// A hole's rim as the pose's image of its circle, moved and scaled to its
// rim points (robust least squares over the offset and the scale; the shape,
// its axes' ratio and direction, from the pose). A rim found on part of its
// circumference (a faint arc without points) fixes a free ellipse's five
// parameters poorly, and these three well; the shape changes only to second
// order with the pose's tilt, so a tilt a few degrees off moves nothing; and
// a bias of the rim points the same all round (blur, a face's clipping) is
// taken by the scale, as it moves no centre.
std::optional<ConicMat> rim_shaped_by_pose(const ConicMat& predicted,
                                           const std::vector<cv::Point2d>& pts, double robust_k) {
  const auto shape = ellipse_from_conic(predicted);
  if (!shape || pts.size() < 16) return std::nullopt;
  const double th = shape->angle_deg * CV_PI / 180, ct = std::cos(th), st = std::sin(th);
  cv::Vec3d x(0, 0, 1);  // offset (px) and scale
  std::vector<double> res(pts.size());
  std::vector<cv::Vec3d> jac(pts.size());
  for (int it = 0; it < 8; ++it) {
    // Each point's distance outside the rim along the ray from its centre,
    // and its derivatives: minus the ray's direction for the offset, minus
    // the unscaled rim's radius there for the scale.
    for (std::size_t i = 0; i < pts.size(); ++i) {
      const cv::Point2d q = pts[i] - shape->center - cv::Point2d(x[0], x[1]);
      const double u = ct * q.x + st * q.y, t = -st * q.x + ct * q.y;
      const double A = x[2] * shape->a, B = x[2] * shape->b;
      const double rho = std::max(std::sqrt(u * u / (A * A) + t * t / (B * B)), 1e-9);
      const double len = std::max(std::hypot(u, t), 1e-9);
      res[i] = len - len / rho;
      jac[i] = cv::Vec3d(-q.x / len, -q.y / len, -len / rho / std::max(x[2], 1e-9));
    }
    std::vector<double> sorted(res.size());
    for (std::size_t i = 0; i < res.size(); ++i) sorted[i] = std::abs(res[i]);
    std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
    const double sigma = std::max(0.02, 1.4826 * sorted[sorted.size() / 2]);
    cv::Matx33d jtj = cv::Matx33d::zeros();
    cv::Vec3d jtr(0, 0, 0);
    for (std::size_t i = 0; i < pts.size(); ++i) {
      const double u = res[i] / (robust_k * sigma);
      const double w = u < 1 ? (1 - u * u) * (1 - u * u) : 0.0;  // Tukey's biweight
      jtj += w * jac[i] * jac[i].t();
      jtr += w * res[i] * jac[i];
    }
    cv::Vec3d step;
    if (!cv::solve(jtj, -jtr, step, cv::DECOMP_CHOLESKY)) return std::nullopt;
    x += step;
    if (cv::norm(step) < 1e-4) break;
  }
  if (x[2] <= 0.5 || x[2] >= 2) return std::nullopt;
  EllipseParams e = *shape;
  e.center += cv::Point2d(x[0], x[1]);
  e.a *= x[2], e.b *= x[2];
  return conic_from_ellipse(e);
}

// The pose from both rims (then, for a hole with depth, wall-aware), then
// each centre as the pole of the plate's vanishing line with respect to its
// rim conic (measured; the pose's after the wall-aware passes, as the clean
// arcs can be short). Returns the rim points the checks measure (undistorted):
// every fitted point, or after the wall-aware passes the clean ones.
std::array<std::vector<cv::Point2d>, 2> correct_for_perspective(
    DetectionResult& r, const std::array<RefinedHole, 2>& holes, const MarkerSpec& marker,
    const Intrinsics& k, const DetectorParams& p, bool wall_aware_allowed,
    std::array<std::optional<EllipseParams>, 2>& rims) {
  std::array<std::vector<cv::Point2d>, 2> measured{undistort(r.holes[0].rim_points, k),
                                                   undistort(r.holes[1].rim_points, k)};
  auto stage = first_pose(r, marker, k, p);
  if (!stage) return measured;
  // Free ellipses fit the rims about as well as the two circles of one pose
  // do, unless something pulls the rims: the hole's wall, when it shows.
  const double ellipse_rms = 0.5 * (r.holes[0].fit_rms_px + r.holes[1].fit_rms_px);
  const bool wall_suspected = stage->shape_pose.rms_px > p.wall_trigger_ratio * ellipse_rms;
  bool wall_aware_taken = false;
  if (wall_aware_allowed && wall_suspected && p.wall_min_band_px > 0 && marker.depth_mm > 0 &&
      wall_passes_can_reach_range(stage->shape_pose, p)) {
    const std::array<std::vector<cv::Point2d>, 2> undistorted{undistort(holes[0].edge_points, k),
                                                              undistort(holes[1].edge_points, k)};
    // The wall-aware passes fit the pose alone (no rim offset).
    PoseStage plain = *stage;
    plain.pose = stage->shape_pose;
    if (auto wall_aware = wall_aware_pose(plain, undistorted, marker, k, p)) {
      wall_aware_taken = true;
      stage = wall_aware;
      stage->shape_pose = stage->pose;
      for (int h = 0; h < 2; ++h) {
        if (stage->clean[h].size() >= 24) measured[h] = stage->clean[h];
        stage->conics[h] =
            predicted_rim(marker, h, camera_matrix(k), stage->pose.rvec, stage->pose.tvec_mm);
        // The reported rim is the top rim's image, not the wall-pulled fit
        // (undistorted coordinates; the same when there is no distortion).
        if (const auto e = ellipse_from_conic(stage->conics[h])) {
          HoleDetection& d = r.holes[h];
          d.ellipse = *e;
          d.ellipse_center_px = e->center;
          d.area_px = e->area();
          d.eccentricity = e->eccentricity();
        }
      }
    }
  }
  // The wall-aware passes' rims are the pose's own already.
  if (!wall_aware_taken && p.rim_shape_from_pose)
    for (int h = 0; h < 2; ++h) {
      const ConicMat predicted = predicted_rim(marker, h, camera_matrix(k), stage->shape_pose.rvec,
                                               stage->shape_pose.tvec_mm);
      if (const auto fitted = rim_shaped_by_pose(predicted, measured[h], p.rim_shape_robust_k))
        stage->conics[h] = *fitted;
    }
  r.pose = stage->pose;
  for (int h = 0; h < 2; ++h) {
    rims[h] = ellipse_from_conic(stage->conics[h]);
    // A rim that is no ellipse pins no centre (the check then refuses it).
    if (!r.holes[h].faint)
      r.holes[h].centre_sigma_px = rims[h] ? centre_standard_error(*rims[h], measured[h])
                                           : std::numeric_limits<double>::infinity();
  }
  const cv::Vec3d line = camera_matrix(k).inv().t() * stage->pose.normal();
  for (int h = 0; h < 2; ++h) {
    const auto pole = pole_of_line(stage->conics[h], line);
    if (pole) r.holes[h].center_px = redistort(*pole, k);
  }
  r.center_model = "pole";
  return measured;
}

// --- the checks a found reply must pass ---------------------------------------

// A measured value against its limit: the margin 1 - value / limit (<= 0:
// the check fails). The confidence is the least margin over the checks.
struct Verdict {
  double confidence = 1;
  std::string failure;  // the first failed check, or ""
  void check(double value, double limit, const std::string& what, const char* unit = "") {
    const double margin = limit > 0 ? 1 - value / limit : -1;
    confidence = std::min(confidence, std::max(0.0, margin));
    if (margin <= 0 && failure.empty()) {
      char buf[200];
      std::snprintf(buf, sizeof buf, "%s %.3g%s (limit %.3g%s)", what.c_str(), value, unit, limit,
                    unit);
      failure = buf;
    }
  }
  // A measure that must reach `floor`: its margin is 1 - floor / value.
  void check_at_least(double value, double floor, const std::string& what) {
    const double margin = value > 0 ? 1 - floor / value : -1;
    confidence = std::min(confidence, std::max(0.0, margin));
    if (margin <= 0 && failure.empty()) {
      char buf[200];
      std::snprintf(buf, sizeof buf, "%s %.3g (at least %.3g)", what.c_str(), value, floor);
      failure = buf;
    }
  }
  void require(bool ok, const std::string& what) {
    if (!ok) {
      confidence = 0;
      if (failure.empty()) failure = what;
    }
  }
};

// Rim points (undistorted px) on the plate: the ray through each meets the
// plane of the pose; marker coordinates, mm.
std::vector<cv::Point2d> on_plate(const std::vector<cv::Point2d>& pts, const Intrinsics& k,
                                  const MarkerPoseEstimate& pose) {
  const cv::Matx33d R = pose.R(), Kinv = camera_matrix(k).inv();
  const cv::Vec3d n = pose.normal();
  std::vector<cv::Point2d> out;
  for (const auto& q : pts) {
    const cv::Vec3d ray = Kinv * cv::Vec3d(q.x, q.y, 1);
    const double denom = n.dot(ray);
    if (std::abs(denom) < 1e-9) continue;
    const cv::Vec3d x = R.t() * (ray * (n.dot(pose.tvec_mm) / denom) - pose.tvec_mm);
    out.push_back({x[0], x[1]});
  }
  return out;
}

// Kasa's algebraic circle fit: centre and radius.
std::optional<std::pair<cv::Point2d, double>> fit_circle(const std::vector<cv::Point2d>& pts) {
  if (pts.size() < 8) return std::nullopt;
  cv::Mat A(static_cast<int>(pts.size()), 3, CV_64F), b(static_cast<int>(pts.size()), 1, CV_64F);
  for (int i = 0; i < A.rows; ++i) {
    A.at<double>(i, 0) = pts[i].x;
    A.at<double>(i, 1) = pts[i].y;
    A.at<double>(i, 2) = 1;
    b.at<double>(i) = pts[i].x * pts[i].x + pts[i].y * pts[i].y;
  }
  cv::Mat x;
  if (!cv::solve(A, b, x, cv::DECOMP_SVD)) return std::nullopt;
  const cv::Point2d c(x.at<double>(0) / 2, x.at<double>(1) / 2);
  const double r2 = x.at<double>(2) + c.dot(c);
  if (r2 <= 0) return std::nullopt;
  return std::make_pair(c, std::sqrt(r2));
}

// What a found reply must show: each rim found round enough of the hole and
// fitted closely; with the intrinsics, the pose's distance and tilt in range,
// both rims close to the circles of the pose, and on the plate (the rims
// back-projected through the pose) each hole's radius and roundness and the
// two centres' spacing as the marker's geometry says. Without intrinsics: the
// pair's size ratio and spacing relative to its size.
// The checks on each rim alone (coverage, fit): they need no pose, so a pair
// that fails them is refused before the pose's cost.
void check_rims(Verdict& v, const DetectionResult& r, const DetectorParams& p) {
  for (int h = 0; h < 2; ++h) {
    const HoleDetection& d = r.holes[h];
    if (d.faint) {
      v.check_at_least(d.faint->significance, p.min_faint_significance,
                       d.role + " hole (faint): its rim's edge against the noise, sigmas");
      v.check_at_least(d.faint->spread, p.min_faint_spread,
                       d.role + " hole (faint): share of the sectors its edge spreads over");
      v.check(d.faint->centre_sigma_px, p.max_faint_centre_sigma_px,
              d.role + " hole (faint): its centre's standard error from its sectors' edges", " px");
      continue;
    }
    v.check(1 - d.coverage, 1 - p.min_rim_coverage,
            d.role + " hole: share of its circumference without rim points");
    v.check(d.fit_rms_px, p.max_rim_rms_px, d.role + " hole: rim fit rms", " px");
  }
}

// The two rims' image sizes against what any pose in the working range
// allows: the holes' depths differ by at most spacing sin(max_tilt), which at
// min_distance changes their image sizes' ratio by that over the distance,
// and each size may be off by max_size_error. Twice that is the bound: a
// pair beyond it cannot pass the checks at its pose (a shade's arc taken for
// a rim gives ratios of 0.6), so it is refused before the pose's cost.
void check_size_ratio_reachable(Verdict& v, const DetectionResult& r, const MarkerSpec& marker,
                                const DetectorParams& p) {
  const double ratio = std::sqrt(r.holes[0].area_px / r.holes[1].area_px);
  const double expected = marker.small().diameter_mm / marker.large().diameter_mm;
  const double depth_change =
      marker.spacing_mm * std::sin(p.max_tilt_deg * CV_PI / 180) / p.min_distance_mm;
  v.check(std::abs(ratio / expected - 1), 2 * (depth_change + 2 * p.max_size_error),
          "the rims' size ratio against the marker's, relative error");
}

Verdict verify(const DetectionResult& r, const std::array<std::vector<cv::Point2d>, 2>& measured,
               const MarkerSpec& marker, const std::optional<Intrinsics>& k,
               const DetectorParams& p) {
  Verdict v;
  check_rims(v, r, p);
  if (!r.pose || !k) {
    const double ratio = std::sqrt(r.holes[0].area_px / r.holes[1].area_px);
    const double expected = marker.small().diameter_mm / marker.large().diameter_mm;
    v.check(std::abs(ratio / expected - 1), 3 * p.max_size_error, "size ratio error");
    const double size =
        std::sqrt(r.holes[0].area_px / CV_PI) + std::sqrt(r.holes[1].area_px / CV_PI);
    const double spacing = cv::norm(r.holes[0].ellipse_center_px - r.holes[1].ellipse_center_px);
    const double expected_spacing =
        2 * marker.spacing_mm / (marker.small().diameter_mm + marker.large().diameter_mm);
    v.check(std::abs(spacing / size / expected_spacing - 1), p.spacing_tolerance,
            "spacing against the hole sizes, error");
    return v;
  }
  const MarkerPoseEstimate& pose = *r.pose;
  const double z = cv::norm(pose.tvec_mm);
  v.require(z >= p.min_distance_mm && z <= p.max_distance_mm,
            "the pose's distance " + std::to_string(static_cast<int>(z)) +
                " mm is outside the working range");
  const double tilt = tilt_deg(pose);
  v.require(tilt <= p.max_tilt_deg, "the pose's tilt " + std::to_string(static_cast<int>(tilt)) +
                                        " deg is beyond max_tilt_deg");
  v.check(pose.rms_px, p.max_pose_rms_px, "rims against the pose's circles: rms", " px");
  std::array<cv::Point2d, 2> centres;
  for (int h = 0; h < 2; ++h) {
    const double radius = (h == 0 ? marker.small() : marker.large()).diameter_mm / 2;
    const auto plate = on_plate(measured[h], *k, pose);
    const auto c = fit_circle(plate);
    v.require(c.has_value(), r.holes[h].role + " hole: too few rim points on the plate");
    if (!c) return v;
    centres[h] = c->first;
    v.check(std::abs(c->second / radius - 1), p.max_size_error,
            r.holes[h].role + " hole: radius on the plate, relative error");
    double ss = 0;
    for (const auto& q : plate) {
      const double e = cv::norm(q - c->first) - c->second;
      ss += e * e;
    }
    v.check(std::sqrt(ss / static_cast<double>(plate.size())) / radius, p.max_roundness,
            r.holes[h].role + " hole: roundness on the plate (rms / radius)");
  }
  v.check(std::abs(cv::norm(centres[1] - centres[0]) / marker.spacing_mm - 1), p.max_size_error,
          "hole spacing on the plate, relative error");
  // Each reported centre against the pose's image of that hole's centre: the
  // two circles of known sizes and spacing have four measurements more than
  // the pose has freedoms, so a rim pulled off (half of it on a wall's edge,
  // a shade's) shows as a centre the pose cannot place there.
  const cv::Matx33d R = pose.R();
  for (int h = 0; h < 2; ++h) {
    const double x = (h == 0 ? -0.5 : 0.5) * marker.spacing_mm;
    const cv::Vec3d c = camera_matrix(*k) * (R * cv::Vec3d(x, 0, 0) + pose.tvec_mm);
    const cv::Point2d at = redistort({c[0] / c[2], c[1] / c[2]}, *k);
    v.check(cv::norm(at - r.holes[h].center_px), p.max_centre_disagreement_px,
            r.holes[h].role + " hole: centre against the pose's image of it", " px");
    // A faint rim's own standard error is checked with its figures.
    if (!r.holes[h].faint)
      v.check(r.holes[h].centre_sigma_px, p.max_centre_sigma_px,
              r.holes[h].role + " hole: its centre's standard error from its rim's sectors", " px");
  }
  return v;
}

// The rim is the outermost edge (max_outer_edge_ratio): each 15-degree
// sector's mean grey profile across the rim, sampled through the lens when
// the rim is in undistorted coordinates; the strongest edge (|d/dr| over 2 px)
// from 3 px to max(11 px, a quarter of the radius) outside the rim, against
// the rim's own edge within 2 px of it, the median over the sectors. Returns
// the largest ratio over the sectors (0 when the rim cannot be sampled).
double outer_edge_ratio(const cv::Mat& gray, const EllipseParams& rim, const Intrinsics* lens) {
  constexpr int kSectors = 24;
  constexpr double kStep = 0.5, kInside = 2.0, kOuterFrom = detail::kOuterEdgeFrom;
  const double outer_to = detail::outer_edge_reach_px(rim);
  const int samples = static_cast<int>((kInside + outer_to + 1) / kStep) + 1;
  const int rays = std::clamp(static_cast<int>(rim.perimeter()), 48, 2048);
  std::vector<cv::Point2d> at;
  at.reserve(static_cast<std::size_t>(rays * samples));
  for (int i = 0; i < rays; ++i) {
    const double t = 2 * CV_PI * i / rays;
    const cv::Point2d foot = rim.at(t), normal = rim.normal_at(t);
    for (int j = 0; j < samples; ++j) at.push_back(foot + (-kInside - 1 + j * kStep) * normal);
  }
  if (lens) at = redistort(at, *lens);
  std::vector<std::vector<double>> mean(kSectors, std::vector<double>(samples, 0));
  std::vector<std::vector<int>> count(kSectors, std::vector<int>(samples, 0));
  for (int i = 0; i < rays; ++i) {
    const int sector = std::min(kSectors - 1, i * kSectors / rays);
    for (int j = 0; j < samples; ++j) {
      const cv::Point2d& q = at[static_cast<std::size_t>(i * samples + j)];
      const int x = static_cast<int>(std::floor(q.x)), y = static_cast<int>(std::floor(q.y));
      if (x < 0 || y < 0 || x + 1 >= gray.cols || y + 1 >= gray.rows) continue;
      const double fx = q.x - x, fy = q.y - y;
      const uchar* r0 = gray.ptr<uchar>(y) + x;
      const uchar* r1 = gray.ptr<uchar>(y + 1) + x;
      mean[sector][j] +=
          (1 - fy) * ((1 - fx) * r0[0] + fx * r0[1]) + fy * ((1 - fx) * r1[0] + fx * r1[1]);
      ++count[sector][j];
    }
  }
  std::vector<double> rim_edge, outer_edge;
  const int half = static_cast<int>(1 / kStep);  // |d/dr| over 2 px
  for (int s = 0; s < kSectors; ++s) {
    if (*std::min_element(count[s].begin(), count[s].end()) == 0) continue;
    double at_rim = 0, outside = 0;
    for (int j = half; j + half < samples; ++j) {
      const double d = std::abs(mean[s][j + half] / count[s][j + half] -
                                mean[s][j - half] / count[s][j - half]) /
                       2;
      const double r = -kInside - 1 + j * kStep;
      if (std::abs(r) <= kInside) at_rim = std::max(at_rim, d);
      if (r >= kOuterFrom && r <= outer_to) outside = std::max(outside, d);
    }
    rim_edge.push_back(at_rim);
    outer_edge.push_back(outside);
  }
  if (rim_edge.size() < kSectors / 2) return 0;
  std::vector<double> sorted = rim_edge;
  std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
  const double typical = std::max(sorted[sorted.size() / 2], 1e-3);
  return *std::max_element(outer_edge.begin(), outer_edge.end()) / typical;
}

cv::Mat to_gray8(const cv::Mat& image) {
  cv::Mat gray;
  if (image.channels() == 3) {
    cv::cvtColor(image, gray, cv::COLOR_BGR2GRAY);
  } else if (image.channels() == 4) {
    cv::cvtColor(image, gray, cv::COLOR_BGRA2GRAY);
  } else {
    gray = image;
  }
  if (gray.depth() == CV_16U) gray.convertTo(gray, CV_8U, 1.0 / 256);
  return gray;
}

}  // namespace

Intrinsics default_intrinsics(const CameraDefaults& c) {
  Intrinsics k;
  k.width = c.width_px;
  k.height = c.height_px;
  k.fx = k.fy = c.focal_px;
  k.cx = (c.width_px - 1) / 2.0;
  k.cy = (c.height_px - 1) / 2.0;
  return k;
}

Detector::Detector(MechaTagConfig config)
    : config_(std::move(config)),
      loop_hint_(std::make_shared<std::atomic<int>>(kNoLoopHint)),
      circles_first_(std::make_shared<std::atomic<bool>>(false)) {}

namespace {

// One candidate pair of refined rims: the pose, the centres and the checks.
// The wall-aware pose is for rims from the contours' gradient maxima, where
// the wall's far edge merges with the rim's; the rays take the outermost edge.
DetectionResult evaluate(const DetectionResult& base, std::array<RefinedHole, 2> holes,
                         const MechaTagConfig& config, const std::optional<Intrinsics>& intrinsics,
                         bool from_contours, const cv::Mat& gray) {
  DetectionResult r = base;
  const DetectorParams& p = config.detector;
  holes[0].detection.role = config.marker.small().role;
  holes[1].detection.role = config.marker.large().role;
  r.holes = {holes[0].detection, holes[1].detection};
  // Refused on its rims alone: the same verdict as after the pose, without it.
  Verdict rims_alone;
  check_rims(rims_alone, r, p);
  if (intrinsics && p.pose) check_size_ratio_reachable(rims_alone, r, config.marker, p);
  if (!rims_alone.failure.empty()) {
    r.confidence = rims_alone.confidence;
    r.failure = rims_alone.failure;
    return r;
  }
  const auto t = Clock::now();
  std::array<std::vector<cv::Point2d>, 2> measured{r.holes[0].rim_points, r.holes[1].rim_points};
  // The rims the centres come from: undistorted with the pose, else the
  // free ellipses in the image.
  std::array<std::optional<EllipseParams>, 2> rims{r.holes[0].ellipse, r.holes[1].ellipse};
  const bool undistorted = intrinsics && p.pose;
  if (undistorted)
    measured =
        correct_for_perspective(r, holes, config.marker, *intrinsics, p, from_contours, rims);
  Verdict v = verify(r, measured, config.marker, intrinsics, p);
  if (v.failure.empty())
    for (int h = 0; h < 2; ++h)
      if (rims[h])
        v.check(r.holes[h].faint
                    ? r.holes[h].faint->outer_edge_ratio
                    : outer_edge_ratio(gray, *rims[h], undistorted ? &*intrinsics : nullptr),
                p.max_outer_edge_ratio,
                r.holes[h].role + " hole: an edge outside the rim against the rim's, ratio");
  r.times.pose_ms += ms_since(t);
  r.confidence = v.confidence;
  if (!v.failure.empty()) {
    r.failure = v.failure;
  } else if (v.confidence < p.min_confidence) {
    char buf[120];
    std::snprintf(buf, sizeof buf, "confidence %.3f below min_confidence %.3f", v.confidence,
                  p.min_confidence);
    r.failure = buf;
  } else {
    r.found = true;
  }
  return r;
}

// Two refined rims, small first by their measured size.
std::optional<std::array<RefinedHole, 2>> ordered(std::optional<RefinedHole> a,
                                                  std::optional<RefinedHole> b) {
  if (!a || !b) return std::nullopt;
  if (a->detection.area_px > b->detection.area_px) std::swap(a, b);
  return std::array<RefinedHole, 2>{std::move(*a), std::move(*b)};
}

}  // namespace

DetectionResult Detector::detect(const cv::Mat& image,
                                 const std::optional<Intrinsics>& intrinsics) const {
  const auto t0 = Clock::now();
  DetectionResult r;
  const DetectorParams& p = config_.detector;
  if (image.empty() || (image.depth() != CV_8U && image.depth() != CV_16U)) {
    r.failure = "not an 8- or 16-bit image";
    return r;
  }
  const cv::Mat gray = to_gray8(image);
  cv::Mat coarse = gray;
  for (int l = 0; l < p.coarse_levels; ++l) cv::pyrDown(coarse, coarse);
  const double scale = static_cast<double>(gray.cols) / coarse.cols;
  r.times.preprocess_ms = ms_since(t0);

  // When no candidate passes, the reply gives the first refused one's reason.
  std::string failure;
  auto done = [&](DetectionResult out) {
    out.times.total_ms = ms_since(t0);
    if (!out.found) {
      out.holes.clear();
      out.pose.reset();
      out.failure = failure.empty() ? "no hole pair passed the evaluation" : failure;
    }
    return out;
  };
  auto consider = [&](std::optional<std::array<RefinedHole, 2>> holes, double subpixel_ms,
                      const char* seed) {
    r.times.subpixel_ms += subpixel_ms;
    if (!holes) {
      if (failure.empty()) failure = "the sub-pixel rim fit failed";
      return false;
    }
    DetectionResult c =
        evaluate(r, std::move(*holes), config_, intrinsics, std::string(seed) == "contours", gray);
    r.times.pose_ms = c.times.pose_ms;
    if (c.found) {
      r = std::move(c);
      r.seed = seed;
      return true;
    }
    if (failure.empty()) failure = c.failure;
    r.confidence = std::max(r.confidence, c.confidence);
    return false;
  };
  // A seed pair's rims along rays, polarity-free; when they fail the checks,
  // once more smoothed along the rim rim_low_contrast_factor times as much (a
  // faint grey disc under noise: a few grey levels of edge against a noise
  // sigma of ten).
  DetectorParams smoother = p;
  smoother.rim_tangential_sigma_px *= p.rim_low_contrast_factor;
  const DetectorParams& smooth = smoother;
  // Holes whose rims passed their own checks in a refused pair: their
  // partners are searched from the marker's geometry when every seed fails.
  std::vector<RefinedHole> anchors;
  auto note_anchor = [&](const std::optional<RefinedHole>& h) {
    if (!h || !p.anchor_partners || anchors.size() >= kMaxAnchors) return;
    const HoleDetection& d = h->detection;
    if (d.coverage < p.min_rim_coverage || d.fit_rms_px > p.max_rim_rms_px) return;
    const bool known = std::any_of(anchors.begin(), anchors.end(), [&](const RefinedHole& a) {
      return cv::norm(a.detection.ellipse.center - d.ellipse.center) < d.ellipse.b / 2;
    });
    if (!known) anchors.push_back(*h);
  };
  // The votes' pairs share circles, and each pair refined its circles' rims
  // again; a rim depends only on its seed and the parameters, so each is
  // refined once a frame.
  struct RefinedSeed {
    EllipseParams seed;
    const DetectorParams* params;
    std::optional<RefinedHole> hole;
  };
  std::vector<RefinedSeed> refined_seeds;
  auto refine = [&](const EllipseParams& e, const DetectorParams& q) {
    for (const RefinedSeed& m : refined_seeds)
      if (m.params == &q && m.seed.center == e.center && m.seed.a == e.a && m.seed.b == e.b &&
          m.seed.angle_deg == e.angle_deg)
        return m.hole;
    refined_seeds.push_back({e, &q, refine_hole_on_rays(gray, e, q)});
    return refined_seeds.back().hole;
  };
  auto on_rays = [&](const SeedPair& s, const char* seed) {
    for (const DetectorParams* q : {&p, &smooth}) {
      const auto t_rays = Clock::now();
      auto small = refine(s.small, *q);
      auto large = refine(s.large, *q);
      // A clean rim is an anchor even when its partner's refinement failed.
      note_anchor(small);
      note_anchor(large);
      auto holes = ordered(std::move(small), std::move(large));
      // Faint holes were smoothed that much already: the retry would find
      // the same rims.
      const bool smoothed_enough =
          holes && std::min((*holes)[0].tangential_sigma_px, (*holes)[1].tangential_sigma_px) >=
                       smooth.rim_tangential_sigma_px;
      if (consider(std::move(holes), ms_since(t_rays), seed)) return true;
      if (p.rim_low_contrast_factor <= 1 || smoothed_enough) break;
    }
    return false;
  };
  // Circles voted on the reduced image, their rims along rays.
  bool circles_tried = false;
  auto on_circles = [&] {
    circles_tried = true;
    const auto t_vote = Clock::now();
    const double focal = intrinsics ? intrinsics->fx : config_.camera.focal_px;
    const auto seeds = circle_seed_pairs(coarse, scale, focal, config_.marker, p);
    r.times.loop_ms += ms_since(t_vote);
    for (const auto& s : seeds)
      if (on_rays(s, "circles")) return true;
    return false;
  };
  // Every seed failed: each anchor with the partners the geometry places
  // round it (the anchor's rim as refined; the partner's along rays).
  auto on_anchors_partners = [&] {
    for (std::size_t i = 0; i < anchors.size(); ++i) {
      const RefinedHole& anchor = anchors[i];
      const EllipseParams& e = anchor.detection.ellipse;
      for (const SeedPair& s : partners_of_rim(coarse, e, scale, config_.marker, p)) {
        const EllipseParams& partner =
            cv::norm(s.small.center - e.center) < cv::norm(s.large.center - e.center) ? s.large
                                                                                      : s.small;
        const auto t_rays = Clock::now();
        auto refined = refine(partner, p);
        // A partner refined onto the anchor itself is no pair.
        if (refined && cv::norm(refined->detection.ellipse.center - e.center) < e.b) continue;
        if (consider(ordered(anchor, std::move(refined)), ms_since(t_rays), "anchor partner"))
          return true;
        if (!p.faint_partners || anchor.detection.coverage < p.min_faint_anchor_coverage) continue;
        const auto t_faint = Clock::now();
        if (consider(ordered(anchor, faint_partner(gray, e, partner)), ms_since(t_faint),
                     "faint partner"))
          return true;
      }
    }
    return false;
  };
  // Frames from one camera change little: when the circles found the marker
  // last time (the loop's contours did not), they are tried first, before the
  // loop's climb through its thresholds finds nothing again.
  if (p.circle_seeds && circles_first_->load(std::memory_order_relaxed)) {
    if (on_circles()) return done(r);
    circles_first_->store(false, std::memory_order_relaxed);
  }

  auto t = Clock::now();
  LoopOutcome loop = run_loops(coarse, scale, config_, *loop_hint_, r);
  r.times.loop_ms += ms_since(t);
  r.threshold = loop.threshold;
  // The loop's pair by the gradient maxima round its contours' ellipses.
  auto on_contours = [&] {
    const auto t_contours = Clock::now();
    auto small = refine_hole(gray, loop.pair->small, scale, p);
    auto large = refine_hole(gray, loop.pair->large, scale, p);
    std::optional<std::array<RefinedHole, 2>> holes;
    if (small && large) holes = std::array<RefinedHole, 2>{std::move(*small), std::move(*large)};
    return consider(std::move(holes), ms_since(t_contours), "contours");
  };
  if (loop.pair) {
    const SeedPair from_loop{ellipse_of_contour(loop.pair->small.contour, scale),
                             ellipse_of_contour(loop.pair->large.contour, scale)};
    if (p.rays_first && p.circle_seeds && on_rays(from_loop, "loop rays")) return done(r);
    if (p.contour_rims && on_contours()) return done(r);
    if (!p.rays_first && p.circle_seeds && on_rays(from_loop, "loop rays")) return done(r);
  }
  if (p.circle_seeds && !circles_tried && on_circles()) {
    circles_first_->store(true, std::memory_order_relaxed);
    return done(r);
  }
  if (p.circle_seeds) on_anchors_partners();
  return done(r);
}

proto::MechaTagResult to_proto(const DetectionResult& r) {
  proto::MechaTagResult out;
  out.found = r.found;
  for (const auto& h : r.holes) {
    if (!r.found) break;  // a refused candidate's holes are never sent
    proto::HoleResult hr;
    hr.role = h.role;
    hr.center_px = {h.center_px.x, h.center_px.y};
    hr.area_px = h.area_px;
    hr.circularity = h.circularity;
    hr.eccentricity = h.eccentricity;
    out.holes.push_back(hr);
  }
  if (r.pose && r.found) {
    proto::MarkerPose mp;
    mp.rvec = {r.pose->rvec[0], r.pose->rvec[1], r.pose->rvec[2]};
    mp.tvec_mm = {r.pose->tvec_mm[0], r.pose->tvec_mm[1], r.pose->tvec_mm[2]};
    out.pose = mp;
  }
  out.iterations = r.iterations;
  out.elapsed_ms = r.times.total_ms;
  out.confidence = r.confidence;
  return out;
}

}  // namespace raf::mechatag
