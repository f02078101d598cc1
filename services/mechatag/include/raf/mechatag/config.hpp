// config/mechatag.json as types: the marker (hole pair), the camera the
// paper used (default intrinsics), and every parameter of the detector.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "raf/json_file.hpp"
#include "raf/result.hpp"

namespace raf::mechatag {

struct HoleSpec {
  std::string role;  // "small" or "large"
  double diameter_mm = 0;
};

struct MarkerSpec {
  std::vector<HoleSpec> holes;  // [small, large] after loading (sorted by diameter)
  double spacing_mm = 15;
  double depth_mm = 3;
  // The full angle of a blind hole's drill-point cone (118 for a twist
  // drill): the plate simulator renders the cone with it. The detector finds
  // the top rim, which the cone does not change.
  double drill_point_deg = 118;
  const HoleSpec& small() const { return holes[0]; }
  const HoleSpec& large() const { return holes[1]; }
};

struct CameraDefaults {
  int width_px = 1920;
  int height_px = 1200;
  double focal_px = 2048;
  double working_distance_mm = 150;
};

// The paper's closed loop (threshold .. second feedback) plus our sub-pixel
// refinement. Areas are in full-resolution pixels even though the loop runs
// on a reduced image (coarse_levels pyramid levels).
struct DetectorParams {
  // The paper's loop.
  int threshold_start = 60;
  int threshold_step = 15;
  int threshold_max = 220;
  int median_ksize = 5;
  double canny_low = 50;
  double canny_high = 150;
  double min_area_px = 200;
  double max_area_px = 200000;
  double min_circularity = 0.80;
  double min_convexity = 0.95;
  double max_shape_factor_error = 0.15;
  double roi_margin = 1.5;
  int max_iterations = 12;
  // Ours: speed, the marker's pair check, low contrast, sub-pixel refinement.
  int coarse_levels = 2;               // the loop runs on a 1/2^levels image
  double area_ratio_tolerance = 0.35;  // small/large area vs (D1/D2)^2, relative
  double spacing_tolerance = 0.25;     // centre distance vs expected, relative
  bool local_contrast = true;          // retry the loop on a CLAHE image
  double clahe_clip = 3.0;
  int clahe_tiles = 8;
  double edge_sigma = 0.8;         // Gaussian smoothing before gradients (px)
  double edge_band_px = 2.5;       // search band around the current ellipse
  double min_edge_gradient = 2.0;  // grey levels per px
  int refine_passes = 2;
  double robust_k = 2.5;  // residuals beyond k * MAD-sigma are outliers
  bool pose = true;       // estimate pose when intrinsics are known
  // A tilted hole shows its wall between the top rim and the rim depth_mm
  // below. When the first pose fits the rim points worse than
  // wall_trigger_ratio x the free ellipses do, the wall is suspected: under
  // the pose, points where that band is narrower than wall_min_band_px (the
  // two edges merge) only bound the rims (0: no wall-aware pose); passes of
  // pose + reselection, from restarts when the fit stays above the gate.
  double wall_trigger_ratio = 1.5;
  double wall_min_band_px = 3.5;
  int wall_passes = 3;
  double wall_rms_gate_px = 0.08;  // above: also start from tilted poses
  double wall_restart_deg = 4;     // the tilt of those starts
  // Second seeds, when the loop's pair fails the checks or there is none (a
  // blind hole under side light, a saturated face where a hole is a faint
  // grey disc): cv::HoughCircles on the reduced image, radii from the
  // camera's focal length, the hole sizes and the working range.
  bool circle_seeds = true;
  bool contour_rims = true;  // the loop's pair refined round its contours first
  double hough_canny = 20;   // Canny's high threshold inside HoughCircles (faint discs: low)
  double hough_votes = 10;   // accumulator threshold (reduced image)
  int max_seed_pairs = 4;
  // When no two voted circles make a pair: the strongest with its partner
  // (either role) placed by the marker's geometry (the other hole's size at the
  // spacing, the direction where that circle's edge is strongest).
  bool partner_seeds = true;
  // When every seed pair is refused, the holes whose rims passed their own
  // checks in those pairs (the votes paired them with a texture's or the
  // plate edge's circle) are searched for partners the same way.
  bool anchor_partners = true;
  // An anchor's partner whose rim no ray can find (a few grey levels of edge
  // under a noise sigma of ten) by the edge along its whole circumference at
  // once, with the shape the anchor predicts (faint_rim.hpp). It must stand
  // min_faint_significance standard deviations above the noise (the best of
  // the search on a plain face: 1.4-4.7; the development sample's PBI/003
  // large rim: 14-26) and be spread over at least min_faint_spread of the
  // sectors (a plate's border crossing the circle: 0.08; noise: 0.3-0.6).
  // The anchor's rim gives the partner's shape, size and place, so it must be
  // seen round min_faint_anchor_coverage of its circumference.
  bool faint_partners = true;
  double min_faint_anchor_coverage = 0.75;
  double min_faint_significance = 10;
  double min_faint_spread = 0.25;
  // The fit's centre is checked against its own standard error: each sector
  // whose own edge is significant gives that edge's offset, a common offset
  // and the centre's shift along the sectors' normals explain them, and the
  // scatter left and the sectors' directions give the shift's covariance
  // (large where the edge shows on one side only). At most this (larger
  // axis), so that 2 px is beyond 2.5 of them; fewer than four such sectors
  // give no figure, and are refused.
  double max_faint_centre_sigma_px = 0.75;
  double min_distance_mm = 100;  // working range: seeds' radii and the pose's check
  double max_distance_mm = 300;
  double max_tilt_deg = 30;
  // The rim from rays out of the seed (polarity-free: a lit wall is brighter
  // than the face, a shaded one darker): the image resampled on rays, smoothed
  // along the rim more than across it, the outermost edge above rim_noise_k
  // times the noise of that derivative (estimated from the image itself).
  double rim_radial_sigma_px = 1.0;
  double rim_tangential_sigma_px = 3.0;
  double rim_noise_k = 4.0;
  double rim_low_contrast_factor = 3.0;  // a failed pair is retried smoothed this much more
  // Where on that edge the rim is: the edge's peak is pulled inwards by what
  // lies just inside the rim (a wall band whose far edge merges with the
  // rim's, a lit spot seen through the hole, a crescent of shade), outwards
  // by a low-contrast soft ramp; the face's own end is not. With
  // rim_face_knee the rim is where the face's plateau ends (the outermost
  // extremum of the second derivative across the edge) moved in by the blur
  // of the edge (half the distance between the edge's two knees, the lower
  // quartile over the hole's rays: rays where nothing merges).
  bool rim_face_knee = true;
  double rim_knee_min_snr = 3.0;
  // A hole whose edge is below rim_knee_min_snr times the noise floor on most
  // rays of its seed's band (a faint grey disc, a shaded blind hole) is
  // smoothed along the rim rim_low_contrast_factor times as much in its later
  // passes (at most a sixth of a radian of arc).
  bool rim_faint_smoothing = true;
  // Each centre from the pose's image of its rim, moved and scaled to the rim
  // points (three parameters, Tukey's cut at rim_shape_robust_k robust
  // sigmas), not from a free ellipse (five): a rim found on part of its
  // circumference fixes five poorly. The cut is wider than the free fit's
  // (robust_k): these residuals also hold the rim points' bias that varies
  // round the hole, which a free ellipse's shape partly takes.
  bool rim_shape_from_pose = true;
  double rim_shape_robust_k = 4.0;
  // The pose fits, besides its six freedoms, one offset of every rim point
  // outside the circles' images (pose.hpp, PoseOptions): an edge's bias on a
  // blurred rim, else taken for a tilt about the line through the holes.
  // An offset beyond max_pose_rim_bias_px (the rim points' size bias measured
  // on the sample and our renders reaches 0.61 px) is something else: the
  // pose without the offset is kept.
  bool pose_rim_bias = true;
  double max_pose_rim_bias_px = 0.6;
  // The rims along rays from the loop's pair first; the contour rims (with
  // the wall-aware pose) only when those fail the checks.
  bool rays_first = true;
  // The checks a reply must pass to say found (else found: false, the reason).
  double min_rim_coverage = 0.4;  // share of 5-degree sectors with rim points, per hole
  double max_rim_rms_px = 0.5;    // ellipse fit residual, per hole
  double max_pose_rms_px = 0.6;   // both rims against the circles of the pose
  double max_size_error = 0.03;   // rim radius and spacing on the plate, relative
  double max_roundness = 0.02;    // rms radius spread on the plate / radius
  // Each reported centre against the pose's image of that hole's centre (the
  // pose has six freedoms, the two rims ten measurements): half the 2 px
  // within which an answer counts as right.
  double max_centre_disagreement_px = 1.0;
  // Each rim's centre standard error from its 15-degree sectors
  // (centre_standard_error: the sectors' mean offsets from the fitted rim,
  // explained by a common offset and the centre's shift): a quarter of the
  // 2 px within which an answer counts as right, so that 2 px is four of
  // them. A rim found on one side only, or whose arcs disagree, cannot
  // vouch for its centre however well the pose fits it.
  double max_centre_sigma_px = 0.5;
  // The rim is the outermost edge: in no 15-degree sector of a rim may the
  // mean grey profile show an edge from 3 px to max(11 px, a quarter of the
  // radius) outside it stronger than this times the rim's own edge (median
  // over the sectors). A faint arc of the true rim, whose rays took an edge
  // inside the hole instead, shows there once its rays are averaged. Right
  // answers measured up to 0.96 with the noise model (1.17 at twice its
  // variance), wrong ones 1.76-3.6. A faint partner's rim, at the noise in
  // every sector, is measured along its whole rim (faint_rim.hpp).
  double max_outer_edge_ratio = 1.5;
  double min_confidence = 0.1;  // the least margin of the checks a reply needs
};

struct MechaTagConfig {
  MarkerSpec marker;
  CameraDefaults camera;
  DetectorParams detector;
};

// Parses the "marker", "camera" and "detector" objects; errors name the key.
Result<MechaTagConfig> parse_mechatag_config(const Json& doc, const std::string& where);
Result<MechaTagConfig> load_mechatag_config(const std::filesystem::path& file);

// Applies a partial "detector" object (the configure request); unknown keys,
// wrong types and out-of-range values are refused and nothing changes.
Result<DetectorParams> apply_detector_overrides(const DetectorParams& base, const Json& changes);
Json to_json(const DetectorParams& p);

}  // namespace raf::mechatag
