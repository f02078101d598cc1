// Scores a ray-traced set (the development sample's layout) as the bench
// does, clean and with the sample's noise model, one detector per case and
// noise setting (one camera per plate: the loop's threshold hint carries
// between poses). Every wrong answer and every refusal without a reason
// fails the calling test.
#pragma once

#include <gtest/gtest.h>

#include <array>
#include <filesystem>
#include <map>
#include <memory>
#include <opencv2/imgcodecs.hpp>
#include <optional>
#include <string>

#include "dev_sample.hpp"
#include "raf/json_file.hpp"
#include "raf/mechatag/config.hpp"

namespace raf::mechatag::test {

// A found reply's pose against the truth's, on every image: the origin
// (mostly its depth) and the plate's normal, which face-on is fixed only to
// second order by a circle's image (measured worst: 1.8 mm, 7.5 deg, on the
// development sample and our POV-Ray renders). A gross error (a frame flipped,
// a wrong pair) fails.
struct PoseCeiling {
  double mm = 2.5;
  double deg = 10.0;
};

// Per case: [clean, with noise].
using CaseScores = std::map<std::string, std::array<dev::CaseScore, 2>>;

// The detector's configuration as committed (config/mechatag.json).
inline std::optional<MechaTagConfig> committed_config() {
  auto doc = load_json_file(std::string(RAF_SOURCE_DIR) + "/config/mechatag.json");
  EXPECT_TRUE(doc);
  if (!doc) return std::nullopt;
  auto config = parse_mechatag_config(*doc, "mechatag.json");
  EXPECT_TRUE(config);
  if (!config) return std::nullopt;
  return *config;
}

// A committed set of renders in tests/mechatag/data.
inline std::filesystem::path committed_set(const std::string& folder) {
  return std::filesystem::path(RAF_SOURCE_DIR) / "tests" / "mechatag" / "data" / folder;
}

inline CaseScores score_cases(const dev::DevSample& sample, PoseCeiling pose = {}) {
  CaseScores cases;
  const auto committed = committed_config();
  if (!committed) return cases;
  const MechaTagConfig& config = *committed;
  std::map<std::string, std::unique_ptr<Detector>> detectors;
  for (std::size_t i = 0; i < sample.images.size(); ++i) {
    const auto& t = sample.images[i];
    const cv::Mat clean = cv::imread((sample.dir / t.image).string(), cv::IMREAD_GRAYSCALE);
    EXPECT_FALSE(clean.empty()) << t.image;
    if (clean.empty()) continue;
    for (int noisy = 0; noisy < 2; ++noisy) {
      const cv::Mat img = noisy ? dev::add_sensor_noise(clean, dev::noise_seed(i)) : clean;
      auto& d = detectors[t.case_name + (noisy ? "+noise" : "")];
      if (!d) d = std::make_unique<Detector>(config);
      const auto r = d->detect(img, sample.calibration);
      const auto s = dev::score(r, t);
      EXPECT_FALSE(s.wrong) << t.image << (noisy ? " (noise)" : "") << ": found with a hole "
                            << s.max_error_px << " px off";
      if (!r.found) {
        EXPECT_FALSE(r.failure.empty()) << t.image << ": not found without a reason";
      } else if (t.rvec) {
        EXPECT_TRUE(s.pose_mm) << t.image << ": found without a pose";
        EXPECT_LE(s.pose_mm.value_or(0), pose.mm) << t.image << (noisy ? " (noise)" : "");
        EXPECT_LE(s.pose_normal_deg.value_or(0), pose.deg) << t.image << (noisy ? " (noise)" : "");
      }
      cases[t.case_name][noisy].add(s, t.image);
    }
  }
  return cases;
}

}  // namespace raf::mechatag::test
