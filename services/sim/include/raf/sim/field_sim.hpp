// raf-sim's field API: the contract between the simulator (services/sim) and
// its users (raf-camera's `sim:SCENARIO` source, accuracy tests, the demo).
// The simulator may add to it; it must not change what is declared here
// without updating every user.
#pragma once

#include <array>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "raf/field.hpp"
#include "raf/intrinsics_cv.hpp"
#include "raf/result.hpp"

namespace raf::sim {

// Camera extrinsics: x_cam = R * x_field + t (OpenCV's convention, mm).
struct CameraPose {
  cv::Vec3d rvec;                 // Rodrigues of R
  cv::Vec3d tvec_mm;              // t
  cv::Vec3d position_mm() const;  // camera centre in the field frame: -R^T t
  // A camera at `eye` looking at `target`, with the image's up roughly
  // towards +z of the field (or +y when looking straight down).
  static CameraPose look_at(const cv::Vec3d& eye_mm, const cv::Vec3d& target_mm);
};

struct PartTruth {
  int id = 0;
  std::string type;           // "R", "G" or "B" (colour of the body)
  double x_mm = 0, y_mm = 0;  // centre of the top marker, field frame
  double z_mm = 65;           // height of the top marker
  double yaw_deg = 0;         // rotation about +z of the marker's top edge from +y
  bool visible = false;       // all four top-marker corners inside the image and unoccluded
  std::array<cv::Point2d, 4> corners_px{};  // projected top-marker corners, OpenCV order
};

struct MarkerTruth {
  int id = 0;
  std::string kind;  // "floor" or "wall"
  bool visible = false;
  std::array<cv::Point2d, 4> corners_px{};  // OpenCV order TL, TR, BR, BL
};

struct FrameTruth {
  std::int64_t frame = 0;
  std::int64_t t_capture_ns = 0;  // scenario time since its start
  Intrinsics intrinsics;
  CameraPose camera;
  std::vector<PartTruth> parts;
  std::vector<MarkerTruth> markers;
};
nlohmann::json to_json(const FrameTruth& truth);
Result<FrameTruth> frame_truth_from_json(const nlohmann::json& j);

// Projects field points (mm) with OpenCV's model (cv::projectPoints).
std::vector<cv::Point2d> project_points(const Intrinsics& intrinsics, const CameraPose& pose,
                                        const std::vector<cv::Point3d>& points_mm);

struct SimFrame {
  cv::Mat image;  // CV_8UC3 BGR (or CV_8UC1 when the scenario asks for mono)
  FrameTruth truth;
};

// A scenario file (JSON): camera pose(s) over time, parts with keyframed
// trajectories, frame rate, duration, photometric settings, a seed.
class Scenario {
 public:
  static Result<Scenario> load(const std::filesystem::path& file);
  static Result<Scenario> from_json(const nlohmann::json& j, const std::string& where);
  // The same with an explicit configuration folder (cameras.json, parts.json,
  // field.json are read from it to check profile names, part ids, walls).
  // Without one: the scenario file's ../ (config/scenarios/ -> config/), then
  // $RAF_CONFIG_DIR, then the source tree's config/.
  static Result<Scenario> load(const std::filesystem::path& file,
                               const std::filesystem::path& config_dir);
  static Result<Scenario> from_json(const nlohmann::json& j, const std::string& where,
                                    const std::filesystem::path& config_dir);
  double fps() const;
  std::int64_t frame_count() const;
  std::string name() const;
  std::uint64_t seed() const;
  std::int64_t t_capture_ns(std::int64_t frame_index) const;
  // Where every part is at a frame (id, type, position, yaw), without
  // rendering: the truth of every frame for an evaluation, where a render's
  // is for a few. Visibility and corners are the renderer's (left unset).
  std::vector<PartTruth> parts_at(std::int64_t frame_index) const;
  std::string image_format() const;  // "png" or "jpg"
  int jpeg_quality() const;          // for image_format() == "jpg"
  Intrinsics intrinsics() const;
  const nlohmann::json& json() const { return json_; }
  struct Impl;
  std::shared_ptr<const Impl> impl() const { return impl_; }

 private:
  nlohmann::json json_;
  std::shared_ptr<const Impl> impl_;
};

// Renders frames of a scenario; deterministic for a given scenario and seed.
class FieldRenderer {
 public:
  FieldRenderer(Field field, PartsConfig parts);
  ~FieldRenderer();
  SimFrame render(const Scenario& scenario, std::int64_t frame_index, bool noiseless = false) const;

 private:
  struct State;
  std::unique_ptr<State> state_;
};

}  // namespace raf::sim
