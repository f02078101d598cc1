#include "raf/mechatag/pose.hpp"

#include <Eigen/Dense>
#include <cmath>
#include <opencv2/calib3d.hpp>

namespace raf::mechatag {

namespace {

cv::Matx33d rodrigues(const cv::Vec3d& r) {
  cv::Matx33d R;
  cv::Rodrigues(r, R);
  return R;
}

cv::Vec3d rodrigues(const cv::Matx33d& R) {
  cv::Vec3d r;
  cv::Rodrigues(R, r);
  return r;
}

// One circle of the marker seen under a pose: its image conic (normalised,
// as predicted_rim returns it) and, when wanted, the derivatives of the
// conic's six distinct entries (C00 C01 C02 C11 C12 C22) with respect to the
// six pose parameters [rvec, t], scaled alike. The Sampson distance does not
// change when a conic is scaled, so the normalisation's own derivative is not
// needed.
struct RimImage {
  ConicMat conic;
  Eigen::Matrix<double, 6, 6> d_entries;  // row: conic entry, column: parameter
};

// The image of the circle of `hole` at depth_mm into the part, R and its
// Rodrigues Jacobian (3x9, d R(row, col) / d r_j at column 3 row + col) given.
// C = H^-T C0 H^-1, so dC = -(M + M^T) with M = C dH H^-1.
RimImage rim_image(const MarkerSpec& marker, int hole, const cv::Matx33d& K, const cv::Matx33d& R,
                   const cv::Matx<double, 3, 9>& dR, const cv::Vec3d& t, double depth_mm,
                   bool with_derivatives) {
  const cv::Vec3d tvec = t + depth_mm * cv::Vec3d(R(0, 2), R(1, 2), R(2, 2));
  const cv::Matx33d H = K * cv::Matx33d(R(0, 0), R(0, 1), tvec[0], R(1, 0), R(1, 1), tvec[1],
                                        R(2, 0), R(2, 1), tvec[2]);
  const double cx = (hole == 0 ? -0.5 : 0.5) * marker.spacing_mm;
  const double r = marker.holes[hole].diameter_mm / 2;
  const cv::Matx33d circle(1, 0, -cx, 0, 1, 0, -cx, 0, cx * cx - r * r);
  const cv::Matx33d Hinv = H.inv();
  const ConicMat c = Hinv.t() * circle * Hinv;
  const double scale = 1.0 / cv::norm(c);
  RimImage out;
  out.conic = c * scale;
  if (!with_derivatives) return out;
  for (int j = 0; j < 6; ++j) {
    cv::Matx33d dM;  // d [r1 r2 t'] / d p_j
    if (j < 3) {
      for (int row = 0; row < 3; ++row) {
        dM(row, 0) = dR(j, 3 * row + 0);
        dM(row, 1) = dR(j, 3 * row + 1);
        dM(row, 2) = depth_mm * dR(j, 3 * row + 2);
      }
    } else {
      dM(j - 3, 2) = 1;
    }
    const cv::Matx33d M = c * (K * dM) * Hinv;
    const cv::Matx33d dC = (M + M.t()) * -scale;
    out.d_entries.col(j) << dC(0, 0), dC(0, 1), dC(0, 2), dC(1, 1), dC(1, 2), dC(2, 2);
  }
  return out;
}

using Row = Eigen::Matrix<double, 1, 6>;

// The Sampson distance of p to a rim and, when wanted, its gradient with
// respect to the pose. With g = Cx, n = |(g0, g1)| and s = x'Cx / (2 n):
// ds = (d(x'Cx) - 2 s dn) / (2 n), dn = (g0 dg0 + g1 dg1) / n, both linear
// in the conic's entries; the chain rule through d_entries gives the row.
double sampson_with_gradient(const RimImage& rim, const cv::Point2d& p, Row* gradient) {
  const ConicMat& C = rim.conic;
  const double u = p.x, v = p.y;
  const double g0 = C(0, 0) * u + C(0, 1) * v + C(0, 2);
  const double g1 = C(0, 1) * u + C(1, 1) * v + C(1, 2);
  const double g2 = C(0, 2) * u + C(1, 2) * v + C(2, 2);
  // sqrt, not hypot: the gradient of a normalised rim conic is far from
  // overflow, and this is the solver's inner loop
  const double n = std::sqrt(g0 * g0 + g1 * g1);
  const double s = n > 0 ? (u * g0 + v * g1 + g2) / (2 * n) : 0.0;
  if (!gradient) return s;
  if (!(n > 0)) {
    gradient->setZero();
    return s;
  }
  const double k = 2 * s / n;  // weight of dn's terms
  Eigen::Matrix<double, 1, 6> w;
  w << u * u - k * g0 * u, 2 * u * v - k * (g0 * v + g1 * u), 2 * u - k * g0, v * v - k * g1 * v,
      2 * v - k * g1, 1;
  *gradient = (w * rim.d_entries) / (2 * n);
  return s;
}

struct Problem {
  const MarkerSpec& marker;
  const cv::Matx33d& K;
  const std::array<RimObservations, 2>& obs;
  bool rim_bias = false;  // a 7th parameter: every edge point's offset outside its rim

