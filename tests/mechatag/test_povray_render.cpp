// POV-Ray in the test data path: two plates rendered now, by Debian's povray
// through services/sim/povray/render_plates.py (a pose and grain no committed
// image has), then detected clean and with the development sample's noise
// model and scored against that render's truth. A wrong answer (found, a
// hole more than 2 px off) fails; a refusal passes, except on the through
// hole in PMMA under the ring light when clean, which the detector finds on
// every such image of the three sets we have (dev sample, seeds 11 and 12):
// a broken scene, lens or truth shows there as a refusal or pixels of error.
#include <gtest/gtest.h>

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

TEST(PovrayRender, FreshRendersAreAnsweredRightOrRefused) {
  // The renders go when the test ends, also when an assertion ends it early.
  const raf::test::TempDir dir("povray-render");
  const auto out = dir / "set";
  const int seed = render_seed();
  // Debian's interpreter: its python3-numpy and python3-pil (scripts/setup).
  const std::string cmd = "/usr/bin/python3 " + std::string(RAF_SOURCE_DIR) +
                          "/services/sim/povray/render_plates.py --cases PTI,PBNI --poses 1"
                          " --seed " +
                          std::to_string(seed) + " --out '" + out.string() + "'";
  ASSERT_EQ(std::system(cmd.c_str()), 0)
      << cmd << " failed (povray, python3-numpy and python3-pil come from scripts/setup)";
  auto sample = mechatag::dev::load(out);
  ASSERT_TRUE(sample) << sample.error().message;
  ASSERT_EQ(sample->images.size(), 2u);
  const auto committed = mechatag::test::committed_config();
  ASSERT_TRUE(committed);
  const mechatag::MechaTagConfig& config = *committed;
  for (std::size_t i = 0; i < sample->images.size(); ++i) {
    const auto& t = sample->images[i];
    const cv::Mat clean = cv::imread((sample->dir / t.image).string(), cv::IMREAD_GRAYSCALE);
    ASSERT_FALSE(clean.empty()) << t.image;
    ASSERT_EQ(clean.cols, 1920);
    ASSERT_EQ(clean.rows, 1200);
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
