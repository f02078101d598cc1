#include "raf/mechatag/ellipse.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <limits>

namespace raf::mechatag {

double EllipseParams::eccentricity() const {
  return a > 0 ? std::sqrt(std::max(0.0, 1.0 - (b * b) / (a * a))) : 0.0;
}

double EllipseParams::perimeter() const {
  const double h = (a - b) * (a - b) / ((a + b) * (a + b));
  return CV_PI * (a + b) * (1 + 3 * h / (10 + std::sqrt(4 - 3 * h)));
}

cv::Point2d EllipseParams::at(double t) const {
  const double th = angle_deg * CV_PI / 180;
  const double x = a * std::cos(t), y = b * std::sin(t);
  return {center.x + x * std::cos(th) - y * std::sin(th),
          center.y + x * std::sin(th) + y * std::cos(th)};
}

cv::Point2d EllipseParams::normal_at(double t) const {
  const double th = angle_deg * CV_PI / 180;
  const double x = std::cos(t) / a, y = std::sin(t) / b;
  const cv::Point2d n(x * std::cos(th) - y * std::sin(th), x * std::sin(th) + y * std::cos(th));
  return n / cv::norm(n);
}

std::vector<cv::Point2d> EllipseParams::points(int n) const {
  std::vector<cv::Point2d> out;
  for (int i = 0; i < n; ++i) out.push_back(at(2 * CV_PI * i / n));
  return out;
}

std::optional<EllipseParams> ellipse_from_conic(const ConicMat& m) {
  const double A = m(0, 0), B = 2 * m(0, 1), C = m(1, 1), D = 2 * m(0, 2), E = 2 * m(1, 2),
               F = m(2, 2);
  const double det = 4 * A * C - B * B;
  if (det <= 0) return std::nullopt;  // not an ellipse
  EllipseParams e;
  e.center = {(B * E - 2 * C * D) / det, (B * D - 2 * A * E) / det};
  const double x0 = e.center.x, y0 = e.center.y;
  const double f0 = A * x0 * x0 + B * x0 * y0 + C * y0 * y0 + D * x0 + E * y0 + F;
  const double mean = (A + C) / 2, diff = std::hypot((A - C) / 2, B / 2);
  double l1 = mean - diff, l2 = mean + diff;                // same sign (det > 0)
  if (std::abs(l1) > std::abs(l2)) std::swap(l1, l2);       // l1: the major axis
  if (-f0 / l1 <= 0 || -f0 / l2 <= 0) return std::nullopt;  // imaginary
  e.a = std::sqrt(-f0 / l1);
  e.b = std::sqrt(-f0 / l2);
  double angle = std::atan2(l1 - A, B / 2);
  if (std::abs(B) < 1e-300) angle = std::abs(A) <= std::abs(C) ? 0.0 : CV_PI / 2;
  e.angle_deg = angle * 180.0 / CV_PI;
  return e;
}

ConicMat conic_from_ellipse(const EllipseParams& e) {
  const double t = e.angle_deg * CV_PI / 180.0, c = std::cos(t), s = std::sin(t);
  // Points p with ((p - c) . u / a)^2 + ((p - c) . v / b)^2 = 1.
  const double ia = 1 / (e.a * e.a), ib = 1 / (e.b * e.b);
  const double A = c * c * ia + s * s * ib, C = s * s * ia + c * c * ib, Bh = c * s * (ia - ib);
  const double x0 = e.center.x, y0 = e.center.y;
  ConicMat m(A, Bh, -(A * x0 + Bh * y0), Bh, C, -(Bh * x0 + C * y0), -(A * x0 + Bh * y0),
             -(Bh * x0 + C * y0), A * x0 * x0 + 2 * Bh * x0 * y0 + C * y0 * y0 - 1);
  return m * (1.0 / cv::norm(m));
}

double sampson_distance(const ConicMat& c, const cv::Point2d& p) {
  const cv::Vec3d x(p.x, p.y, 1), g = c * x;
  const double grad = 2 * std::hypot(g[0], g[1]);
  return grad > 0 ? x.dot(g) / grad : 0.0;  // signed: negative inside for a normalised ellipse
}

std::optional<ConicMat> fit_ellipse_direct(const std::vector<cv::Point2d>& pts,
                                           const std::vector<double>& weights) {
  const std::size_t n = pts.size();
  if (n < 6) return std::nullopt;
  // Normalise: centroid at the origin, mean distance sqrt(2).
  double mx = 0, my = 0, wsum = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const double w = weights.empty() ? 1.0 : weights[i];
    mx += w * pts[i].x, my += w * pts[i].y, wsum += w;
  }
  if (wsum <= 0) return std::nullopt;
  mx /= wsum, my /= wsum;
  double spread = 0;
  for (const auto& p : pts) spread += std::hypot(p.x - mx, p.y - my);
  spread = spread / n / std::sqrt(2.0);
  if (spread <= 0) return std::nullopt;
  Eigen::Matrix3d S1 = Eigen::Matrix3d::Zero(), S2 = Eigen::Matrix3d::Zero(),
                  S3 = Eigen::Matrix3d::Zero();
  for (std::size_t i = 0; i < n; ++i) {
    const double w = weights.empty() ? 1.0 : weights[i];
    if (w <= 0) continue;
    const double x = (pts[i].x - mx) / spread, y = (pts[i].y - my) / spread;
    const Eigen::Vector3d d1(x * x, x * y, y * y), d2(x, y, 1);
    S1 += w * d1 * d1.transpose();
    S2 += w * d1 * d2.transpose();
    S3 += w * d2 * d2.transpose();
  }
  const Eigen::FullPivLU<Eigen::Matrix3d> lu(S3);
  if (!lu.isInvertible()) return std::nullopt;
  const Eigen::Matrix3d T = -lu.inverse() * S2.transpose();
  const Eigen::Matrix3d M = S1 + S2 * T;
  Eigen::Matrix3d Mc;
  Mc.row(0) = M.row(2) / 2;
  Mc.row(1) = -M.row(1);
  Mc.row(2) = M.row(0) / 2;
  const Eigen::EigenSolver<Eigen::Matrix3d> es(Mc);
  int best = -1;
  for (int k = 0; k < 3; ++k) {
    const Eigen::Vector3d v = es.eigenvectors().col(k).real();
    if (4 * v(0) * v(2) - v(1) * v(1) > 0) best = k;
  }
  if (best < 0) return std::nullopt;
  const Eigen::Vector3d a1 = es.eigenvectors().col(best).real();
  const Eigen::Vector3d a2 = T * a1;
  const Eigen::Matrix3d Cn{
      {a1(0), a1(1) / 2, a2(0) / 2}, {a1(1) / 2, a1(2), a2(1) / 2}, {a2(0) / 2, a2(1) / 2, a2(2)}};
  Eigen::Matrix3d H;
  H << 1 / spread, 0, -mx / spread, 0, 1 / spread, -my / spread, 0, 0, 1;
  Eigen::Matrix3d C = H.transpose() * Cn * H;
  C /= C.norm();
  ConicMat out;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) out(r, c) = C(r, c);
  // Fix the sign so that the quadratic form is positive definite (negative inside).
  if (out(0, 0) + out(1, 1) < 0) out = out * -1.0;
  return out;
}

