#include "raf/camera/marker_rescue.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <opencv2/imgproc.hpp>

namespace raf::camera {

namespace {

// Sample offsets around a cell's centre, in cells: the centre third of the
// cell, where a blurred edge reaches least.
constexpr float kOffsets[3] = {-0.2f, 0.0f, 0.2f};

// Clamped to the image: the callers check that the marker lies inside it,
// this keeps a degenerate homography from reading outside.
float bilinear(const cv::Mat& gray, float x, float y) {
  if (!(x >= 0)) x = 0;
  if (!(y >= 0)) y = 0;
  x = std::min(x, float(gray.cols - 2));
  y = std::min(y, float(gray.rows - 2));
  const int x0 = int(std::floor(x)), y0 = int(std::floor(y));
  const float fx = x - float(x0), fy = y - float(y0);
  const std::uint8_t* r0 = gray.ptr<std::uint8_t>(y0);
  const std::uint8_t* r1 = gray.ptr<std::uint8_t>(y0 + 1);
  return (1 - fy) * ((1 - fx) * float(r0[x0]) + fx * float(r0[x0 + 1])) +
         fy * ((1 - fx) * float(r1[x0]) + fx * float(r1[x0 + 1]));
}

// The marker's squares in canonical units (n cells a side, the quad's first
// corner at (0, 0), x along its first edge) mapped into the image.
struct CellSampler {
  const cv::Mat& gray;
  cv::Matx33d h;

  cv::Point2f map(double u, double v) const {
    const cv::Vec3d p = h * cv::Vec3d(u, v, 1);
    return {float(p[0] / p[2]), float(p[1] / p[2])};
  }
  bool inside(double u, double v) const {
    const cv::Point2f p = map(u, v);
    return p.x >= 1 && p.y >= 1 && p.x < float(gray.cols - 2) && p.y < float(gray.rows - 2);
  }
  // Mean grey of a 3 x 3 grid around the centre of cell (row i, column j).
  float cell(int i, int j) const {
    float sum = 0;
    for (float dv : kOffsets)
      for (float du : kOffsets) {
        const cv::Point2f p = map(j + 0.5 + du, i + 0.5 + dv);
        sum += bilinear(gray, p.x, p.y);
      }
    return sum / 9;
  }
};

// Least-squares plane g = a + b u + c v through samples (u, v, g).
struct Plane {
  double a = 0, b = 0, c = 0;
  double at(double u, double v) const { return a + b * u + c * v; }
};

Plane fit_plane(const std::vector<cv::Vec3d>& samples) {
  cv::Mat m(int(samples.size()), 3, CV_64F), g(int(samples.size()), 1, CV_64F);
  for (int k = 0; k < m.rows; ++k) {
    m.at<double>(k, 0) = 1;
    m.at<double>(k, 1) = samples[std::size_t(k)][0];
    m.at<double>(k, 2) = samples[std::size_t(k)][1];
    g.at<double>(k) = samples[std::size_t(k)][2];
  }
  cv::Mat x;
  cv::solve(m, g, x, cv::DECOMP_SVD);
  return {x.at<double>(0), x.at<double>(1), x.at<double>(2)};
}

double signed_area(const Quad& q) {
  double s = 0;
  for (int i = 0; i < 4; ++i) {
    const cv::Point2f &a = q[std::size_t(i)], &b = q[std::size_t((i + 1) % 4)];
    s += double(a.x) * b.y - double(b.x) * a.y;
  }
  return s / 2;
}

double mean_side(const Quad& q) {
  double s = 0;
  for (int i = 0; i < 4; ++i) s += cv::norm(q[std::size_t(i)] - q[std::size_t((i + 1) % 4)]);
  return s / 4;
}

cv::Point2f centre(const Quad& q) {
  return (q[0] + q[1] + q[2] + q[3]) * 0.25f;
}

bool contains(const Quad& q, cv::Point2f p) {
  const std::vector<cv::Point2f> poly(q.begin(), q.end());
  return cv::pointPolygonTest(poly, p, false) >= 0;
}

// cornerSubPix on the quad's corners, with a window within one cell of a
// small marker (as the detector refines its own corners).
Quad refined(const cv::Mat& gray, const Quad& q) {
  const int half = std::clamp(int(mean_side(q) / 10.0), 2, 6);
  std::vector<cv::Point2f> pts(q.begin(), q.end());
  for (const auto& p : pts)
    if (p.x < half + 1 || p.y < half + 1 || p.x >= gray.cols - half - 1 ||
        p.y >= gray.rows - half - 1)
      return q;
  cv::cornerSubPix(gray, pts, cv::Size(half, half), cv::Size(-1, -1),
                   cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 30, 0.01));
  return {pts[0], pts[1], pts[2], pts[3]};
}

}  // namespace

