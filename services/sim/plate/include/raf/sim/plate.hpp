// raf-sim's MechaTag plates: a plate with two drilled holes seen by a pinhole
// camera, rendered by inverse mapping (one ray per sample, supersampled where
// the image has edges), with exact ground truth for every hole.
//
// Plate frame: origin on the top face, half way between the two hole centres;
// +x from the small hole to the large one; +z into the material (away from a
// camera that faces the plate), +y = z x x. Camera frame (OpenCV): x_cam =
// R * x_plate + t, so R = I, t = (0, 0, 150) is the plate facing the camera at
// 150 mm.
#pragma once

#include <array>
#include <atomic>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "raf/result.hpp"

namespace raf::sim {

struct PlateHole {
  std::string role;  // "small" or "large"
  double diameter_mm = 0;
  cv::Vec2d center_mm;  // on the top face, plate frame
};

struct PlateGeometry {
  std::vector<PlateHole> holes;
  double depth_mm = 3;              // through: plate thickness; blind: top face to cone vertex
  double drill_point_deg = 118;     // full angle of the blind hole's cone
  cv::Vec2d plate_size_mm{70, 45};  // the plate's outline (centred on the origin)

  // From config/mechatag.json's "marker" object: the holes in their order,
  // spaced spacing_mm apart along +x and centred on the origin.
  static Result<PlateGeometry> from_config(const nlohmann::json& mechatag);
};

enum class PlateMaterial { Steel, Pmma };
enum class HoleKind { Through, Blind };

// One of the paper's eight cases, e.g. "PBNI" = PMMA, blind, no illuminator.
struct PlateCase {
  PlateMaterial material = PlateMaterial::Pmma;
  HoleKind kind = HoleKind::Through;
  bool ring_light = false;

  std::string name() const;
  static Result<PlateCase> parse(const std::string& name);
  static std::vector<PlateCase> all();  // PTNI, PTI, PBNI, PBI, STNI, STI, SBNI, SBI
};

struct PlateCamera {
  int width = 1920;
  int height = 1200;
  double fx = 2048, fy = 2048, cx = 959.5, cy = 599.5;  // centre of the pixel grid

  cv::Matx33d K() const { return {fx, 0, cx, 0, fy, cy, 0, 0, 1}; }
  // From config/mechatag.json's "camera" object (principal point at the centre).
  static PlateCamera from_config(const nlohmann::json& mechatag);
};

struct PlatePose {
  cv::Matx33d R = cv::Matx33d::eye();
  cv::Vec3d t_mm{0, 0, 150};

  cv::Vec3d rvec() const;
  // Plate at `center_mm` (camera frame) rotated by Rx(rx) * Ry(ry) * Rz(rz) from facing the camera.
  static PlatePose from_angles(const cv::Vec3d& center_mm, double rx_deg, double ry_deg,
                               double rz_deg);
};

struct RenderOptions {
  int supersample = 8;     // samples per pixel side where the image has edges
  double read_noise = 0;   // grey levels (sigma); 0 with shot_noise 0: noiseless
  double shot_noise = 0;   // variance per grey level of signal (photon noise)
  std::uint64_t seed = 1;  // the noise's seed: same seed, same bytes
  // The effects an independent ray tracer shows and the default plates are
  // kind about: the room light has a directional part from above and to the
  // side whose light the rim shadows inside a hole (a blind hole's inside is a
  // crescent of light and shade, not a dark disc), the ring light saturates a
  // PMMA face (the hole is a faint grey disc on a clipped white face), and the
  // lens blurs the radiance before the sensor clips it (optical_blur_px).
  bool hard = false;
  double optical_blur_px = 1.0;  // Gaussian sigma of the lens's blur, hard plates only
};

// An ellipse: centre, semi-axes a >= b (px), angle of the a axis from +x (deg).
struct Ellipse {
  cv::Point2d center;
  double a = 0, b = 0;
  double angle_deg = 0;
};

// The image ellipse of a conic A x^2 + B xy + C y^2 + D x + E y + F = 0.
Ellipse ellipse_from_conic(const cv::Matx33d& conic);

struct HoleTruth {
  std::string role;
  double diameter_mm = 0;
  cv::Point2d center_px;    // the image of the circle's centre (not the ellipse centre)
  Ellipse rim;              // the image ellipse of the top rim
  cv::Matx33d rim_conic;    // the same as a conic (pixel coordinates, |C| normalised)
  cv::Vec3d center_cam_mm;  // the circle's centre in the camera frame
};

struct PlateTruth {
  std::string case_name;
  PlateCamera camera;
  PlatePose pose;
  std::vector<HoleTruth> holes;
  std::string sweep;  // "distance", "x", "y", "z" or "" (one-off)
  double sweep_value = 0;
};
nlohmann::json to_json(const PlateTruth& truth);

struct PlateImage {
  cv::Mat image;  // CV_8UC1
  PlateTruth truth;
};

// The ground truth alone (cheap; no rendering).
PlateTruth plate_truth(const PlateGeometry& geometry, const PlateCase& which,
                       const PlateCamera& camera, const PlatePose& pose);

// `cancel` (optional) set while rendering: stops at the next row; the image
// is then incomplete (the caller asked to stop and discards it).
PlateImage render_plate(const PlateGeometry& geometry, const PlateCase& which,
                        const PlateCamera& camera, const PlatePose& pose,
                        const RenderOptions& options = {},
                        const std::atomic<bool>* cancel = nullptr);

// The paper's sweeps: distance 100..150 % of the working distance in 10 %
// steps; rotations about x and y -10..10 deg and about z -15..15 deg in 5 deg
// steps at the working distance. The plate's centre sits slightly off the
// optical axis (offset_mm) so that no image is perfectly symmetric.
struct SweepPoint {
  std::string sweep;
  double value = 0;  // percent of the working distance, or degrees
  PlatePose pose;
};
std::vector<SweepPoint> paper_sweep(double working_distance_mm,
                                    cv::Vec2d offset_mm = cv::Vec2d(2.0, -1.5));

}  // namespace raf::sim
