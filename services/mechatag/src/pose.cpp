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

struct Problem {
  const MarkerSpec& marker;
  const cv::Matx33d& K;
  const std::array<RimObservations, 2>& obs;

  std::size_t size() const {
    std::size_t n = 0;
    for (const auto& o : obs) n += o.on_rim.size() + o.within_wall.size() + o.on_opening.size();
    return n;
  }

  // Residuals for parameters [rvec, t]: the distance to the top rim of a
  // point on it; for a point within the wall's band, how far it lies outside
  // the band (zero inside it).
  Eigen::VectorXd residuals(const Eigen::Matrix<double, 6, 1>& p) const {
    const cv::Vec3d r(p(0), p(1), p(2)), t(p(3), p(4), p(5));
    Eigen::VectorXd out(size());
    std::size_t k = 0;
    for (int h = 0; h < 2; ++h) {
      const ConicMat top = predicted_rim(marker, h, K, r, t);
      for (const auto& pt : obs[h].on_rim) out(k++) = sampson_distance(top, pt);
      if (obs[h].within_wall.empty() && obs[h].on_opening.empty()) continue;
      const ConicMat bottom = predicted_rim(marker, h, K, r, t, marker.depth_mm);
      for (const auto& pt : obs[h].on_opening)
        out(k++) = std::max(sampson_distance(top, pt), sampson_distance(bottom, pt));
      for (const auto& pt : obs[h].within_wall) {
        const double outside_top = std::max(0.0, sampson_distance(top, pt));
        const double inside_bottom = std::min(0.0, sampson_distance(bottom, pt));
        out(k++) = outside_top + inside_bottom;
      }
    }
    return out;
  }
};

std::optional<MarkerPoseEstimate> levenberg_marquardt(const Problem& problem,
                                                      Eigen::Matrix<double, 6, 1> p) {
  Eigen::VectorXd r = problem.residuals(p);
  double cost = r.squaredNorm();
  double lambda = 1e-3;
  for (int it = 0; it < 50; ++it) {
    Eigen::MatrixXd J(r.size(), 6);
    for (int j = 0; j < 6; ++j) {
      const double h = j < 3 ? 1e-7 : 1e-5;
      Eigen::Matrix<double, 6, 1> q = p;
      q(j) += h;
      J.col(j) = (problem.residuals(q) - r) / h;
    }
    const Eigen::Matrix<double, 6, 6> JtJ = J.transpose() * J;
    const Eigen::Matrix<double, 6, 1> g = J.transpose() * r;
    bool improved = false;
    for (int tries = 0; tries < 10 && !improved; ++tries) {
      Eigen::Matrix<double, 6, 6> A = JtJ;
      A.diagonal() *= 1 + lambda;
      const Eigen::Matrix<double, 6, 1> step = A.ldlt().solve(-g);
      const Eigen::Matrix<double, 6, 1> q = p + step;
      const Eigen::VectorXd rq = problem.residuals(q);
      const double cq = rq.squaredNorm();
      if (std::isfinite(cq) && cq < cost) {
        const bool converged = (cost - cq) < 1e-12 * (1 + cost) || step.norm() < 1e-10;
        p = q, r = rq, cost = cq, lambda = std::max(1e-9, lambda / 10), improved = true;
        if (converged) it = 1000;
      } else {
        lambda *= 10;
      }
    }
    if (!improved) break;
  }
  if (!std::isfinite(cost) || p(5) <= 0) return std::nullopt;
  MarkerPoseEstimate e;
  e.rvec = cv::Vec3d(p(0), p(1), p(2));
  e.tvec_mm = cv::Vec3d(p(3), p(4), p(5));
  e.rms_px = std::sqrt(cost / static_cast<double>(r.size()));
  return e;
}

// A first guess: the holes' centres back-projected at the depth their major
// axes imply, the plate tilted by acos(b / a) about the large ellipse's major
// axis (either way: both are tried).
std::vector<Eigen::Matrix<double, 6, 1>> initial_guesses(const MarkerSpec& marker,
                                                         const cv::Matx33d& K,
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
  std::vector<Eigen::Matrix<double, 6, 1>> out;
  for (double sign : {0.0, 1.0, -1.0}) {
    const cv::Matx33d tiltR = rodrigues(axis * (sign * tilt));
    cv::Vec3d z = tiltR * cv::Vec3d(0, 0, 1);
    z = cv::normalize(z - z.dot(x) * x);
    const cv::Vec3d y = z.cross(x);
    const cv::Matx33d R(x[0], y[0], z[0], x[1], y[1], z[1], x[2], y[2], z[2]);
    const cv::Vec3d r = rodrigues(R);
    Eigen::Matrix<double, 6, 1> p;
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
  const cv::Matx33d R = rodrigues(rvec);
  const cv::Vec3d tvec = top_tvec + depth_mm * cv::Vec3d(R(0, 2), R(1, 2), R(2, 2));
  const cv::Matx33d H = K * cv::Matx33d(R(0, 0), R(0, 1), tvec[0], R(1, 0), R(1, 1), tvec[1],
                                        R(2, 0), R(2, 1), tvec[2]);
  const double cx = (hole == 0 ? -0.5 : 0.5) * marker.spacing_mm;
  const double r = marker.holes[hole].diameter_mm / 2;
  const cv::Matx33d circle(1, 0, -cx, 0, 1, 0, -cx, 0, cx * cx - r * r);
  const cv::Matx33d Hinv = H.inv();
  ConicMat c = Hinv.t() * circle * Hinv;
  return c * (1.0 / cv::norm(c));
}

std::optional<MarkerPoseEstimate> estimate_marker_pose(
    const MarkerSpec& marker, const cv::Matx33d& K,
    const std::array<std::vector<cv::Point2d>, 2>& rim_points,
    const std::array<EllipseParams, 2>& ellipses) {
  if (rim_points[0].size() < 6 || rim_points[1].size() < 6) return std::nullopt;
  const std::array<RimObservations, 2> obs{RimObservations{rim_points[0], {}, {}},
                                           RimObservations{rim_points[1], {}, {}}};
  const Problem problem{marker, K, obs};
  std::optional<MarkerPoseEstimate> best;
  for (const auto& guess : initial_guesses(marker, K, ellipses)) {
    auto e = levenberg_marquardt(problem, guess);
    if (e && (!best || e->rms_px < best->rms_px)) best = e;
  }
  return best;
}

std::optional<MarkerPoseEstimate> refine_marker_pose(const MarkerSpec& marker, const cv::Matx33d& K,
                                                     const std::array<RimObservations, 2>& obs,
                                                     const MarkerPoseEstimate& start) {
  for (const auto& o : obs)
    if (o.on_rim.size() + o.on_opening.size() + o.within_wall.size() < 6) return std::nullopt;
  Eigen::Matrix<double, 6, 1> p;
  p << start.rvec[0], start.rvec[1], start.rvec[2], start.tvec_mm[0], start.tvec_mm[1],
      start.tvec_mm[2];
  return levenberg_marquardt(Problem{marker, K, obs}, p);
}

}  // namespace raf::mechatag
