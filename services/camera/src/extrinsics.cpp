#include "raf/camera/extrinsics.hpp"

#include <algorithm>
#include <cmath>
#include <opencv2/calib3d.hpp>

namespace raf::camera {

struct ExtrinsicsEstimator::Correspondences {
  std::vector<int> ids;
  std::vector<const FieldMarker*> markers;
  std::vector<std::array<cv::Point3d, 4>> object;  // field mm
  std::vector<std::array<cv::Point2d, 4>> image;   // px

  std::size_t size() const { return ids.size(); }
  void flatten(const std::vector<std::size_t>& which, std::vector<cv::Point3d>& obj,
               std::vector<cv::Point2d>& img) const {
    obj.clear(), img.clear();
    for (auto i : which)
      for (int c = 0; c < 4; ++c) obj.push_back(object[i][c]), img.push_back(image[i][c]);
  }
};

namespace {

// RMS reprojection error of each marker's four corners.
std::vector<double> marker_errors(const std::vector<std::array<cv::Point3d, 4>>& object,
                                  const std::vector<std::array<cv::Point2d, 4>>& image,
                                  const Intrinsics& k, const cv::Vec3d& rvec,
                                  const cv::Vec3d& tvec) {
  std::vector<cv::Point3d> obj;
  for (const auto& o : object) obj.insert(obj.end(), o.begin(), o.end());
  std::vector<cv::Point2d> projected;
  if (obj.empty()) return {};
  cv::projectPoints(obj, rvec, tvec, camera_matrix(k), dist_coeffs(k), projected);
  std::vector<double> errors(object.size());
  for (std::size_t m = 0; m < object.size(); ++m) {
    double sum = 0;
    for (int c = 0; c < 4; ++c) {
      const cv::Point2d d = projected[m * 4 + c] - image[m][c];
      sum += d.dot(d);
    }
    errors[m] = std::sqrt(sum / 4);
  }
  return errors;
}

cv::Matx33d to_cv(const Mat3& m) {
  cv::Matx33d out;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) out(r, c) = m(r, c);
  return out;
}

}  // namespace

cv::Vec3d PoseEstimate::position_mm() const {
  cv::Matx33d r;
  cv::Rodrigues(rvec, r);
  return -(r.t() * tvec);
}

ExtrinsicsEstimator::ExtrinsicsEstimator(const Field& field, ExtrinsicsSettings settings)
    : field_(field), settings_(settings) {}

std::optional<PoseEstimate> ExtrinsicsEstimator::estimate(
    const std::vector<DetectedMarker>& markers, const Intrinsics& k) {
  Correspondences c;
  for (const auto& m : markers) {
    const FieldMarker* fm = field_.marker(m.id);
    if (!fm) continue;
    const auto corners = fm->corners_mm();
    std::array<cv::Point3d, 4> obj;
    std::array<cv::Point2d, 4> img;
    for (int i = 0; i < 4; ++i) {
      obj[i] = {corners[i].x(), corners[i].y(), corners[i].z()};
      img[i] = m.corners[i];
    }
    c.ids.push_back(m.id), c.markers.push_back(fm), c.object.push_back(obj), c.image.push_back(img);
  }
  if (static_cast<int>(c.size()) < settings_.min_markers) return std::nullopt;

  std::optional<PoseEstimate> best;
  if (settings_.use_previous_pose && previous_) {
    best = seeded_solve(c, k);
    // A seeded solution that had to throw markers away may be a local
    // minimum near the old pose of a camera that was knocked: solve afresh.
    const int allowed_rejects = std::max(1, static_cast<int>(c.size()) / 5);
    if (best && best->markers_rejected > allowed_rejects) {
      auto fresh = fresh_solve(c, k);
      if (fresh && fresh->markers_used > best->markers_used) best = fresh;
    }
  }
  if (!best) best = fresh_solve(c, k);
  if (best) previous_ = best;
  return best;
}

std::optional<PoseEstimate> ExtrinsicsEstimator::seeded_solve(const Correspondences& c,
                                                              const Intrinsics& k) const {
  cv::Vec3d rvec = previous_->rvec, tvec = previous_->tvec;
  std::vector<std::size_t> all(c.size());
  for (std::size_t i = 0; i < all.size(); ++i) all[i] = i;
  std::vector<cv::Point3d> obj;
  std::vector<cv::Point2d> img;
  c.flatten(all, obj, img);
  if (!cv::solvePnP(obj, img, camera_matrix(k), dist_coeffs(k), rvec, tvec, true,
                    cv::SOLVEPNP_ITERATIVE))
    return std::nullopt;
  auto pose = refine_on_inliers(c, k, rvec, tvec);
  if (pose) pose->seeded = true;
  return pose;
}

