// Image patches with one ArUco marker (any dictionary) for the rescue tests:
// the marker with a white quiet zone warped onto a background at 4x and
// shrunk with INTER_AREA (so that small cells are averaged, not aliased),
// then optionally occluded, lit unevenly, blurred, noised and JPEG'd.
#pragma once

#include <opencv2/aruco.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <random>
#include <vector>

#include "raf/camera/marker_rescue.hpp"

namespace raf::camera::test {

struct PatchLook {
  double blur_sigma_px = 0;  // Gaussian after shrinking
  double noise_dn = 0;
  int jpeg_quality = 0;    // 0: none
  double light_slope = 0;  // relative change of the light across the patch
  double occlude = 0;      // fraction of the marker's side covered by a grey bar (0: none)
  int occluder_grey = 128;
};

struct Patch {
  cv::Mat gray;
  Quad corners;  // the marker's own corners (TL, TR, BR, BL)
};

// A patch of `size` px with the marker's outer corners at `corners`,
// over `background` (CV_8UC1 of the same size, or empty: light grey).
inline Patch marker_patch(const cv::Ptr<cv::aruco::Dictionary>& dict, int id, const Quad& corners,
                          int size, const PatchLook& look, std::mt19937& rng,
                          const cv::Mat& background = {}) {
  constexpr int kUp = 4;
  const int cells = dict->markerSize + 2, cell_px = 12, quiet = 2 * cell_px;
  cv::Mat marker;
  dict->drawMarker(id, cells * cell_px, marker, 1);
  cv::copyMakeBorder(marker, marker, quiet, quiet, quiet, quiet, cv::BORDER_CONSTANT, 255);
  const float m0 = float(quiet) - 0.5f, m1 = float(quiet + cells * cell_px) - 0.5f;
  const cv::Point2f src[4] = {{m0, m0}, {m1, m0}, {m1, m1}, {m0, m1}};
  cv::Point2f dst[4];
  for (int i = 0; i < 4; ++i)  // pixel centres: x_up + 0.5 = kUp (x + 0.5)
    dst[i] =
        (corners[std::size_t(i)] + cv::Point2f(0.5f, 0.5f)) * float(kUp) - cv::Point2f(0.5f, 0.5f);
  const cv::Mat h = cv::getPerspectiveTransform(src, dst);
  cv::Mat big;
  if (background.empty())
    big = cv::Mat(size * kUp, size * kUp, CV_8UC1, cv::Scalar(200));
  else
    cv::resize(background, big, cv::Size(size * kUp, size * kUp), 0, 0, cv::INTER_LINEAR);
  cv::warpPerspective(marker, big, h, big.size(), cv::INTER_LINEAR, cv::BORDER_TRANSPARENT);
  if (look.occlude > 0) {
    // A bar over one side of the marker, as an arm or a robot's edge.
    std::vector<cv::Point> poly;
    const int side = std::uniform_int_distribution<int>(0, 3)(rng);
    const cv::Point2f a = dst[side], b = dst[(side + 1) % 4], c = dst[(side + 2) % 4],
                      d = dst[(side + 3) % 4];
    const float f = float(look.occlude);
    for (const cv::Point2f& p : {a, b, b + (c - b) * f, a + (d - a) * f})
      poly.emplace_back(cv::Point(int(std::lround(p.x)), int(std::lround(p.y))));
    // The bar reaches out beyond the marker's side.
    const cv::Point2f out = (a - d) * 0.3f;
    poly[0] += cv::Point(int(out.x), int(out.y));
    poly[1] += cv::Point(int(out.x), int(out.y));
    cv::fillConvexPoly(big, poly, cv::Scalar(look.occluder_grey));
  }
  Patch p;
  cv::resize(big, p.gray, cv::Size(size, size), 0, 0, cv::INTER_AREA);
  if (look.light_slope != 0) {
    cv::Mat f;
    p.gray.convertTo(f, CV_32F);
    for (int y = 0; y < size; ++y)
      for (int x = 0; x < size; ++x)
        f.at<float>(y, x) *= float(1 - look.light_slope * (x + 0.5 * y) / (1.5 * size));
    f.convertTo(p.gray, CV_8U);
  }
  if (look.blur_sigma_px > 0) cv::GaussianBlur(p.gray, p.gray, cv::Size(), look.blur_sigma_px);
  if (look.noise_dn > 0) {
    cv::Mat n(p.gray.size(), CV_32F), f;
    std::normal_distribution<float> normal(0, float(look.noise_dn));
    for (int y = 0; y < n.rows; ++y)
      for (int x = 0; x < n.cols; ++x) n.at<float>(y, x) = normal(rng);
    p.gray.convertTo(f, CV_32F);
    f += n;
    f.convertTo(p.gray, CV_8U);
  }
  if (look.jpeg_quality > 0) {
    std::vector<std::uint8_t> bytes;
    cv::imencode(".jpg", p.gray, bytes, {cv::IMWRITE_JPEG_QUALITY, look.jpeg_quality});
    p.gray = cv::imdecode(bytes, cv::IMREAD_GRAYSCALE);
  }
  p.corners = corners;
  return p;
}

// A random convex quad of mean side about `side` px centred in a patch of
// `size` px: a square turned by a random angle, each corner moved by up to
// `jitter` of the side (perspective).
inline Quad random_quad(double side, int size, double jitter, std::mt19937& rng) {
  std::uniform_real_distribution<double> angle(0, 2 * CV_PI), u(-1, 1);
  const double a = angle(rng), c = size / 2.0;
  Quad q;
  for (int i = 0; i < 4; ++i) {
    const double t = a + i * CV_PI / 2;
    q[std::size_t(i)] =
        cv::Point2f(float(c + side / std::sqrt(2.0) * std::cos(t) + jitter * side * u(rng)),
                    float(c + side / std::sqrt(2.0) * std::sin(t) + jitter * side * u(rng)));
  }
  return q;
}

}  // namespace raf::camera::test