std::string to_string(QuadReading::Outcome outcome) {
  switch (outcome) {
    case QuadReading::Outcome::Read:
      return "read";
    case QuadReading::Outcome::TooSmall:
      return "too small";
    case QuadReading::Outcome::NotConvex:
      return "not convex";
    case QuadReading::Outcome::OutsideImage:
      return "outside the image";
    case QuadReading::Outcome::LowContrast:
      return "low contrast";
    case QuadReading::Outcome::Border:
      return "border not black";
    case QuadReading::Outcome::QuietZone:
      return "quiet zone not white";
    case QuadReading::Outcome::Code:
      return "no code word near enough";
  }
  return "?";
}

MarkerRescue::MarkerRescue(const cv::Ptr<cv::aruco::Dictionary>& dictionary,
                           RescueSettings settings)
    : bits_(dictionary->markerSize), settings_(settings) {
  const int n = bits_;
  CV_Assert(n >= 3 && n * n <= 64);
  // The code words as drawn (one pixel per cell), so that they are what is
  // printed; then their four quarter turns.
  for (int id = 0; id < dictionary->bytesList.rows; ++id) {
    cv::Mat img;
    dictionary->drawMarker(id, n + 2, img, 1);
    for (int r = 0; r < 4; ++r) {
      // Seen from corner r of the marker (the quad's first corner on the
      // marker's corner r), cell (i, j) of the reading is the marker's cell
      // after r counter-clockwise quarter turns.
      std::uint64_t code = 0;
      for (int i = 0; i < n; ++i)
        for (int j = 0; j < n; ++j) {
          int si = i, sj = j;
          for (int k = 0; k < r; ++k) {  // rot90ccw: out[i][j] = in[j][n - 1 - i]
            const int ti = sj, tj = n - 1 - si;
            si = ti, sj = tj;
          }
          if (img.at<std::uint8_t>(si + 1, sj + 1) > 127) code |= std::uint64_t(1) << (i * n + j);
        }
      codes_.push_back(code);
    }
  }
  min_distance_ = n * n;
  for (std::size_t a = 0; a < codes_.size(); ++a)
    for (std::size_t b = a + 1; b < codes_.size(); ++b)
      min_distance_ = std::min(min_distance_, std::popcount(codes_[a] ^ codes_[b]));
  correctable_ = std::max(0, std::min(settings_.max_bit_errors, (min_distance_ - 1) / 2));
}

QuadReading MarkerRescue::read(const cv::Mat& gray, const Quad& quad) const {
  CV_Assert(gray.type() == CV_8UC1);
  // cv::aruco's order turns clockwise on the image (y down): positive area.
  if (signed_area(quad) >= 0) return read_oriented(gray, quad);
  return read_oriented(gray, {quad[0], quad[3], quad[2], quad[1]});
}

QuadReading MarkerRescue::read_oriented(const cv::Mat& gray, const Quad& quad) const {
  QuadReading out;
  out.outcome = QuadReading::Outcome::TooSmall;
  if (!(mean_side(quad) >= settings_.min_side_px)) return out;
  out.outcome = QuadReading::Outcome::NotConvex;
  if (!cv::isContourConvex(std::vector<cv::Point2f>(quad.begin(), quad.end()))) return out;
  const int n = bits_ + 2;
  const float nf = float(n);
  const cv::Point2f canon[4] = {{0, 0}, {nf, 0}, {nf, nf}, {0, nf}};
  const cv::Point2f image[4] = {quad[0], quad[1], quad[2], quad[3]};
  const CellSampler s{gray, cv::Matx33d(cv::getPerspectiveTransform(canon, image))};
  // The ring of quiet-zone cells around the marker must be in the image.
  out.outcome = QuadReading::Outcome::OutsideImage;
  for (const auto& [u, v] : {std::pair(-1.0, -1.0), std::pair(n + 1.0, -1.0),
                             std::pair(n + 1.0, n + 1.0), std::pair(-1.0, n + 1.0)})
    if (!s.inside(u, v)) return out;

  std::vector<cv::Vec3d> black, white;
  for (int i = -1; i <= n; ++i)
    for (int j = -1; j <= n; ++j) {
      const bool ring = i == -1 || j == -1 || i == n || j == n;
      const bool border = !ring && (i == 0 || j == 0 || i == n - 1 || j == n - 1);
      if (ring || border) (ring ? white : black).push_back({j + 0.5, i + 0.5, s.cell(i, j)});
    }
  const Plane dark = fit_plane(black), light = fit_plane(white);
  auto threshold = [&](double u, double v) { return (dark.at(u, v) + light.at(u, v)) / 2; };
  auto contrast = [&](double u, double v) { return light.at(u, v) - dark.at(u, v); };
  out.contrast = contrast(n / 2.0, n / 2.0);
  out.outcome = QuadReading::Outcome::LowContrast;
  for (const auto& [u, v] :
       {std::pair(0.0, 0.0), std::pair(double(n), 0.0), std::pair(double(n), double(n)),
        std::pair(0.0, double(n)), std::pair(n / 2.0, n / 2.0)})
    if (!(contrast(u, v) >= settings_.min_contrast)) return out;
  out.outcome = QuadReading::Outcome::Border;
  for (const cv::Vec3d& b : black)
    if (!(b[2] < threshold(b[0], b[1]))) return out;
  out.outcome = QuadReading::Outcome::QuietZone;
  for (const cv::Vec3d& w : white)
    if (!(w[2] > threshold(w[0], w[1]))) return out;

  std::uint64_t observed = 0, uncertain = 0;
  for (int i = 0; i < bits_; ++i)
    for (int j = 0; j < bits_; ++j) {
      const double u = j + 1.5, v = i + 1.5;
      const double g = s.cell(i + 1, j + 1), t = threshold(u, v);
      const std::uint64_t bit = std::uint64_t(1) << (i * bits_ + j);
      if (g > t) observed |= bit;
      if (std::abs(g - t) < settings_.uncertain_fraction * contrast(u, v)) uncertain |= bit;
    }
  int best = bits_ * bits_ + 1, second = best;
  std::size_t best_index = 0;
  for (std::size_t k = 0; k < codes_.size(); ++k) {
    const int d = std::popcount(observed ^ codes_[k]);
    if (d < best) {
      second = best;
      best = d;
      best_index = k;
    } else if (d < second) {
      second = d;
    }
  }
  out.bit_errors = best;
  out.second_best = second;
  out.outcome = QuadReading::Outcome::Code;
  // Only cells that read close to their threshold may be corrected, and the
  // best code word must be the only one that near.
  const bool confident_miss = ((observed ^ codes_[best_index]) & ~uncertain) != 0;
  if (best > correctable_ || confident_miss || second <= 2 * correctable_) return out;
  const int r = int(best_index % 4);
  out.id = int(best_index / 4);
  for (int m = 0; m < 4; ++m) out.corners[std::size_t(m)] = quad[std::size_t((m - r + 4) % 4)];
  out.outcome = QuadReading::Outcome::Read;
  return out;
}

