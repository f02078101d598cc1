// The independent development sample (shared/data/mechatag-dev, or its copy
// in tests/mechatag/data/mechatag-dev: ray-traced plates with truth and the
// calibration handed over), its sensor noise model and its scoring, as its
// README defines them. Used by bench_mechatag and the
// tests; reads files, so it lives beside the bench, not in the detector.
#pragma once

#include <array>
#include <cstdint>
#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "raf/mechatag/detector.hpp"
#include "raf/result.hpp"

namespace raf::mechatag::dev {

struct TruthHole {
  std::string role;
  cv::Point2d center_px;          // image of the rim circle's centre, through the true lens
  cv::Point2d ellipse_center_px;  // the centre of the rim's image ellipse
  cv::Point2d ellipse_axes_px;    // its full axes
  double ellipse_angle_deg = 0;   // of its first axis from +x (0 when the truth has none)
  // From a rim ellipse given by its semi-axes (as the plate simulator's truth).
  static TruthHole from_rim(std::string role, cv::Point2d center_px, cv::Point2d ellipse_center,
                            double a, double b, double angle_deg) {
    return {std::move(role), center_px, ellipse_center, {2 * a, 2 * b}, angle_deg};
  }
};

struct TruthImage {
  std::string image;  // relative to the sample's folder, e.g. "PBI/000.png"
  std::string case_name;
  std::string sweep;
  double distance_mm = 0;
  std::string axis;
  double angle_deg = 0;
  std::vector<TruthHole> holes;
  // The plate's true pose (plate frame to camera, the sample's frame: +z out
  // of the top face, +y up), when truth.json has one.
  std::optional<cv::Vec3d> rvec, tvec_mm;
};

struct DevSample {
  std::filesystem::path dir;
  std::string title;       // the folder's README.md first line (no "#"), "" without one
  Intrinsics calibration;  // camera.yaml, as handed to the detector
  std::vector<TruthImage> images;
  // "8 cases x 4 poses" (or "3 cases, 2 to 5 images each"), from truth.json
  std::string layout() const;
  // The folder's own name (also when given with a trailing "/")
  std::string name() const;
};

// The sample beside the checkout (CI clones the project with shared/ beside
// it), or RAF_MECHATAG_DEV when set.
std::filesystem::path default_dir();
Result<DevSample> load(const std::filesystem::path& dir);

// The README's camera noise: per-pixel Gaussian of variance 0.5 I + 3 grey
// levels^2 (I the clean value), rounded and clipped to 0..255. A
// variance_scale of k is a camera k times as noisy (the same draws, each
// sqrt(k) times as large): a margin test beyond the README's model.
cv::Mat add_sensor_noise(const cv::Mat& clean, std::uint64_t seed, double variance_scale = 1.0);
// That model's variance at a clean grey level, grey levels^2.
double sensor_noise_variance(double grey, double variance_scale = 1.0);
// One fixed seed per image (its index in truth.json), so runs compare.
std::uint64_t noise_seed(std::size_t image_index);
// Draw d of an image's noise, seeded noise_seed(i) + kDrawSeedStride d: draw
// 0 is the sample's own seed (the bench's --noise-draws, the tests' draws).
constexpr std::uint64_t kDrawSeedStride = 7919;
std::uint64_t noise_draw_seed(std::size_t image_index, int draw);

// A hole is recognised when one of its role is reported within 2 px of the
// truth; a reply that says found with a hole further off (or missing a role)
// is a wrong answer.
constexpr double kRecognisedPx = 2.0;

struct ImageScore {
  bool found = false;
  bool wrong = false;
  int holes = 0, recognised = 0;
  std::vector<double> errors_px;  // of recognised holes
  double max_error_px = 0;        // over reported holes, when found
  double confidence = 0;
  double ms = 0;
  std::string failure;
  // The found pose against the true one (with the calibration handed over,
  // not the true camera): its origin's distance, and of that the part along
  // the line of sight (signed, + too far); the rotation's angle, and the
  // angle between the found and the true plate normal (its tilt).
  std::optional<double> pose_mm, pose_depth_mm, pose_deg, pose_normal_deg;
};

ImageScore score(const DetectionResult& r, const TruthImage& truth);

struct CaseScore {
  int images = 0, found = 0, wrong = 0, holes = 0, recognised = 0;
  std::vector<double> errors_px;
  std::vector<double> ms;
  // of found replies with a pose, truth with one
  std::vector<double> pose_mm, pose_deg, pose_normal_deg;
  std::vector<std::string> failures;  // "IMAGE: reason"
  void add(const ImageScore& s, const std::string& image);
  double rr() const { return holes ? static_cast<double>(recognised) / holes : 0; }
  double mean_error_px() const;
  double max_error_px() const;
  double mean_pose_mm() const;
  double mean_pose_deg() const;
  double mean_pose_normal_deg() const;
};

// The realism check's statistics of one hole (clean image, true rim taken as
// a circle of radius r about c): the face's and the inside's median grey
// (annuli 1.15-1.4 r and 0.55-0.8 r), their contrast (face - inside) / face,
// and the rim's gradient: the median over rays of the strongest |dI/dr|
// within 0.1 r of the rim, with its spread (quartile range / median: a rim
// whose edge comes and goes round the hole, as under a side light).
struct RimStats {
  double face = 0, inside = 0, contrast = 0, gradient = 0, gradient_spread = 0;
  // The centre's information limit under the sample's noise model
  // (centre_information_bound's mean error; the TruthHole overload below).
  double limit_px = 0;
  double limit_free_size_px = 0;  // the same with the rim's size unknown
};
RimStats rim_stats(const cv::Mat& gray, cv::Point2d c, double r);

// Where a rim lies against the true one (the truth's rim ellipse): radial
// offsets o (px, positive outside) fitted as o = mean + shift . (cos t, sin t)
// over their directions t from the ellipse's centre. `mean` is a size error;
// `shift` is how far the offsets move a fitted centre, as an offset that
// varies round the hole (a crescent, a lit side) does and a uniform one does
// not.
struct RimOffset {
  double mean_px = 0;
  cv::Point2d shift_px;
  int points = 0;
};
RimOffset rim_offset(const std::vector<cv::Point2d>& rim, const TruthHole& truth);

// The image's own edge against the true rim: on 360 rays from the ellipse's
// centre, the steepest grey change (over 1 px, of the face's polarity) within
// 2 px of the true rim, as rim_offset takes points. A detector cannot be
// expected to beat this on a clean image: it is where the picture puts the
// rim.
RimOffset image_edge_offset(const cv::Mat& gray, const TruthHole& truth);

// The information limit of a hole's centre (Cramer-Rao): with the sensor
// noise model added to this clean picture, how well could any unbiased
// estimator place the centre from the rim, even one that knew the rim's
// picture exactly? From the clean image's radial grey profile within 3 px of
// the true rim, smoothed a little along the rim (the face's grain is not the
// rim), the Fisher information of a shift of the hole's picture: the sum of
// (dI/dr)^2 (cos t, sin t)(cos t, sin t)^T / var over the band's area. It is
// a floor, not an estimate: it leaves out the clipping at 255 (which loses
// information) and that the profile is not known beforehand.
struct CentreBound {
  double sigma_x_px = 0, sigma_y_px = 0;
  // The mean distance of a 2-D Gaussian with those sigmas, as the centre
  // error is scored: sqrt(pi / 2) x their rms.
  double mean_error_px = 0;
  // The same with the rim's size unknown (fitted with the centre): a rim
  // whose edge is strong on one side only fixes the centre across that side
  // and its size together, and a faint far side must tell them apart.
  double free_size_mean_error_px = 0;
};
CentreBound centre_information_bound(const cv::Mat& clean, const TruthHole& truth,
                                     double variance_scale = 1.0);

// A hole's realism statistics from its truth (rim_stats at the ellipse's
// mean radius) with its centre's information limit under the sample's noise
// model.
RimStats rim_stats(const cv::Mat& clean, const TruthHole& truth);

}  // namespace raf::mechatag::dev