// Every detected field marker proposes the camera poses that its own four
// corners allow (IPPE gives the two planar solutions); the proposal that the
// most other markers agree with wins. A marker-level RANSAC without random
// sampling: deterministic, and fine with the floor markers all in one plane.
std::optional<PoseEstimate> ExtrinsicsEstimator::fresh_solve(const Correspondences& c,
                                                             const Intrinsics& k) const {
  struct Candidate {
    cv::Vec3d rvec, tvec;
    int inliers = 0;
    double error = 1e300;
  };
  Candidate best;
  const double gate = 2.0 * settings_.max_marker_error_px;
  for (std::size_t m = 0; m < c.size(); ++m) {
    const double h = c.markers[m]->size_mm / 2.0;
    const std::vector<cv::Point3d> local = {{-h, h, 0}, {h, h, 0}, {h, -h, 0}, {-h, -h, 0}};
    const std::vector<cv::Point2d> img(c.image[m].begin(), c.image[m].end());
    std::vector<cv::Mat> rvecs, tvecs;
    cv::solvePnPGeneric(local, img, camera_matrix(k), dist_coeffs(k), rvecs, tvecs, false,
                        cv::SOLVEPNP_IPPE_SQUARE);
    const cv::Matx33d field_from_local = to_cv(c.markers[m]->rotation());
    const cv::Vec3d centre(c.markers[m]->center_mm.x(), c.markers[m]->center_mm.y(),
                           c.markers[m]->center_mm.z());
    for (std::size_t s = 0; s < rvecs.size(); ++s) {
      // x_cam = R_m x_local + t_m and x_local = F^T (x_field - centre).
      cv::Matx33d r_m;
      cv::Rodrigues(rvecs[s], r_m);
      const cv::Matx33d r = r_m * field_from_local.t();
      const cv::Vec3d t = cv::Vec3d(tvecs[s]) - r * centre;
      cv::Vec3d rvec;
      cv::Rodrigues(r, rvec);
      const auto errors = marker_errors(c.object, c.image, k, rvec, t);
      Candidate cand{rvec, t, 0, 0};
      for (double e : errors)
        if (e < gate) ++cand.inliers, cand.error += e;
      if (cand.inliers > best.inliers || (cand.inliers == best.inliers && cand.error < best.error))
        best = cand;
    }
  }
  if (best.inliers < settings_.min_markers) return std::nullopt;
  return refine_on_inliers(c, k, best.rvec, best.tvec);
}

// Gate the markers on their reprojection error, refine (Levenberg-Marquardt)
// on the inliers, and gate again with the refined pose.
std::optional<PoseEstimate> ExtrinsicsEstimator::refine_on_inliers(const Correspondences& c,
                                                                   const Intrinsics& k,
                                                                   cv::Vec3d rvec,
                                                                   cv::Vec3d tvec) const {
  std::vector<std::size_t> inliers;
  std::vector<cv::Point3d> obj;
  std::vector<cv::Point2d> img;
  for (int pass = 0; pass < 3; ++pass) {
    const auto errors = marker_errors(c.object, c.image, k, rvec, tvec);
    // The first pass gates loosely: the starting pose may be from one marker.
    const double gate = settings_.max_marker_error_px * (pass == 0 ? 3.0 : 1.0);
    std::vector<std::size_t> next;
    for (std::size_t i = 0; i < errors.size(); ++i)
      if (errors[i] < gate) next.push_back(i);
    if (static_cast<int>(next.size()) < settings_.min_markers) return std::nullopt;
    const bool settled = next == inliers;
    inliers = std::move(next);
    if (settled) break;
    c.flatten(inliers, obj, img);
    cv::solvePnPRefineLM(obj, img, camera_matrix(k), dist_coeffs(k), rvec, tvec);
  }
  const auto errors = marker_errors(c.object, c.image, k, rvec, tvec);
  double sum = 0;
  PoseEstimate pose;
  for (auto i : inliers) sum += errors[i] * errors[i], pose.inlier_ids.push_back(c.ids[i]);
  pose.rvec = rvec, pose.tvec = tvec;
  pose.rms_px = std::sqrt(sum / double(inliers.size()));
  pose.markers_used = static_cast<int>(inliers.size());
  pose.markers_rejected = static_cast<int>(c.size() - inliers.size());
  if (pose.rms_px > settings_.max_rms_px) return std::nullopt;
  return pose;
}

}  // namespace raf::camera