// A contour traced on a blurred marker lies inside or outside its true
// edge by a fraction of a cell, depending on the threshold; its corners are
// integer pixels. The quad is read as given, with its corners refined, and
// grown and shrunk by a sixth of a cell about its centre; every reading is
// as strict as the first.
QuadReading MarkerRescue::read_candidate(const cv::Mat& gray, const Quad& quad) const {
  QuadReading first = read(gray, quad);
  if (first.ok() || first.outcome == QuadReading::Outcome::TooSmall ||
      first.outcome == QuadReading::Outcome::NotConvex ||
      first.outcome == QuadReading::Outcome::OutsideImage)
    return first;
  const Quad fine = refined(gray, quad);
  const double step = 1.0 / (6.0 * (bits_ + 2));
  for (const Quad& base : {quad, fine})
    for (double scale : {1.0, 1 + step, 1 - step}) {
      if (&base == &quad && scale == 1.0) continue;
      Quad q;
      const cv::Point2f c = centre(base);
      for (int i = 0; i < 4; ++i) q[std::size_t(i)] = c + (base[std::size_t(i)] - c) * float(scale);
      const QuadReading r = read(gray, q);
      if (r.ok()) return r;
    }
  return first;
}

std::vector<RescuedMarker> MarkerRescue::rescue(const cv::Mat& gray,
                                                const std::vector<Quad>& candidates,
                                                const std::vector<Quad>& found_corners,
                                                const std::vector<int>& found_ids) const {
  std::vector<RescuedMarker> got;
  for (const Quad& q : candidates) {
    // A candidate on a marker already found (its inner cells, or a contour
    // around it) is not another marker.
    const cv::Point2f c = centre(q);
    const bool on_found =
        std::any_of(found_corners.begin(), found_corners.end(),
                    [&](const Quad& f) { return contains(f, c) || contains(q, centre(f)); });
    if (on_found) continue;
    const QuadReading r = read_candidate(gray, q);
    if (r.ok()) got.push_back({r.id, r.corners, r.bit_errors});
  }
  // Each id once in a frame: an id already found, or read at two places,
  // is dropped; the same marker read from two candidates is kept once.
  std::vector<RescuedMarker> out;
  for (std::size_t a = 0; a < got.size(); ++a) {
    const RescuedMarker& m = got[a];
    if (std::find(found_ids.begin(), found_ids.end(), m.id) != found_ids.end()) continue;
    bool keep = true;
    for (std::size_t b = 0; b < got.size() && keep; ++b) {
      if (b == a || got[b].id != m.id) continue;
      const bool same_place =
          cv::norm(centre(got[b].corners) - centre(m.corners)) < 0.5 * mean_side(m.corners);
      // The first reading of one place is kept; an id read at two places is not.
      if (!same_place || b < a) keep = false;
    }
    if (keep) out.push_back(m);
  }
  return out;
}

}  // namespace raf::camera
