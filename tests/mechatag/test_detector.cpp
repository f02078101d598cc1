// Detection accuracy on simulator plates (a small subset of the paper's
// sweep) against the renderer's ground truth, with committed tolerances.
#include <gtest/gtest.h>

#include <cmath>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include "raf/mechatag/config.hpp"
#include "raf/mechatag/detector.hpp"
#include "raf/sim/plate.hpp"

namespace {

using namespace raf;

struct Fixture {
  Json doc = *load_json_file(std::string(RAF_SOURCE_DIR) + "/config/mechatag.json");
  mechatag::MechaTagConfig config = *mechatag::parse_mechatag_config(doc, "mechatag.json");
  sim::PlateGeometry geometry = *sim::PlateGeometry::from_config(doc);
  sim::PlateCamera camera;

  // The simulated camera's intrinsics, as the detector takes them.
  raf::Intrinsics intrinsics() const { return raf::intrinsics_from(camera.K()); }
};

double rotation_error_deg(const cv::Matx33d& a, const cv::Matx33d& b) {
  cv::Vec3d r;
  cv::Rodrigues(a.t() * b, r);
  return cv::norm(r) * 180 / CV_PI;
}

struct Case {
  const char* name;
  cv::Vec3d angles;
  double distance_mm;
  sim::PlatePose pose() const {
    return sim::PlatePose::from_angles({2, -1.5, distance_mm}, angles[0], angles[1], angles[2]);
  }
};

// A subset of the paper's sweep, every case, PTNI facing the camera and
// tilted (its wall shows round the opening).
const Case kSubset[] = {{"PBI", {0, 0, 0}, 150},    {"PBNI", {10, 0, 0}, 150},
                        {"STI", {0, -10, 0}, 150},  {"SBNI", {0, 0, 15}, 180},
                        {"PTI", {5, 0, 0}, 225},    {"PTNI", {0, 0, 0}, 150},
                        {"PTNI", {0, 0, -10}, 165}, {"PTNI", {-10, 0, 0}, 150}};

// The targets: centre error <= 0.05 px mean on noiseless images, pose
// within 0.1 mm and 0.5 deg at 150 mm (here: means over the subset; single
// images a little looser). PTNI (through holes, no ring light) facing the
// camera is the case where the hole's wall shows all round the opening and
// merges with the rim's edge: the rims along rays (the default, which the
// independent sample needs) leave 0.2-0.26 px and up to 6 deg of tilt there on
// these sharp, unblurred plates (`ThroughHoleRimsAlongRays`); the contour
// rims with the wall-aware pose (rays_first: false) meet the targets.
TEST(Detector, NoiselessSubsetMatchesGroundTruth) {
  Fixture f;
  f.config.detector.rays_first = false;
  const mechatag::Detector detector(f.config);
  const auto k = f.intrinsics();
  double centre_sum = 0, t_sum = 0, r_sum = 0;
  int centres = 0, poses = 0;
  for (const Case& c : kSubset) {
    const auto pose = c.pose();
    const auto img =
        sim::render_plate(f.geometry, *sim::PlateCase::parse(c.name), f.camera, pose, {4, 0, 0, 1});
    const auto r = detector.detect(img.image, k);
    ASSERT_TRUE(r.found) << c.name << ": " << r.failure;
    ASSERT_EQ(r.holes.size(), 2u);
    EXPECT_EQ(r.center_model, "pole");
    for (int h = 0; h < 2; ++h) {
      EXPECT_EQ(r.holes[h].role, img.truth.holes[h].role);
      const double e = cv::norm(r.holes[h].center_px - img.truth.holes[h].center_px);
      EXPECT_LT(e, 0.1) << c.name;
      centre_sum += e, ++centres;
      EXPECT_GT(r.holes[h].circularity, 0.98);
    }
    ASSERT_TRUE(r.pose.has_value());
    const double t_err = cv::norm(r.pose->tvec_mm - pose.t_mm);
    const double r_err = rotation_error_deg(r.pose->R(), pose.R);
    // The pose targets hold at the working distance (150 mm); farther the
    // rims are smaller and the tilt less certain.
    const bool working_distance = c.distance_mm == 150;
    EXPECT_LT(t_err, working_distance ? 0.2 : 0.3) << c.name;
    EXPECT_LT(r_err, working_distance ? 0.8 : 1.5) << c.name;
    if (working_distance) t_sum += t_err, r_sum += r_err, ++poses;
    EXPECT_GT(r.confidence, 0.2);
  }
  EXPECT_LE(centre_sum / centres, 0.05);
  EXPECT_LE(t_sum / poses, 0.1);
  EXPECT_LE(r_sum / poses, 0.5);
}

TEST(Detector, TiltedCentreIsBetterThanEllipseCentre) {
  Fixture f;
  const mechatag::Detector detector(f.config);
  const auto k = f.intrinsics();
  const auto pose = sim::PlatePose::from_angles({2, -1.5, 150}, 10, 0, 0);
  const auto img =
      sim::render_plate(f.geometry, *sim::PlateCase::parse("STI"), f.camera, pose, {4, 0, 0, 1});
  const auto r = detector.detect(img.image, k);
  ASSERT_TRUE(r.found);
  const auto& t = img.truth.holes[1];
  EXPECT_GT(cv::norm(r.holes[1].ellipse_center_px - t.center_px), 0.2);  // the bias exists
  EXPECT_LT(cv::norm(r.holes[1].center_px - t.center_px), 0.05);         // and is removed
}

TEST(Detector, NoisyLowContrastBlindPmma) {
  Fixture f;
  const mechatag::Detector detector(f.config);
  const auto k = f.intrinsics();
  const auto pose = sim::PlatePose::from_angles({2, -1.5, 225}, 0, 5, 0);
  const auto img = sim::render_plate(f.geometry, *sim::PlateCase::parse("PBNI"), f.camera, pose,
                                     {4, 1.5, 0.02, 5});
  const auto r = detector.detect(img.image, k);
  ASSERT_TRUE(r.found) << r.failure;
  for (int h = 0; h < 2; ++h)
    EXPECT_LT(cv::norm(r.holes[h].center_px - img.truth.holes[h].center_px), 0.2);
}

// Through holes facing the camera: the wall shows as a band of 0..2.5 px
// round most of each opening and its far edge is the stronger one. Without
// the wall-aware pose the centres are off by tenths of a pixel; with it
// (noisy image too) they are within the targets.
TEST(Detector, ThroughHoleWallDoesNotPullTheCentres) {
  Fixture f;
  f.config.detector.rays_first = false;
  const auto k = f.intrinsics();
  const auto pose = sim::PlatePose::from_angles({2, -1.5, 150}, 0, 0, 5);
  const auto which = *sim::PlateCase::parse("PTNI");
  auto worst_error = [&](const mechatag::Detector& d, const sim::RenderOptions& o) {
    const auto img = sim::render_plate(f.geometry, which, f.camera, pose, o);
    const auto r = d.detect(img.image, k);
    EXPECT_TRUE(r.found) << r.failure;
    double worst = 0;
    for (std::size_t h = 0; h < r.holes.size(); ++h)
      worst = std::max(worst, cv::norm(r.holes[h].center_px - img.truth.holes[h].center_px));
    return r.found ? worst : 1e9;
  };
  auto unaware = f.config;
  unaware.detector.wall_min_band_px = 0;
  EXPECT_GT(worst_error(mechatag::Detector(unaware), {4, 0, 0, 1}), 0.2);
  const mechatag::Detector aware(f.config);
  EXPECT_LT(worst_error(aware, {4, 0, 0, 1}), 0.06);
  EXPECT_LT(worst_error(aware, {4, 1.5, 0.02, 3}), 0.2);
}

// The default path (rims along rays first, where the face ends) on the same
// subset: every case but PTNI within the targets above; PTNI within 0.3 px
// and 7 deg (the regression against the contour rims, kept visible).
TEST(Detector, SubsetWithRimsAlongRays) {
  Fixture f;
  const mechatag::Detector detector(f.config);
  const auto k = f.intrinsics();
  double sum = 0;
  int n = 0;
  for (const Case& c : kSubset) {
    const auto pose = c.pose();
    const auto img =
        sim::render_plate(f.geometry, *sim::PlateCase::parse(c.name), f.camera, pose, {4, 0, 0, 1});
    const auto r = detector.detect(img.image, k);
    ASSERT_TRUE(r.found) << c.name << ": " << r.failure;
    const bool ptni = std::string(c.name) == "PTNI";
    for (int h = 0; h < 2; ++h) {
      const double e = cv::norm(r.holes[h].center_px - img.truth.holes[h].center_px);
      EXPECT_LT(e, ptni ? 0.3 : 0.1) << c.name;
      if (!ptni) sum += e, ++n;
    }
    ASSERT_TRUE(r.pose.has_value());
    EXPECT_LT(rotation_error_deg(r.pose->R(), pose.R), ptni ? 7.0 : 1.5) << c.name;
  }
  EXPECT_LE(sum / n, 0.05);
}

// Hard plates (the effects of the independent sample) with its noise model:
// no wrong answer in any case, and every case's holes found at two poses but
// PBI's: a faint grey disc on a clipped face under noise of sigma 11 is what
// the detector does not yet find at these poses (bench_mechatag: 25 %); it
// must then say not found, with the reason.
TEST(Detector, HardPlatesWithTheSampleNoise) {
  Fixture f;
  const auto k = f.intrinsics();
  for (const auto& which : sim::PlateCase::all()) {
    const mechatag::Detector detector(f.config);
    int recognised = 0;
    for (const auto& pose : {sim::PlatePose::from_angles({2, -1.5, 165}, 0, 0, 0),
                             sim::PlatePose::from_angles({2, -1.5, 150}, -7, 0, 0)}) {
      sim::RenderOptions o{4, std::sqrt(3.0), 0.5, 11};
      o.hard = true;
      const auto img = sim::render_plate(f.geometry, which, f.camera, pose, o);
      const auto r = detector.detect(img.image, k);
      if (!r.found) {
        EXPECT_FALSE(r.failure.empty()) << which.name();
        continue;
      }
      for (int h = 0; h < 2; ++h) {
        const double e = cv::norm(r.holes[h].center_px - img.truth.holes[h].center_px);
        EXPECT_LT(e, 2.0) << which.name() << ": a wrong answer";
        recognised += e < 2.0;
      }
    }
    if (which.name() != "PBI") {
      EXPECT_EQ(recognised, 4) << which.name();
    }
  }
}

// A rim found on part of its circumference (a side light leaves an arc with
// no edge): a free ellipse through the rest extrapolates, the pose's image of
// the rim moved and scaled to the points does not. The large hole's rim is
// faded out over 150 degrees, the image gets heavy noise (sigma 20 grey
// levels); over eight noise draws the centre from the pose's shape is within
// 0.35 px each time and its mean error at most 0.8 of the free ellipse's
// (here 0.099 against 0.146 px).
TEST(Detector, ARimSeenOnPartOfItsCircumferenceKeepsItsCentre) {
  Fixture f;
  const auto k = f.intrinsics();
  const auto pose = sim::PlatePose::from_angles({2, -1.5, 165}, 8, -6, 0);
  const auto img =
      sim::render_plate(f.geometry, *sim::PlateCase::parse("STNI"), f.camera, pose, {4, 0, 0, 1});
  const auto& large = img.truth.holes[1];
  const auto& rim = large.rim;
  // The face's grey outside the arc; over a 150-degree sector of the hole
  // (tapered over 15 degrees each side) the picture is faded to 8 % of its
  // contrast against it: no edge is left there, and none made inside.
  cv::Mat wiped = img.image.clone();
  const double phi = rim.angle_deg * CV_PI / 180;
  std::vector<double> face;
  for (double t = 0; t < 2 * CV_PI; t += 0.01) {
    const cv::Point2d u(1.2 * rim.a * std::cos(t), 1.2 * rim.b * std::sin(t));
    const cv::Point2d q = rim.center + cv::Point2d(u.x * std::cos(phi) - u.y * std::sin(phi),
                                                   u.x * std::sin(phi) + u.y * std::cos(phi));
    face.push_back(wiped.at<std::uint8_t>(cvRound(q.y), cvRound(q.x)));
  }
  std::nth_element(face.begin(), face.begin() + face.size() / 2, face.end());
  const double grey = face[face.size() / 2];
  const int reach = static_cast<int>(1.4 * rim.a);
  for (int y = cvRound(rim.center.y) - reach; y <= cvRound(rim.center.y) + reach; ++y)
    for (int x = cvRound(rim.center.x) - reach; x <= cvRound(rim.center.x) + reach; ++x) {
      const cv::Point2d v = cv::Point2d(x, y) - rim.center;
      const double u = v.x * std::cos(phi) + v.y * std::sin(phi);
      const double w = -v.x * std::sin(phi) + v.y * std::cos(phi);
      if (std::hypot(u / rim.a, w / rim.b) > 1.3) continue;
      const double t = std::atan2(v.y, v.x) * 180 / CV_PI;  // image angle, degrees
      const double inside = std::min(t + 15, 135 - t);      // degrees into the sector
      if (inside <= -15) continue;
      const double keep = inside >= 0 ? 0.08 : 0.08 + 0.92 * (-inside / 15);
      auto& px = wiped.at<std::uint8_t>(y, x);
      px = cv::saturate_cast<std::uint8_t>(grey + keep * (px - grey));
    }
  double mean[2] = {0, 0};
  double worst_shaped = 0;
  constexpr int kDraws = 8;
  for (int shaped = 0; shaped < 2; ++shaped) {
    auto config = f.config;
    config.detector.rim_shape_from_pose = shaped == 1;
    const mechatag::Detector detector(config);
    for (int draw = 0; draw < kDraws; ++draw) {
      cv::Mat noisy;
      cv::Mat noise(wiped.size(), CV_32F);
      cv::RNG rng(100 + draw);
      rng.fill(noise, cv::RNG::NORMAL, 0, 20);
      wiped.convertTo(noisy, CV_32F);
      noisy += noise;
      noisy.convertTo(noisy, CV_8U);
      const auto r = detector.detect(noisy, k);
      ASSERT_TRUE(r.found) << "draw " << draw << " shaped " << shaped << ": " << r.failure;
      const double e = cv::norm(r.holes[1].center_px - large.center_px);
      mean[shaped] += e / kDraws;
      if (shaped) worst_shaped = std::max(worst_shaped, e);
    }
  }
  std::printf(
      "large hole's centre over %d draws: free ellipse %.3f px, pose's shape %.3f px "
      "(worst %.3f)\n",
      kDraws, mean[0], mean[1], worst_shaped);
  EXPECT_LT(worst_shaped, 0.35);
  EXPECT_LT(mean[1], 0.8 * mean[0]);
}

TEST(Detector, NothingToFind) {
  Fixture f;
  const mechatag::Detector detector(f.config);
  const cv::Mat blank(600, 800, CV_8U, cv::Scalar(128));
  const auto r = detector.detect(blank);
  EXPECT_FALSE(r.found);
  EXPECT_FALSE(r.failure.empty());
  EXPECT_GE(r.iterations, 1);
  EXPECT_FALSE(detector.detect(cv::Mat()).found);
}

// Two dark discs on a white face, fronto-parallel at 150 mm: the marker when
// their sizes and spacing are the marker's; `spacing` and `large_mm` change them.
cv::Mat two_discs(double spacing_mm, double large_mm) {
  cv::Mat img(1200, 1920, CV_8U, cv::Scalar(220));
  const double px_per_mm = 2048.0 / 150, shift = 16;
  auto disc = [&](double x_mm, double d_mm) {
    const cv::Point c(static_cast<int>((959.5 + x_mm * px_per_mm) * shift),
                      static_cast<int>(599.5 * shift));
    cv::circle(img, c, static_cast<int>(d_mm / 2 * px_per_mm * shift), cv::Scalar(40), -1,
               cv::LINE_AA, 4);
  };
  disc(-spacing_mm / 2, 8);
  disc(spacing_mm / 2, large_mm);
  cv::GaussianBlur(img, img, cv::Size(0, 0), 0.8);
  return img;
}

// A found reply is one whose measured answer fits the marker: a pair whose
// spacing or size is wrong at the pose it implies is refused, with the check
// that failed; so is one below min_confidence.
TEST(Detector, RefusesWhatTheChecksDoNotConfirm) {
  Fixture f;
  const auto k = f.intrinsics();
  const mechatag::Detector detector(f.config);
  const auto marker = detector.detect(two_discs(15, 10), k);
  ASSERT_TRUE(marker.found) << marker.failure;
  EXPECT_GT(marker.confidence, f.config.detector.min_confidence);
  for (const auto& [spacing, large] : {std::pair{17.5, 10.0}, std::pair{15.0, 11.5}}) {
    const auto r = detector.detect(two_discs(spacing, large), k);
    EXPECT_FALSE(r.found) << spacing << " mm apart, large " << large << " mm";
    EXPECT_FALSE(r.failure.empty());
    EXPECT_TRUE(r.holes.empty());
    EXPECT_FALSE(mechatag::to_proto(r).pose.has_value());
  }
  // Sizes no pose in the working range explains (0.5 where the marker's are
  // 0.8): refused before the pose, on their ratio.
  const auto unequal = detector.detect(two_discs(15, 16), k);
  EXPECT_FALSE(unequal.found);
  EXPECT_NE(unequal.failure.find("size ratio"), std::string::npos) << unequal.failure;
  auto strict = f.config;
  strict.detector.min_confidence = 0.999;
  const auto r = mechatag::Detector(strict).detect(two_discs(15, 10), k);
  EXPECT_FALSE(r.found);
  EXPECT_NE(r.failure.find("min_confidence"), std::string::npos) << r.failure;
}

// The marker (a faint small disc, a dark large one) among dark 5 mm discs
// placed where the votes pair each with the large hole (their spacing fits
// their sizes): every voted pair is refused, and the faint small hole gets no
// votes. The large hole's rim passes its own checks in those refused pairs:
// its partner, searched from the marker's geometry round that rim, is the
// small hole. Without that search: not found.
cv::Mat marker_among_distractors() {
  cv::Mat img(1200, 1920, CV_8U, cv::Scalar(240));
  const double px_per_mm = 2048.0 / 150, shift = 16;
  auto disc = [&](cv::Point2d at_mm, double d_mm, int grey) {
    const cv::Point c(static_cast<int>((959.5 + at_mm.x * px_per_mm) * shift),
                      static_cast<int>((599.5 + at_mm.y * px_per_mm) * shift));
    cv::circle(img, c, static_cast<int>(d_mm / 2 * px_per_mm * shift), cv::Scalar(grey), -1,
               cv::LINE_AA, 4);
  };
  const cv::Point2d large_at(7.5, 0);
  disc({-7.5, 0}, 8, 200);
  disc(large_at, 10, 40);
  // A pair's spacing is 15 mm / 4.5 mm per summed radius: 12.5 mm for 5 + 10 mm.
  for (const double deg : {0.0, 70.0, -70.0})
    disc(large_at + 12.5 * cv::Point2d(std::cos(deg * CV_PI / 180), std::sin(deg * CV_PI / 180)), 5,
         40);
  cv::GaussianBlur(img, img, cv::Size(0, 0), 0.8);
  return img;
}

TEST(Detector, PartnerOfACleanRimInRefusedPairs) {
  Fixture f;
  const auto k = f.intrinsics();
  // Neither the contour loop (its thresholds stop below the faint disc's
  // 200 grey, no local contrast) nor the votes (Canny's threshold above its
  // edge, not the dark discs') see the faint disc: only the search does.
  f.config.detector.local_contrast = false;
  f.config.detector.threshold_max = 180;
  f.config.detector.hough_canny = 300;
  const cv::Mat img = marker_among_distractors();
  const auto r = mechatag::Detector(f.config).detect(img, k);
  ASSERT_TRUE(r.found) << r.failure;
  EXPECT_EQ(r.seed, "anchor partner");
  const double px_per_mm = 2048.0 / 150;
  for (int h = 0; h < 2; ++h) {
    const cv::Point2d truth(959.5 + (h == 0 ? -7.5 : 7.5) * px_per_mm, 599.5);
    EXPECT_LT(cv::norm(r.holes[h].center_px - truth), 0.3) << r.holes[h].role;
  }
  auto without = f.config;
  without.detector.anchor_partners = false;
  const auto refused = mechatag::Detector(without).detect(img, k);
  EXPECT_FALSE(refused.found);
  EXPECT_FALSE(refused.failure.empty());
}

TEST(DetectorConfig, OverridesAreCheckedAndNamed) {
  Fixture f;
  auto ok = mechatag::apply_detector_overrides(f.config.detector, {{"threshold_step", 20}});
  ASSERT_TRUE(ok.ok());
  EXPECT_EQ(ok->threshold_step, 20);
  auto unknown = mechatag::apply_detector_overrides(f.config.detector, {{"thresold", 1}});
  ASSERT_FALSE(unknown.ok());
  EXPECT_NE(unknown.error().message.find("thresold"), std::string::npos);
  EXPECT_FALSE(mechatag::apply_detector_overrides(f.config.detector, {{"median_ksize", 4}}).ok());
  EXPECT_FALSE(mechatag::apply_detector_overrides(f.config.detector, {{"canny_low", "x"}}).ok());
  auto bad = f.doc;
  bad["marker"]["holes"][1]["diameter_mm"] = 8.0;
  EXPECT_FALSE(mechatag::parse_mechatag_config(bad, "x").ok());
}

// Every key of the file is one the service reads: a misspelt or a removed key
// is refused by name, never a setting that silently does nothing.
TEST(DetectorConfig, StrictKeysNamedInTheError) {
  Fixture f;
  EXPECT_DOUBLE_EQ(f.config.marker.drill_point_deg, 118.0);
  auto refused = [&](Json doc, const std::string& name) {
    const auto r = mechatag::parse_mechatag_config(doc, "mechatag.json");
    EXPECT_FALSE(r.ok()) << name;
    if (!r.ok()) {
      EXPECT_NE(r.error().message.find(name), std::string::npos) << r.error().message;
      EXPECT_NE(r.error().message.find("mechatag.json"), std::string::npos) << r.error().message;
    }
  };
  auto removed = f.doc;
  removed["camera"]["pixel_um"] = 5.86;
  refused(removed, "camera.pixel_um");
  auto misspelt = f.doc;
  misspelt["marker"]["spacing"] = 15.0;
  refused(misspelt, "marker.spacing");
  auto top = f.doc;
  top["detectors"] = Json::object();
  refused(top, "detectors");
  auto hole = f.doc;
  hole["marker"]["holes"][0]["diameter"] = 8.0;
  refused(hole, "marker.holes[0].diameter");
  auto cone = f.doc;
  cone["marker"]["drill_point_deg"] = 0.0;
  refused(cone, "marker.drill_point_deg");
  auto typed = f.doc;
  typed["camera"]["focal_px"] = "2048";
  refused(typed, "camera.focal_px");
}

}  // namespace
