// Several cameras into one view of the parts. Each camera's frame (its stamp
// already in the referee's time, see camera_clocks.hpp) becomes sightings
// with a covariance from what the camera knows of itself: the marker's size
// in pixels (how many mm a pixel spans at the part, which carries the
// distance), how far its corners scatter (measured by its pose's fit to
// the field markers: their reprojection error over the corners used), and
// the view angle (along the line of sight a pixel spans more floor). The
// part's height, known only to a few mm, shifts every camera's sighting
// along its own line of sight by the same height error: that is estimated
// with the part's track (tracker.hpp), not added to each sighting. Each
// sighting is checked against the other cameras' sightings of the same part
// within one time window and the part's track; a camera whose pose jumped or
// that disagrees with the others is set aside (its sightings unused) and
// taken back once it agrees again for a few frames. The parts' tracks
// (tracker.hpp) fold in every used sighting, weighted by its covariance, and
// predict across frames where no camera saw a part.
// Pure: no sockets, no files, no clock reads.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "raf/proto/detections.hpp"
#include "raf/referee/engine.hpp"
#include "raf/referee/tracker.hpp"

namespace raf::referee {

enum class Tracking {
  Kalman,  // the referee's own track on every camera's raw measurement
  Camera,  // each camera's own smoothing (the paper's IIR), fused per window
};
std::optional<Tracking> tracking_from_string(const std::string& name);
const char* to_string(Tracking tracking);

struct FusionSettings {
  Tracking tracking = Tracking::Kalman;
  TrackerSettings tracker;
  double window_s = 0.05;      // another camera's sighting this recent is compared and fused
  double part_marker_mm = 40;  // the part markers' side (field parts config)
  // A marker corner's scatter in the image (px, per axis) is measured by each
  // frame's pose fit; this is assumed when a frame reports no pose error,
  double pixel_sigma_px = 0.5;
  // and no corner is taken for better than this (a render's fit can be all
  // but perfect; a detector's corners are not).
  double min_corner_sigma_px = 0.05;
  double mm_per_px_unknown = 2;  // when a frame carries no corners for the part's marker
  double gate_sigma = 5;         // a sighting this many sigma off the others disagrees ...
  double min_disagree_mm = 25;   // ... when it is this far off too (no camera is perfect)
  // ... plus the part's speed times this: two cameras' frames are aligned
  // only as well as their transport delays are alike (a delay cannot be told
  // from a clock offset), so a moving part may differ by that much.
  double time_uncertainty_s = 0.1;
  double pose_jump_mm = 30;        // the camera's centre moved this much between frames: knocked
  int agree_frames_to_return = 3;  // a set-aside camera agreeing this many frames is taken back
  double silent_after_s = 0.5;     // no frame for this long: the camera is reported silent
  double keep_unseen_s = 0.5;      // a part no camera sees is predicted this long, then dropped
};

struct Sighting {
  int part_id = 0;
  Vec2d position = Vec2d::Zero();
  Mat2d cov = Mat2d::Identity();
  Vec2d height_shift = Vec2d::Zero();  // on the floor per mm of height error (tracker.hpp)
};

// What a frame says of its pose's fit: the RMS reprojection error over the
// field markers' corners and how many markers it used (0: not said).
struct PoseFit {
  std::optional<double> reprojection_error_px;
  int markers_used = 0;
};

struct CameraFrame {
  std::string camera_id;
  std::int64_t t_ns = 0;  // capture, in the referee's time
  std::int64_t frame = 0;
  std::optional<double> reprojection_error_px;
  int markers_used = 0;
  std::optional<Eigen::Vector3d> camera_position_mm;
  std::vector<Sighting> parts;
};

// A marker centre's noise in the image (px, per axis) from the pose's fit:
// the corners' scatter that the fit's residuals show (its 6 parameters
// taken out), over the marker's 4 corners, plus the pose's own error where
// the part is (a least-squares fit is off at a point by its mean leverage,
// 6 parameters over 2 n residuals).
double centre_sigma_px(const PoseFit& fit, const FusionSettings& settings);

// The sighting's covariance from the camera's centre, the part's centre (its
// height included), the mm spanned by one pixel at the part and the
// camera's pose fit (the height's error left out: see height_shift).
Mat2d sighting_cov(const std::optional<Eigen::Vector3d>& camera_mm, const Eigen::Vector3d& part_mm,
                   double mm_per_px, const PoseFit& fit, const FusionSettings& settings);
// How far a part seen from camera_mm and placed at its nominal height moves
// on the floor per mm it is really higher: tan(theta) away from the camera.
Vec2d height_shift(const Eigen::Vector3d& camera_mm, const Eigen::Vector3d& part_mm);

// A detections message as a camera frame at t_ns: invalid observations left
// out; the raw measurement when tracking is the referee's (the camera's
// smoothed one otherwise, or when it sent no raw one).
CameraFrame camera_frame(const proto::Detections& detections, std::int64_t t_ns,
                         const FusionSettings& settings);

struct FusedPart {
  int id = 0;
  TrackEstimate estimate;
  std::vector<std::string> cameras;  // the cameras whose sightings are in it (this window)
  std::int64_t last_seen_ns = 0;
};

struct CameraFusionStatus {
  std::string camera_id;
  bool set_aside = false;
  bool silent = false;
  std::string reason;  // why it is set aside, when it is
  std::uint64_t frames_used = 0, frames_set_aside = 0, times_set_aside = 0;
};

class Fusion {
 public:
  explicit Fusion(FusionSettings settings = {}) : settings_(settings) {}

