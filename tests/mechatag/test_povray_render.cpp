// POV-Ray in the test data path: two plates rendered now, by Debian's povray
// through services/sim/povray/render_plates.py (a pose and grain no committed
// image has), then detected clean and with the development sample's noise
// model and scored against that render's truth. A wrong answer (found, a
// hole more than 2 px off) fails; a refusal passes, except on the through
// hole in PMMA under the ring light when clean, which the detector finds on
// every such image of the three sets we have (dev sample, seeds 11 and 12):
// a broken scene, lens or truth shows there as a refusal or pixels of error.
// The blind holes under the ring light must also look as the development
// sample's do (services/sim/povray/appearance.py): a steel one a dark disc,
// a PMMA one a grey disc just under the saturated face.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <string>

#include "dev_sample.hpp"
#include "raf/mechatag/config.hpp"
#include "raf/test/temp_dir.hpp"
#include "score_cases.hpp"

namespace {

using namespace raf;

// A seed neither committed set uses (povray-seed11; 12 was the other);
// RAF_POVRAY_SEED renders others.
int render_seed() {
  const char* env = std::getenv("RAF_POVRAY_SEED");
  return env && *env ? std::atoi(env) : 21;
}

// The mean grey of `img` on ellipses scaled `from` to `to` times the true
// rim's (its centre and axes), 8 rings of 180 points.
double ring_grey(const cv::Mat& img, const mechatag::dev::TruthHole& h, double from, double to) {
  const double a = h.ellipse_axes_px.x / 2, b = h.ellipse_axes_px.y / 2;
  const double phi = h.ellipse_angle_deg * CV_PI / 180;
  double sum = 0;
  int n = 0;
  for (int k = 0; k < 8; ++k) {
    const double f = from + (to - from) * k / 7;
    for (int i = 0; i < 180; ++i) {
      const double t = 2 * CV_PI * i / 180;
      const double x = h.ellipse_center_px.x +
                       f * (a * std::cos(t) * std::cos(phi) - b * std::sin(t) * std::sin(phi));
      const double y = h.ellipse_center_px.y +
                       f * (a * std::cos(t) * std::sin(phi) + b * std::sin(t) * std::cos(phi));
      const int u = static_cast<int>(std::lround(x)), v = static_cast<int>(std::lround(y));
      if (u < 0 || v < 0 || u >= img.cols || v >= img.rows) continue;
      sum += img.at<uchar>(v, u);
      ++n;
    }
  }
  return n ? sum / n : 0;
}

// The inside of a blind hole (0.3 to 0.8 of its rim) against the face round
// it (1.15 to 1.4): the development sample's ring-lit steel ones are 0.39 of
// the face (79 against 204 grey, median of 8 holes), its PMMA ones 245
// against a saturated 255 at 150-180 mm (the cone, tilted 31 degrees, takes
// less of the coaxial light; farther off the face no longer saturates). The
// scene before the cone's fix rendered both as bright as the face (a flat
// cap in the cone's plane).
void expect_blind_look(const cv::Mat& img, const mechatag::dev::TruthImage& t) {
  for (const auto& h : t.holes) {
    const double inside = ring_grey(img, h, 0.3, 0.8), face = ring_grey(img, h, 1.15, 1.4);
    const std::string what = t.image + " " + h.role + " hole: inside " + std::to_string(inside) +
                             " grey, face " + std::to_string(face);
    if (t.case_name == "SBI") {
      EXPECT_LT(inside, 0.6 * face) << what << " (a steel blind hole is a dark disc)";
    } else if (t.case_name == "PBI") {
      EXPECT_LT(inside, 0.97 * face)
          << what << " (a PMMA blind hole's cone is greyer than the face)";
      EXPECT_GT(inside, 0.6 * face) << what << " (and no dark disc)";
    }
  }
}

TEST(PovrayRender, FreshRendersAreAnsweredRightOrRefused) {
  // The renders go when the test ends, also when an assertion ends it early.
  const raf::test::TempDir dir("povray-render");
  const auto out = dir / "set";
  const int seed = render_seed();
  // Debian's interpreter: its python3-numpy and python3-pil (scripts/setup).
  const std::string cmd = "/usr/bin/python3 " + std::string(RAF_SOURCE_DIR) +
                          "/services/sim/povray/render_plates.py --cases PTI,PBNI,SBI,PBI --poses 1"
                          " --seed " +
                          std::to_string(seed) + " --out '" + out.string() + "'";
  ASSERT_EQ(std::system(cmd.c_str()), 0)
      << cmd << " failed (povray, python3-numpy and python3-pil come from scripts/setup)";
  auto sample = mechatag::dev::load(out);
  ASSERT_TRUE(sample) << sample.error().message;
  ASSERT_EQ(sample->images.size(), 4u);
  const auto committed = mechatag::test::committed_config();
  ASSERT_TRUE(committed);
  const mechatag::MechaTagConfig& config = *committed;
  for (std::size_t i = 0; i < sample->images.size(); ++i) {
    const auto& t = sample->images[i];
    const cv::Mat clean = cv::imread((sample->dir / t.image).string(), cv::IMREAD_GRAYSCALE);
    ASSERT_FALSE(clean.empty()) << t.image;
    ASSERT_EQ(clean.cols, 1920);
    ASSERT_EQ(clean.rows, 1200);
    expect_blind_look(clean, t);
    for (int noisy = 0; noisy < 2; ++noisy) {
      const cv::Mat img =
          noisy ? mechatag::dev::add_sensor_noise(clean, mechatag::dev::noise_seed(i)) : clean;
      const auto r = mechatag::Detector(config).detect(img, sample->calibration);
      const auto s = mechatag::dev::score(r, t);
      const std::string what =
          t.image + (noisy ? " (noise)" : " (clean)") + ", seed " + std::to_string(seed);
      EXPECT_FALSE(s.wrong) << what << ": found with a hole " << s.max_error_px << " px off";
      if (!r.found) {
        EXPECT_FALSE(r.failure.empty()) << what << ": not found without a reason";
      }
      if (t.case_name == "PTI" && !noisy) {
        EXPECT_TRUE(r.found) << what << ": " << r.failure;
        EXPECT_EQ(s.recognised, 2) << what;
      }
      std::printf("%s: %s, max error %.3f px%s%s\n", what.c_str(), r.found ? "found" : "refused",
                  s.max_error_px, r.found ? "" : ": ", r.failure.c_str());
    }
  }
}

}  // namespace
