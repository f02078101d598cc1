// The parsed form of a scenario file, shared by the scenario parser and the
// renderer (internal to raf_sim).
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "raf/sim/field_sim.hpp"

namespace raf::sim {

// A keyframed value: linear interpolation between keyframes, held before the
// first and after the last; a keyframe marked `step` is jumped to (no ramp
// from the previous one), e.g. a camera that is knocked.
template <std::size_t N>
struct Track {
  struct Key {
    double t_s = 0;
    std::array<double, N> v{};
    bool step = false;
  };
  std::vector<Key> keys;

  std::array<double, N> at(double t_s) const {
    if (t_s <= keys.front().t_s) return keys.front().v;
    for (std::size_t i = 1; i < keys.size(); ++i) {
      const Key& b = keys[i];
      if (t_s >= b.t_s) continue;
      const Key& a = keys[i - 1];
      if (b.step) return a.v;
      const double u = (t_s - a.t_s) / (b.t_s - a.t_s);
      std::array<double, N> out{};
      for (std::size_t k = 0; k < N; ++k) out[k] = a.v[k] + u * (b.v[k] - a.v[k]);
      return out;
    }
    return keys.back().v;
  }
};

struct PartTrack {
  int id = 0;
  std::string type;  // at the start
  Track<4> path;     // x, y, z (top of the part), yaw_deg
  // Type changes: from t_s on, the part is of that type (a machine's work).
  std::vector<std::pair<double, std::string>> type_changes;

  const std::string& type_at(double t_s) const {
    const std::string* out = &type;
    for (const auto& [t, ty] : type_changes)
      if (t_s >= t) out = &ty;
    return *out;
  }
};

// An occluder such as a robot body: a box on the floor, keyframed like a part.
struct ClutterTrack {
  std::string name;
  cv::Vec3d size_mm;
  cv::Vec3d color_bgr;
  Track<3> path;  // x, y, yaw_deg
};

// The largest defocus a scenario may ask for: its 8-bit kernel stays within
// a level of cv::GaussianBlur's (a test checks) and its radius small.
constexpr double kMaxDefocusSigmaPx = 8;

// A bright spot of stray light (a lamp's reflection): a Gaussian added to the
// image, `gain` times full scale at its centre.
struct GlareSpot {
  double x_px = 0, y_px = 0;  // centre in the image
  double sigma_px = 20;
  double gain = 0.5;
};

struct Photometry {
  double exposure = 1.0;        // gain on the rendered radiance
  double gamma = 1.0;           // output = 255 * (v / 255)^(1 / gamma)
  double read_noise_dn = 0;     // sigma of the read noise, in 8-bit levels
  double shot_noise_gain = 0;   // variance per level: sigma^2 = read^2 + gain * level
  double defocus_sigma_px = 0;  // Gaussian blur
  double motion_blur_px = 0;    // length of a linear motion blur
  double motion_blur_angle_deg = 0;
  double vignetting = 0;       // relative darkening at the image corners (cos^4-like)
  double light_gradient = 0;   // relative change of the light across the image
  double light_angle_deg = 0;  // direction of that change in the image
  double shadow_strength = 0;  // darkening under the parts' and robots' shadows
  std::array<double, 2> shadow_offset_mm{25, -15};  // where a shadow falls from its box
  double shadow_blur_mm = 15;                       // soft edge of the shadows
  int jpeg_quality = 0;                             // 0: no JPEG round trip inside the pipeline
  std::vector<GlareSpot> glare;
  // How long the shutter is open: whatever moves during it (parts, robots,
  // the camera) is smeared over its path, by averaging clean frames drawn
  // at instants across the exposure. 0: an instant.
  double exposure_time_s = 0;

  bool any() const {
    return exposure != 1.0 || gamma != 1.0 || read_noise_dn > 0 || shot_noise_gain > 0 ||
           defocus_sigma_px > 0 || motion_blur_px > 0 || vignetting > 0 || light_gradient > 0 ||
           shadow_strength > 0 || jpeg_quality > 0 || !glare.empty();
  }
};

struct Scenario::Impl {
  std::string name;
  Intrinsics intrinsics;
  Track<6> camera;  // eye xyz, target xyz (mm)
  std::vector<PartTrack> parts;
  std::vector<ClutterTrack> clutter;
  double fps = 10;
  std::int64_t frames = 1;
  std::uint64_t seed = 1;
  bool mono = false;
  std::string image_format = "png";
  int jpeg_quality = 95;
  Photometry photometry;

  double time_s(std::int64_t frame) const { return double(frame) / fps; }
  CameraPose camera_pose(double t_s) const;
  // Where each part is at a frame: id, type, position and yaw (no corners,
  // no visibility: those need the camera and the scene).
  std::vector<PartTruth> part_places(std::int64_t frame) const;
};

}  // namespace raf::sim