std::optional<RobustEllipseFit> fit_ellipse_robust(const std::vector<cv::Point2d>& pts, double k,
                                                   int iterations) {
  std::vector<double> w(pts.size(), 1.0);
  std::optional<ConicMat> conic;
  std::vector<double> res(pts.size());
  for (int it = 0; it <= iterations; ++it) {
    conic = fit_ellipse_direct(pts, w);
    if (!conic) return std::nullopt;
    for (std::size_t i = 0; i < pts.size(); ++i)
      res[i] = std::abs(sampson_distance(*conic, pts[i]));
    std::vector<double> sorted = res;
    std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
    const double sigma = std::max(0.02, 1.4826 * sorted[sorted.size() / 2]);
    if (it == iterations) break;
    for (std::size_t i = 0; i < pts.size(); ++i) {
      const double u = res[i] / (k * sigma);
      w[i] = u < 1 ? (1 - u * u) * (1 - u * u) : 0.0;  // Tukey's biweight
    }
  }
  auto ellipse = ellipse_from_conic(*conic);
  if (!ellipse) return std::nullopt;
  RobustEllipseFit fit;
  fit.conic = *conic;
  fit.ellipse = *ellipse;
  fit.inlier.resize(pts.size());
  double ss = 0;
  for (std::size_t i = 0; i < pts.size(); ++i) {
    fit.inlier[i] = w[i] > 0;
    if (fit.inlier[i]) ss += res[i] * res[i], ++fit.inliers;
  }
  fit.rms_px = fit.inliers ? std::sqrt(ss / fit.inliers) : 0.0;
  return fit;
}

