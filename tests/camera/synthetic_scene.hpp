// Frames made here for unit tests: every field marker and a few part markers
// drawn with cv::aruco::drawMarker and warped into a pinhole camera (no
// distortion, anti-aliased edges), so that the pipeline's geometry can be
// checked without the simulator.
#pragma once

#include <opencv2/aruco.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>
#include <vector>

#include "raf/field.hpp"
#include "raf/intrinsics_cv.hpp"

namespace raf::camera::test {

struct SyntheticPart {
  int id = 40;
  double x = 0, y = 0, z = 65, yaw_deg = 0;
};

struct SyntheticCamera {
  Intrinsics k;
  cv::Vec3d rvec, tvec;
};

inline Intrinsics pinhole(int w, int h, double f) {
  Intrinsics k;
  k.width = w, k.height = h;
  k.fx = k.fy = f;
  k.cx = (w - 1) / 2.0, k.cy = (h - 1) / 2.0;
  return k;
}

// x right, y down, z forward (OpenCV), world up +z.
inline SyntheticCamera look_at(const Intrinsics& k, cv::Vec3d eye, cv::Vec3d target) {
  const cv::Vec3d z = cv::normalize(target - eye);
  cv::Vec3d up(0, 0, 1);
  if (std::abs(z.dot(up)) > 0.99) up = {0, 1, 0};
  const cv::Vec3d x = cv::normalize(z.cross(up));
  const cv::Vec3d y = z.cross(x);
  cv::Matx33d r(x[0], x[1], x[2], y[0], y[1], y[2], z[0], z[1], z[2]);
  SyntheticCamera c{k, {}, {}};
  cv::Rodrigues(r, c.rvec);
  c.tvec = -(r * eye);
  return c;
}

inline std::array<cv::Vec3d, 4> part_corners(const SyntheticPart& p, double size) {
  const double a = size / 2, t = p.yaw_deg * CV_PI / 180;
  const std::array<cv::Vec2d, 4> local = {{{-a, a}, {a, a}, {a, -a}, {-a, -a}}};
  std::array<cv::Vec3d, 4> out;
  for (int i = 0; i < 4; ++i)
    out[i] = {p.x + std::cos(t) * local[i][0] - std::sin(t) * local[i][1],
              p.y + std::sin(t) * local[i][0] + std::cos(t) * local[i][1], p.z};
  return out;
}

// Draws one marker (with a one-cell white quiet zone) whose outer corners
// are at `corners` in the field frame.
inline void draw_marker(cv::Mat& image, const cv::Ptr<cv::aruco::Dictionary>& dict, int id,
                        const std::array<cv::Vec3d, 4>& corners, const SyntheticCamera& cam) {
  const int cell = 24, side = 7 * cell, quiet = cell;
  cv::Mat marker;
  cv::aruco::drawMarker(dict, id, side, marker, 1);
  cv::Mat tile(side + 2 * quiet, side + 2 * quiet, CV_8UC1, cv::Scalar(255));
  marker.copyTo(tile(cv::Rect(quiet, quiet, side, side)));
  // Corners of the tile in the field: the marker's corners pushed out by the quiet zone.
  const cv::Vec3d centre = (corners[0] + corners[1] + corners[2] + corners[3]) / 4.0;
  const double grow = double(side + 2 * quiet) / side;
  std::vector<cv::Point3d> obj;
  for (const auto& c : corners) {
    const cv::Vec3d p = centre + (c - centre) * grow;
    obj.emplace_back(p[0], p[1], p[2]);
  }
  std::vector<cv::Point2d> img;
  cv::projectPoints(obj, cam.rvec, cam.tvec, camera_matrix(cam.k), dist_coeffs(cam.k), img);
  // Shrink the tile to about its size in the image first (INTER_AREA
  // filters), so that the perspective warp does not alias.
  double longest = 0;
  for (int i = 0; i < 4; ++i) longest = std::max(longest, cv::norm(img[i] - img[(i + 1) % 4]));
  if (longest < tile.cols) {
    const int n = std::max(9, int(std::ceil(longest)));
    cv::resize(tile, tile, cv::Size(n, n), 0, 0, cv::INTER_AREA);
  }
  // Pixel centres: the tile's outer edge is at -0.5 and size - 0.5.
  const float e = float(tile.cols) - 0.5f;
  std::vector<cv::Point2f> src = {{-0.5f, -0.5f}, {e, -0.5f}, {e, e}, {-0.5f, e}};
  std::vector<cv::Point2f> dst(img.begin(), img.end());
  const cv::Mat h = cv::getPerspectiveTransform(src, dst);
  cv::Mat warped, mask;
  cv::warpPerspective(tile, warped, h, image.size(), cv::INTER_LINEAR, cv::BORDER_CONSTANT, 0);
  cv::warpPerspective(cv::Mat(tile.size(), CV_8UC1, cv::Scalar(255)), mask, h, image.size(),
                      cv::INTER_LINEAR, cv::BORDER_CONSTANT, 0);
  const cv::Rect box = cv::boundingRect(dst) & cv::Rect(0, 0, image.cols, image.rows);
  for (int r = box.y; r < box.y + box.height; ++r)
    for (int c = box.x; c < box.x + box.width; ++c) {
      const int m = mask.at<uchar>(r, c);
      if (m == 0) continue;
      uchar& px = image.at<uchar>(r, c);
      px = cv::saturate_cast<uchar>((px * (255 - m) + warped.at<uchar>(r, c) * 255) / 255.0);
    }
}

inline cv::Mat render(const Field& field, const std::vector<SyntheticPart>& parts,
                      double part_marker_mm, const SyntheticCamera& cam,
                      const std::vector<int>& extra_ids = {}) {
  auto dict = cv::aruco::getPredefinedDictionary(cv::aruco::DICT_5X5_100);
  cv::Mat image(image_size(cam.k), CV_8UC1, cv::Scalar(110));
  cv::Matx33d r;
  cv::Rodrigues(cam.rvec, r);
  for (const auto& m : field.markers) {
    // Only markers facing the camera are drawn (walls have two sides).
    const Vec3 n = m.normal();
    const cv::Vec3d to_cam =
        -(r.t() * cam.tvec) - cv::Vec3d(m.center_mm.x(), m.center_mm.y(), m.center_mm.z());
    if (to_cam.dot(cv::Vec3d(n.x(), n.y(), n.z())) <= 0) continue;
    std::array<cv::Vec3d, 4> c;
    auto cs = m.corners_mm();
    for (int i = 0; i < 4; ++i) c[i] = {cs[i].x(), cs[i].y(), cs[i].z()};
    draw_marker(image, dict, m.id, c, cam);
  }
  for (const auto& p : parts) draw_marker(image, dict, p.id, part_corners(p, part_marker_mm), cam);
  // Unknown ids lying on the floor: must be ignored.
  double x = -600;
  for (int id : extra_ids) {
    SyntheticPart junk{id, x, -450, 0, 0};
    x += 150;
    draw_marker(image, dict, id, part_corners(junk, 50), cam);
  }
  return image;
}

}  // namespace raf::camera::test
