// Conics and ellipses: a robust direct ellipse fit to sub-pixel edge points,
// geometric (Sampson) distances, and the pole of a line (the image of a
// circle's centre given its plane's vanishing line).
#pragma once

#include <opencv2/core.hpp>
#include <optional>
#include <vector>

namespace raf::mechatag {

// A x^2 + B xy + C y^2 + D x + E y + F as the symmetric matrix
// [[A, B/2, D/2], [B/2, C, E/2], [D/2, E/2, F]], scaled to unit norm.
using ConicMat = cv::Matx33d;

struct EllipseParams {
  cv::Point2d center;
  double a = 0, b = 0;   // semi-axes, a >= b
  double angle_deg = 0;  // of the a axis from +x
  double area() const { return CV_PI * a * b; }
  double eccentricity() const;            // c / a
  double perimeter() const;               // Ramanujan's approximation
  cv::Point2d at(double t) const;         // the point at parameter t (radians from the a axis)
  cv::Point2d normal_at(double t) const;  // the outward unit normal there
  std::vector<cv::Point2d> points(int n) const;  // n points, t evenly spaced
};

std::optional<EllipseParams> ellipse_from_conic(const ConicMat& c);
ConicMat conic_from_ellipse(const EllipseParams& e);

// Approximate geometric distance of a point to the conic.
double sampson_distance(const ConicMat& c, const cv::Point2d& p);

// Direct least-squares ellipse fit (Fitzgibbon, in Halir and Flusser's
// numerically stable form) with weights; nullopt if the points are degenerate.
std::optional<ConicMat> fit_ellipse_direct(const std::vector<cv::Point2d>& pts,
                                           const std::vector<double>& weights = {});

struct RobustEllipseFit {
  ConicMat conic;
  EllipseParams ellipse;
  std::vector<bool> inlier;
  double rms_px = 0;  // of the inliers' distances
  int inliers = 0;
};

// Iteratively reweighted fit: points beyond k robust sigmas get weight zero.
std::optional<RobustEllipseFit> fit_ellipse_robust(const std::vector<cv::Point2d>& pts, double k,
                                                   int iterations = 4);

// The standard error of a rim's centre from offsets of its edge measured
// along the normals of several of its sectors: each offset is a common
// offset plus the centre's shift along that normal; the scatter about that
// fit and the normals' directions give the shift's covariance, whose larger
// axis is returned (px): large where the edge shows on one side only or its
// arcs disagree. Infinite with fewer than four offsets.
double centre_sigma_from_offsets(const std::vector<cv::Point2d>& normals,
                                 const std::vector<double>& offsets);

// The same from a rim's points: their distances outside `rim`, averaged
// per sector of the ellipse. Rim points found along smoothed rays share
// their noise with their neighbours, so the sectors, not the points, are the
// independent measurements. Sectors with fewer than `min_points` points are
// left out.
double centre_standard_error(const EllipseParams& rim, const std::vector<cv::Point2d>& pts,
                             int sectors = 24, int min_points = 3);

// The pole of a line with respect to a conic: C^-1 l (dehomogenised).
std::optional<cv::Point2d> pole_of_line(const ConicMat& c, const cv::Vec3d& line);

}  // namespace raf::mechatag