  struct Added {
    std::optional<DetectionsFrame> frame;  // the engine's change: absent from a set-aside camera
    std::vector<std::string> log;          // a camera set aside or taken back
  };
  Added add(const CameraFrame& frame);

  // A part's fused state at t_ns (predicted from its last sighting).
  std::optional<FusedPart> part(int id, std::int64_t t_ns) const;
  std::vector<CameraFusionStatus> cameras(std::int64_t now_ns) const;
  // The latest capture time of a frame used (the referee's time; 0 before one).
  std::int64_t latest_ns() const { return latest_ns_; }
  const FusionSettings& settings() const { return settings_; }

 private:
  struct Stamped {
    Sighting sighting;
    std::int64_t t_ns = 0;
    // From this camera's previous sighting of the part (none: zero, and
    // unknown when it moves).
    Vec2d velocity = Vec2d::Zero();
    Mat2d velocity_cov = Mat2d::Zero();
  };
  struct Camera {
    CameraFusionStatus status;
    std::optional<Eigen::Vector3d> last_position_mm;
    std::int64_t last_frame_ns = 0;
    int agree_streak = 0;
    std::map<int, Stamped> latest;  // its last used sighting of each part
  };
  struct Reference {
    Sighting fused;
    bool from_cameras = false;  // another camera's sighting is in it, not only the track
  };
  struct Verdict {
    int compared = 0, disagree = 0, compared_cameras = 0, disagree_cameras = 0;
    std::vector<bool> rejected;  // per sighting
  };

  Verdict judge(const CameraFrame& frame) const;
  void update_health(Camera& cam, const CameraFrame& frame, const Verdict& v,
                     std::optional<double> jump_mm, std::vector<std::string>& log);
  void use(Camera& cam, const CameraFrame& frame, const Verdict& v);
  std::optional<Reference> reference(int part_id, const std::string& except,
                                     std::int64_t t_ns) const;
  std::optional<Sighting> fused_sightings(int part_id, const std::string& except, std::int64_t t_ns,
                                          std::vector<std::string>* who) const;
  DetectionsFrame engine_frame(const CameraFrame& frame) const;

  FusionSettings settings_;
  std::map<std::string, Camera> cameras_;
  std::map<int, PartTrack> tracks_;           // Kalman
  std::map<int, std::int64_t> last_seen_ns_;  // either mode
  std::int64_t latest_ns_ = 0;
};

}  // namespace raf::referee