std::optional<cv::Point2d> pole_of_line(const ConicMat& c, const cv::Vec3d& line) {
  const cv::Matx33d inv = c.inv(cv::DECOMP_SVD);
  const cv::Vec3d p = inv * line;
  if (std::abs(p[2]) < 1e-300) return std::nullopt;
  return cv::Point2d(p[0] / p[2], p[1] / p[2]);
}

double centre_sigma_from_offsets(const std::vector<cv::Point2d>& normals,
                                 const std::vector<double>& offsets) {
  constexpr double kInfinite = std::numeric_limits<double>::infinity();
  const int m = static_cast<int>(std::min(normals.size(), offsets.size()));
  if (m < 4) return kInfinite;
  cv::Mat A(m, 3, CV_64F), y(m, 1, CV_64F);
  for (int r = 0; r < m; ++r) {
    A.at<double>(r, 0) = 1;
    A.at<double>(r, 1) = -normals[r].x;
    A.at<double>(r, 2) = -normals[r].y;
    y.at<double>(r, 0) = offsets[r];
  }
  cv::Mat x;
  const cv::Mat AtA = A.t() * A;
  if (!cv::solve(A, y, x, cv::DECOMP_SVD) || cv::determinant(AtA) <= 1e-9) return kInfinite;
  const cv::Mat residual = A * x - y;
  const double s2 = residual.dot(residual) / std::max(1.0, m - 3.0);
  const cv::Mat cov = s2 * AtA.inv(cv::DECOMP_SVD);
  cv::Mat eig;
  cv::eigen(cov(cv::Rect(1, 1, 2, 2)), eig);
  return std::sqrt(std::max(0.0, eig.at<double>(0)));
}

double centre_standard_error(const EllipseParams& rim, const std::vector<cv::Point2d>& pts,
                             int sectors, int min_points) {
  if (sectors < 4 || !(rim.a > 0 && rim.b > 0)) return std::numeric_limits<double>::infinity();
  const double th = rim.angle_deg * CV_PI / 180, ct = std::cos(th), st = std::sin(th);
  std::vector<double> sum(sectors, 0.0);
  std::vector<int> count(sectors, 0);
  for (const auto& p : pts) {
    const cv::Point2d q = p - rim.center;
    const double u = ct * q.x + st * q.y, v = -st * q.x + ct * q.y;
    const double rho = std::sqrt(u * u / (rim.a * rim.a) + v * v / (rim.b * rim.b));
    if (!(rho > 1e-9) || !std::isfinite(rho)) continue;
    const double len = std::hypot(u, v);
    double t = std::atan2(v / rim.b, u / rim.a);
    if (t < 0) t += 2 * CV_PI;
    const int k = std::min(sectors - 1, static_cast<int>(t / (2 * CV_PI) * sectors));
    sum[k] += len - len / rho;  // along the ray from the centre, positive outside
    ++count[k];
  }
  std::vector<cv::Point2d> normals;
  std::vector<double> offsets;
  for (int k = 0; k < sectors; ++k) {
    if (count[k] < std::max(1, min_points)) continue;
    normals.push_back(rim.normal_at(2 * CV_PI * (k + 0.5) / sectors));
    offsets.push_back(sum[k] / count[k]);
  }
  return centre_sigma_from_offsets(normals, offsets);
}

}  // namespace raf::mechatag
