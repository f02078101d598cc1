// The detector on the independent development sample (ray-traced plates the
// detector was not tuned to, shared/data/mechatag-dev beside the checkout),
// clean and with the sample's noise model, scored as its README says. No
// wrong answer is allowed anywhere; recognition and centre error are held to
// the committed figures (bench/mechatag/REPORT.md has the full table).
#include <gtest/gtest.h>

#include <functional>
#include <map>
#include <memory>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "dev_sample.hpp"
#include "raf/mechatag/config.hpp"
#include "score_cases.hpp"

namespace {

using namespace raf;

struct Floors {
  double min_rr;       // recognised holes / holes, with noise
  double max_mean_px;  // mean centre error over recognised holes, with noise
};

// Committed from the run (REPORT.md; noise: PTNI 0.10, PTI 0.04,
// steel 0.06-0.10 px): every hole of every case is found. PBI (a saturated
// PMMA face where a hole is a faint grey disc, noise sigma 11) needs the
// faint partner on PBI/003, whose large rim no ray finds. The blind PMMA
// holes are not yet within 0.2 px with the noise (PBNI 0.36, PBI 0.27; their
// information limits, the bench's table, are 0.054 and 0.124 px).
const std::map<std::string, Floors> kFloors = {
    {"PTNI", {1.0, 0.15}}, {"PTI", {1.0, 0.1}}, {"PBNI", {1.0, 0.45}}, {"PBI", {1.0, 0.35}},
    {"STNI", {1.0, 0.1}},  {"STI", {1.0, 0.1}}, {"SBNI", {1.0, 0.15}}, {"SBI", {1.0, 0.15}},
};

TEST(DevSample, NoWrongAnswerAndTheCommittedRecognition) {
  const auto dir = mechatag::dev::default_dir();
  auto sample = mechatag::dev::load(dir);
  ASSERT_TRUE(sample) << sample.error().message
                      << " (the development sample is expected at ../shared/data/mechatag-dev "
                         "beside the checkout, tests/mechatag/data/mechatag-dev, or "
                         "RAF_MECHATAG_DEV)";
  auto cases = mechatag::test::score_cases(*sample);
  for (const auto& [name, floors] : kFloors) {
    ASSERT_TRUE(cases.count(name)) << name;
    const auto& n = cases[name][1];
    EXPECT_GE(n.rr(), floors.min_rr) << name;
    if (!n.errors_px.empty()) {
      EXPECT_LE(n.mean_error_px(), floors.max_mean_px) << name;
    }
    std::printf("%-5s RR clean %.0f%% noise %.0f%%, mean err noise %.3f px\n", name.c_str(),
                100 * cases[name][0].rr(), 100 * n.rr(), n.mean_error_px());
  }
}

// A development image with noise draw `draw` (0: the sample's own), the
// configuration as committed but for `change`.
struct DevDetection {
  mechatag::DetectionResult result;
  mechatag::dev::ImageScore score;
};

DevDetection detect_dev(const std::string& image, int draw,
                        const std::function<void(mechatag::DetectorParams&)>& change) {
  auto sample = mechatag::dev::load(mechatag::dev::default_dir());
  EXPECT_TRUE(sample) << sample.error().message;
  auto doc = load_json_file(std::string(RAF_SOURCE_DIR) + "/config/mechatag.json");
  EXPECT_TRUE(doc);
  auto config = *mechatag::parse_mechatag_config(*doc, "mechatag.json");
  change(config.detector);
  for (std::size_t i = 0; sample && i < sample->images.size(); ++i) {
    const auto& t = sample->images[i];
    if (t.image != image) continue;
    const cv::Mat clean = cv::imread((sample->dir / t.image).string(), cv::IMREAD_GRAYSCALE);
    const cv::Mat img =
        mechatag::dev::add_sensor_noise(clean, mechatag::dev::noise_draw_seed(i, draw));
    auto r = mechatag::Detector(config).detect(img, sample->calibration);
    return {r, mechatag::dev::score(r, t)};
  }
  ADD_FAILURE() << image << " is not in the sample";
  return {};
}

DevDetection detect_pbi003(const std::function<void(mechatag::DetectorParams&)>& change) {
  return detect_dev("PBI/003.png", 0, change);
}

// The voting finds the small hole's circle and not the faint large one's.
// Without partner seeds there is no candidate at all; with them the large
// hole's seed is placed from the geometry and the refined pair reaches the
// checks (which refuse it, the large rim being too short for its rays).
TEST(DevSample, PartnerSeedFromTheMarkersGeometry) {
  const auto without = detect_pbi003([](auto& p) {
    p.partner_seeds = false;
    p.faint_partners = false;
  });
  const auto with = detect_pbi003([](auto& p) { p.faint_partners = false; });
  EXPECT_FALSE(without.result.found);
  EXPECT_EQ(without.result.failure, "no hole pair passed the evaluation");
  EXPECT_FALSE(with.result.found);
  EXPECT_NE(with.result.failure, "no hole pair passed the evaluation") << with.result.failure;
}

// The small hole's rim passes its own checks, so it is an anchor; the large
// rim's rays find too little of it, but its whole circumference at once
// (faint_partners) stands out of the noise, and the pair passes the checks
// with both centres within 2 px.
TEST(DevSample, AFaintPartnerByItsWholeRim) {
  const auto faint = detect_pbi003([](auto&) {});
  ASSERT_TRUE(faint.result.found) << faint.result.failure;
  EXPECT_EQ(faint.result.seed, "faint partner");
  ASSERT_EQ(faint.result.holes.size(), 2u);
  EXPECT_FALSE(faint.result.holes[0].faint.has_value());
  ASSERT_TRUE(faint.result.holes[1].faint.has_value());
  EXPECT_GE(faint.result.holes[1].faint->significance, 10);
  EXPECT_EQ(faint.score.recognised, 2);
  EXPECT_FALSE(faint.score.wrong);
}

// PBI/001's 12th noise draw: the voted circles' pair has a large rim found
// on 150 degrees of its circumference, one arc of it 3 px inside the true
// rim, and every check at the pose passes; the pair's large centre is 2.35 px
// off. Its centre's standard error from its rim's sectors (0.63 px) is over
// max_centre_sigma_px, so that pair is refused and the next one answers.
TEST(DevSample, ARimSeenOnOneSideCannotVouchForItsCentre) {
  const auto unchecked =
      detect_dev("PBI/001.png", 12, [](auto& p) { p.max_centre_sigma_px = 1e9; });
  ASSERT_TRUE(unchecked.result.found) << unchecked.result.failure;
  EXPECT_TRUE(unchecked.score.wrong) << "the draw no longer shows the wrong pair";
  ASSERT_EQ(unchecked.result.holes.size(), 2u);
  EXPECT_GT(unchecked.result.holes[1].centre_sigma_px, 0.5);
  const auto checked = detect_dev("PBI/001.png", 12, [](auto&) {});
  EXPECT_FALSE(checked.score.wrong);
  if (checked.result.found) {
    for (const auto& h : checked.result.holes) EXPECT_LE(h.centre_sigma_px, 0.5) << h.role;
  }
}

// The noise model as the README defines it: mean kept, variance 0.5 I + 3.
TEST(DevSample, SensorNoiseMatchesTheModel) {
  for (int level : {0, 40, 128, 200}) {
    const cv::Mat clean(200, 200, CV_8UC1, cv::Scalar(level));
    const cv::Mat noisy = mechatag::dev::add_sensor_noise(clean, 7);
    cv::Scalar mean, sd;
    cv::meanStdDev(noisy, mean, sd);
    if (level >= 40) {  // away from the clip at 0
      EXPECT_NEAR(mean[0], level, 0.2);
      EXPECT_NEAR(sd[0] * sd[0], 0.5 * level + 3 + 1.0 / 12, 0.06 * (0.5 * level + 3)) << level;
    }
    EXPECT_EQ(cv::countNonZero(mechatag::dev::add_sensor_noise(clean, 7) != noisy), 0);
  }
}

// The information limit the bench reports, against its closed form for a
// blurred dark disc on a bright face: shifting the disc by dx changes the
// grey of every point of the edge by g(r) cos t, so the information is
// pi R integral g^2 / var dr, g the edge's derivative (a Gaussian of the
// blur, height the contrast) and var the noise model at that grey.
TEST(DevSample, TheCentresInformationLimitIsThatOfABlurredEdge) {
  constexpr double kRadius = 40, kFace = 200, kInside = 100, kBlur = 1.2;
  constexpr int kSuper = 8, kSize = 140;
  cv::Mat big(kSize * kSuper, kSize * kSuper, CV_8UC1, cv::Scalar(kFace));
  const cv::Point2d centre(70.3, 69.8);
  cv::circle(
      big,
      cv::Point(cvRound((centre.x + 0.5) * kSuper - 0.5), cvRound((centre.y + 0.5) * kSuper - 0.5)),
      cvRound(kRadius * kSuper), cv::Scalar(kInside), cv::FILLED, cv::LINE_8);
  cv::Mat image;
  cv::resize(big, image, cv::Size(kSize, kSize), 0, 0, cv::INTER_AREA);
  cv::GaussianBlur(image, image, cv::Size(0, 0), kBlur);
  mechatag::dev::TruthHole truth;
  truth.center_px = truth.ellipse_center_px = centre;
  truth.ellipse_axes_px = {2 * kRadius, 2 * kRadius};
  for (double scale : {1.0, 4.0}) {
    // The closed form, integrated over the 3 px band either side of the rim.
    double per_length = 0;
    for (double r = -3; r <= 3; r += 0.001) {
      const double g = (kFace - kInside) * std::exp(-0.5 * r * r / (kBlur * kBlur)) /
                       (std::sqrt(2 * CV_PI) * kBlur);
      const double grey =
          kInside + (kFace - kInside) * 0.5 * std::erfc(-r / (std::sqrt(2.0) * kBlur));
      per_length += g * g / mechatag::dev::sensor_noise_variance(grey, scale) * 0.001;
    }
    const double sigma = 1 / std::sqrt(CV_PI * kRadius * per_length);
    const auto b = mechatag::dev::centre_information_bound(image, truth, scale);
    EXPECT_NEAR(b.sigma_x_px, sigma, 0.1 * sigma) << scale;
    EXPECT_NEAR(b.sigma_y_px, sigma, 0.1 * sigma) << scale;
    EXPECT_NEAR(b.mean_error_px, std::sqrt(CV_PI / 2) * sigma, 0.1 * sigma) << scale;
    // A rim of the same edge all round: its size tells nothing of its centre.
    EXPECT_NEAR(b.free_size_mean_error_px, b.mean_error_px, 0.02 * b.mean_error_px) << scale;
  }
  // The disc's right half faded to a tenth of the contrast: the strong left
  // arc fixes the centre's x and the size together, and only the faint right
  // arc tells them apart. Per unit angle the information goes as the
  // contrast squared (W left, W / 100 right), so I_xx = W pi / 2 (1.01),
  // I_xs = W R (-2 + 0.02), I_ss = W R^2 pi (1.01) and I_yy = I_xx, and x's
  // variance with the size unknown is I_ss / (I_xx I_ss - I_xs^2).
  cv::Mat faded = image.clone();
  for (int y = 0; y < faded.rows; ++y)
    for (int x = static_cast<int>(centre.x); x < faded.cols; ++x) {
      uchar& v = faded.at<uchar>(y, x);
      v = cv::saturate_cast<uchar>(kFace - 0.1 * (kFace - v));
    }
  const double ixx = CV_PI / 2 * 1.01, ixs = -1.98, iss = CV_PI * 1.01;  // W = R = 1
  const double var_x_free = iss / (ixx * iss - ixs * ixs), var_known = 1 / ixx;
  const double expected_ratio = std::sqrt((var_x_free + var_known) / (2 * var_known));
  const auto half = mechatag::dev::centre_information_bound(faded, truth);
  EXPECT_NEAR(half.free_size_mean_error_px / half.mean_error_px, expected_ratio,
              0.1 * expected_ratio);
  // A band that leaves the image has no limit to report.
  truth.ellipse_center_px = {10, 70};
  EXPECT_EQ(mechatag::dev::centre_information_bound(image, truth).mean_error_px, 0);
}

// The rim-offset measure the bench reports: a rim drawn larger by 0.4 px and
// shifted by (0.3, -0.2) px against a tilted true ellipse reads back as that
// size error and that shift; the picture's own edge of a smooth disc drawn
// the same way too (to the measure's 0.05 px step and the blur's rounding).
TEST(DevSample, RimOffsetsReadBackASizeErrorAndAShift) {
  mechatag::dev::TruthHole truth;
  truth.center_px = truth.ellipse_center_px = {100.3, 90.6};
  truth.ellipse_axes_px = {80, 72};
  truth.ellipse_angle_deg = 30;
  const cv::Point2d shift(0.3, -0.2);
  const double grow = 0.4, phi = truth.ellipse_angle_deg * CV_PI / 180;
  auto on_rim = [&](double t, double out) {  // the true ellipse's point at angle t, moved out
    const double c = std::cos(t - phi) / 40, s = std::sin(t - phi) / 36;
    const double r = 1 / std::sqrt(c * c + s * s) + out;
    return truth.ellipse_center_px + r * cv::Point2d(std::cos(t), std::sin(t));
  };
  std::vector<cv::Point2d> rim;
  for (int i = 0; i < 400; ++i) {
    const double t = 2 * CV_PI * i / 400;
    rim.push_back(on_rim(t, grow + shift.x * std::cos(t) + shift.y * std::sin(t)));
  }
  const auto o = mechatag::dev::rim_offset(rim, truth);
  EXPECT_EQ(o.points, 400);
  EXPECT_NEAR(o.mean_px, grow, 1e-3);
  EXPECT_NEAR(o.shift_px.x, shift.x, 1e-3);
  EXPECT_NEAR(o.shift_px.y, shift.y, 1e-3);
  // A dark disc on a bright face, supersampled 8x, its edge where the rim is.
  constexpr int kSuper = 8;
  cv::Mat big(200 * kSuper, 200 * kSuper, CV_8UC1, cv::Scalar(200));
  std::vector<cv::Point> poly;
  for (int i = 0; i < 2000; ++i) {
    const double t = 2 * CV_PI * i / 2000;
    const cv::Point2d p = on_rim(t, grow + shift.x * std::cos(t) + shift.y * std::sin(t));
    poly.push_back(
        cv::Point(cvRound((p.x + 0.5) * kSuper - 0.5), cvRound((p.y + 0.5) * kSuper - 0.5)));
  }
  cv::fillPoly(big, std::vector<std::vector<cv::Point>>{poly}, cv::Scalar(40), cv::LINE_8);
  cv::Mat image;
  cv::resize(big, image, cv::Size(200, 200), 0, 0, cv::INTER_AREA);
  cv::GaussianBlur(image, image, cv::Size(0, 0), 1.0);
  const auto e = mechatag::dev::image_edge_offset(image, truth);
  EXPECT_GT(e.points, 300);
  EXPECT_NEAR(e.mean_px, grow, 0.1);
  EXPECT_NEAR(e.shift_px.x, shift.x, 0.05);
  EXPECT_NEAR(e.shift_px.y, shift.y, 0.05);
}

}  // namespace