  int parameters() const { return rim_bias ? 7 : 6; }

  std::size_t size() const {
    std::size_t n = 0;
    for (const auto& o : obs) n += o.on_rim.size() + o.within_wall.size() + o.on_opening.size();
    return n;
  }

  // Residuals for parameters [rvec, t] (and, when J is given, their
  // analytic Jacobian): the distance to the top rim of a point on it; for a
  // point on the opening, the larger of its distances to the top and bottom
  // rims; for a point within the wall's band, how far it lies outside the
  // band (zero inside it).
  Eigen::VectorXd residuals(const Eigen::VectorXd& p, Eigen::MatrixXd* J = nullptr) const {
    const cv::Vec3d rvec(p(0), p(1), p(2)), t(p(3), p(4), p(5));
    const double bias = rim_bias ? p(6) : 0.0;
    cv::Matx33d R;
    cv::Matx<double, 3, 9> dR;
    cv::Rodrigues(rvec, R, dR);
    const bool derive = J != nullptr;
    Eigen::VectorXd out(size());
    if (J) J->setZero(out.size(), parameters());
    Row top_gradient, bottom_gradient;
    Row* const gt = derive ? &top_gradient : nullptr;
    Row* const gb = derive ? &bottom_gradient : nullptr;
    std::size_t k = 0;
    for (int h = 0; h < 2; ++h) {
      const RimImage top = rim_image(marker, h, K, R, dR, t, 0, derive);
      for (const auto& pt : obs[h].on_rim) {
        out(k) = sampson_with_gradient(top, pt, gt) - bias;
        if (J) J->block<1, 6>(k, 0) = top_gradient;
        if (J && rim_bias) (*J)(k, 6) = -1;
        ++k;
      }
      if (obs[h].within_wall.empty() && obs[h].on_opening.empty()) continue;
      const RimImage bottom = rim_image(marker, h, K, R, dR, t, marker.depth_mm, derive);
      for (const auto& pt : obs[h].on_opening) {
        const double st = sampson_with_gradient(top, pt, gt);
        const double sb = sampson_with_gradient(bottom, pt, gb);
        out(k) = std::max(st, sb) - bias;
        if (J) J->block<1, 6>(k, 0) = st < sb ? bottom_gradient : top_gradient;
        if (J && rim_bias) (*J)(k, 6) = -1;
        ++k;
      }
      for (const auto& pt : obs[h].within_wall) {
        const double st = sampson_with_gradient(top, pt, gt) - bias;
        const double sb = sampson_with_gradient(bottom, pt, gb) - bias;
        out(k) = std::max(0.0, st) + std::min(0.0, sb);
        if (J) {
          J->block<1, 6>(k, 0) =
              (st > 0 ? top_gradient : Row::Zero()) + (sb < 0 ? bottom_gradient : Row::Zero());
          if (rim_bias) (*J)(k, 6) = -((st > 0 ? 1.0 : 0.0) + (sb < 0 ? 1.0 : 0.0));
        }
        ++k;
      }
    }
    return out;
  }
};

std::optional<MarkerPoseEstimate> levenberg_marquardt(const Problem& problem, Eigen::VectorXd p) {
  Eigen::MatrixXd J;
  Eigen::VectorXd r = problem.residuals(p, &J);
  double cost = r.squaredNorm();
  double lambda = 1e-3;
  for (int it = 0; it < 50; ++it) {
    const Eigen::MatrixXd JtJ = J.transpose() * J;
    const Eigen::VectorXd g = J.transpose() * r;
    bool improved = false;
    for (int tries = 0; tries < 10 && !improved; ++tries) {
      Eigen::MatrixXd A = JtJ;
      A.diagonal() *= 1 + lambda;
      const Eigen::VectorXd step = A.ldlt().solve(-g);
      const Eigen::VectorXd q = p + step;
      const Eigen::VectorXd rq = problem.residuals(q);
      const double cq = rq.squaredNorm();
      if (std::isfinite(cq) && cq < cost) {
        const bool converged = (cost - cq) < 1e-12 * (1 + cost) || step.norm() < 1e-10;
        p = q, r = rq, cost = cq, lambda = std::max(1e-9, lambda / 10), improved = true;
        if (converged) it = 1000;
      } else {
        // The model's decrease for this step, |r|^2 - |r + J step|^2: once
        // even that is below the tolerance, the smaller, more damped steps
        // left to try could at best gain less than it (at the minimum,
        // rounding alone makes every step fail).
        const double predicted = -(2 * g.dot(step) + step.dot(JtJ * step));
        if (predicted < 1e-12 * (1 + cost)) break;
        lambda *= 10;
      }
    }
    if (!improved) break;
    if (it < 1000) r = problem.residuals(p, &J);
  }
  if (!std::isfinite(cost) || p(5) <= 0) return std::nullopt;
  MarkerPoseEstimate e;
  e.rvec = cv::Vec3d(p(0), p(1), p(2));
  e.tvec_mm = cv::Vec3d(p(3), p(4), p(5));
  e.rms_px = std::sqrt(cost / static_cast<double>(r.size()));
  if (problem.rim_bias) e.rim_bias_px = p(6);
  return e;
}

// A first guess: the holes' centres back-projected at the depth their major
// axes imply, the plate tilted by acos(b / a) about the large ellipse's major
// axis (either way: both are tried).
std::vector<Eigen::VectorXd> initial_guesses(const MarkerSpec& marker, const cv::Matx33d& K,
                                             const std::array<EllipseParams, 2>& e) {
  const double f = (K(0, 0) + K(1, 1)) / 2;
  std::array<cv::Vec3d, 2> P;
  for (int h = 0; h < 2; ++h) {
    const double r = marker.holes[h].diameter_mm / 2;
    const double z = f * r / e[h].a;
    P[h] = cv::Vec3d((e[h].center.x - K(0, 2)) / K(0, 0) * z,
                     (e[h].center.y - K(1, 2)) / K(1, 1) * z, z);
  }
  const cv::Vec3d mid = (P[0] + P[1]) * 0.5;
  const cv::Vec3d x = cv::normalize(P[1] - P[0]);
  const double tilt = std::acos(std::clamp(e[1].b / e[1].a, 0.0, 1.0));
  const double phi = e[1].angle_deg * CV_PI / 180.0;
  const cv::Vec3d axis(std::cos(phi), std::sin(phi), 0);
  std::vector<Eigen::VectorXd> out;
  for (double sign : {0.0, 1.0, -1.0}) {
    const cv::Matx33d tiltR = rodrigues(axis * (sign * tilt));
    cv::Vec3d z = tiltR * cv::Vec3d(0, 0, 1);
    z = cv::normalize(z - z.dot(x) * x);
    const cv::Vec3d y = z.cross(x);
    const cv::Matx33d R(x[0], y[0], z[0], x[1], y[1], z[1], x[2], y[2], z[2]);
    const cv::Vec3d r = rodrigues(R);
    Eigen::VectorXd p(6);
    p << r[0], r[1], r[2], mid[0], mid[1], mid[2];
    out.push_back(p);
    if (tilt < 1e-6) break;
  }
  return out;
}

}  // namespace

cv::Matx33d MarkerPoseEstimate::R() const {
  return rodrigues(rvec);
}

cv::Vec3d MarkerPoseEstimate::normal() const {
  const cv::Matx33d r = R();
  return {r(0, 2), r(1, 2), r(2, 2)};
}

ConicMat predicted_rim(const MarkerSpec& marker, int hole, const cv::Matx33d& K,
                       const cv::Vec3d& rvec, const cv::Vec3d& top_tvec, double depth_mm) {
  return rim_image(marker, hole, K, rodrigues(rvec), {}, top_tvec, depth_mm, false).conic;
}

std::optional<MarkerPoseEstimate> estimate_marker_pose(
    const MarkerSpec& marker, const cv::Matx33d& K,
    const std::array<std::vector<cv::Point2d>, 2>& rim_points,
    const std::array<EllipseParams, 2>& ellipses, const PoseOptions& options) {
  if (rim_points[0].size() < 6 || rim_points[1].size() < 6) return std::nullopt;
  const std::array<RimObservations, 2> obs{RimObservations{rim_points[0], {}, {}},
                                           RimObservations{rim_points[1], {}, {}}};
  const Problem problem{marker, K, obs, options.rim_bias};
  std::optional<MarkerPoseEstimate> best;
  for (auto guess : initial_guesses(marker, K, ellipses)) {
    if (options.rim_bias) guess.conservativeResizeLike(Eigen::VectorXd::Zero(7));
    auto e = levenberg_marquardt(problem, guess);
    if (e && (!best || e->rms_px < best->rms_px)) best = e;
  }
  return best;
}

std::optional<MarkerPoseEstimate> refine_marker_pose(const MarkerSpec& marker, const cv::Matx33d& K,
                                                     const std::array<RimObservations, 2>& obs,
                                                     const MarkerPoseEstimate& start,
                                                     const PoseOptions& options) {
  for (const auto& o : obs)
    if (o.on_rim.size() + o.on_opening.size() + o.within_wall.size() < 6) return std::nullopt;
  Eigen::VectorXd p(options.rim_bias ? 7 : 6);
  p.head<6>() << start.rvec[0], start.rvec[1], start.rvec[2], start.tvec_mm[0], start.tvec_mm[1],
      start.tvec_mm[2];
  if (options.rim_bias) p(6) = start.rim_bias_px;
  return levenberg_marquardt(Problem{marker, K, obs, options.rim_bias}, p);
}

}  // namespace raf::mechatag
