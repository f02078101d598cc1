#include "raygrid.hpp"

#include <cmath>
#include <opencv2/core/utility.hpp>

namespace raf::sim {

std::array<double, 5> lens_of(const Intrinsics& in) {
  std::array<double, 5> k{};
  for (std::size_t i = 0; i < k.size() && i < in.dist.size(); ++i) k[i] = in.dist[i];
  return k;
}

cv::Vec2d distort_normalized(const std::array<double, 5>& k, const cv::Vec2d& p) {
  const double x = p[0], y = p[1];
  const double r2 = x * x + y * y;
  const double radial = 1 + r2 * (k[0] + r2 * (k[1] + r2 * k[4]));
  return {x * radial + 2 * k[2] * x * y + k[3] * (r2 + 2 * x * x),
          y * radial + k[2] * (r2 + 2 * y * y) + 2 * k[3] * x * y};
}

bool undistort_normalized(const std::array<double, 5>& k, const cv::Vec2d& target, cv::Vec2d& out) {
  cv::Vec2d p = target;
  for (int iter = 0; iter < 30; ++iter) {
    const double x = p[0], y = p[1];
    const double r2 = x * x + y * y;
    const double radial = 1 + r2 * (k[0] + r2 * (k[1] + r2 * k[4]));
    const double g = k[0] + 2 * k[1] * r2 + 3 * k[4] * r2 * r2;  // d radial / d r2
    const cv::Vec2d f = distort_normalized(k, p) - target;
    if (std::abs(f[0]) + std::abs(f[1]) < 1e-14) {
      out = p;
      return true;
    }
    const double a = radial + 2 * g * x * x + 2 * k[2] * y + 6 * k[3] * x;
    const double b = 2 * g * x * y + 2 * k[2] * x + 2 * k[3] * y;
    const double d = radial + 2 * g * y * y + 6 * k[2] * y + 2 * k[3] * x;
    const double det = a * d - b * b;
    if (std::abs(det) < 1e-12) return false;
    p[0] -= (d * f[0] - b * f[1]) / det;
    p[1] -= (a * f[1] - b * f[0]) / det;
  }
  out = p;
  return cv::norm(distort_normalized(k, p) - target) < 1e-10;
}

RayGrid::RayGrid(const Intrinsics& intr)
    : intrinsics(intr), cols(intr.width + 1), rows(intr.height + 1) {
  xy.resize(std::size_t(cols) * std::size_t(rows));
  const auto lens = lens_of(intr);
  cv::parallel_for_(cv::Range(0, rows), [&](const cv::Range& range) {
    for (int i = range.start; i < range.end; ++i) {
      for (int j = 0; j < cols; ++j) {
        const cv::Vec2d d((j - 0.5 - intr.cx) / intr.fx, (i - 0.5 - intr.cy) / intr.fy);
        cv::Vec2d u;
        if (!undistort_normalized(lens, d, u)) u = cv::Vec2d(NAN, NAN);
        xy[std::size_t(i) * std::size_t(cols) + std::size_t(j)] =
            cv::Vec2f(float(u[0]), float(u[1]));
      }
    }
  });
  min_xy = {1e9, 1e9};
  max_xy = {-1e9, -1e9};
  for (int i = 0; i < rows; ++i) {
    for (int j = 0; j < cols; ++j) {
      const cv::Vec2f& p = at(i, j);
      if (!std::isfinite(p[0])) continue;
      min_xy = {std::min(min_xy[0], double(p[0])), std::min(min_xy[1], double(p[1]))};
      max_xy = {std::max(max_xy[0], double(p[0])), std::max(max_xy[1], double(p[1]))};
      if (i == 0 || j == 0 || i == rows - 1 || j == cols - 1)
        max_r2 = std::max(max_r2, double(p[0]) * p[0] + double(p[1]) * p[1]);
    }
  }
}

bool RayGrid::same_camera(const Intrinsics& o) const {
  const Intrinsics& c = intrinsics;
  return c.width == o.width && c.height == o.height && c.fx == o.fx && c.fy == o.fy &&
         c.cx == o.cx && c.cy == o.cy && c.dist == o.dist;
}

}  // namespace raf::sim
