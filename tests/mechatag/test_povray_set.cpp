// The detector on our own POV-Ray renders (tests/mechatag/data/povray-seed11:
// 8 cases x 4 poses, made by services/sim/povray, a second renderer beside
// the plate simulator), clean and with the development sample's noise model,
// scored against the render's truth. No wrong answer anywhere; per case the
// recognition and the mean centre error are held to committed figures a
// margin off the current ones.
#include <gtest/gtest.h>

#include <map>
#include <memory>
#include <opencv2/imgcodecs.hpp>

#include "dev_sample.hpp"
#include "raf/mechatag/config.hpp"
#include "score_cases.hpp"

namespace {

using namespace raf;

struct Limits {
  double min_rr;       // recognised holes / holes
  double max_mean_px;  // mean centre error over the recognised holes
};

struct CaseLimits {
  Limits clean, noise;
};

// The run these come from (bench_mechatag --dev on this folder; each centre
// from the pose's rim shape moved to its points), recognition clean / noise
// and mean error clean / noise: PTNI 100 / 100 %, 0.139 / 0.172 px; PTI 100 /
// 100 %, 0.094 / 0.114; PBNI 75 / 100 %, 0.156 / 0.187; PBI 100 / 100 %,
// 0.149 / 0.266; STNI 100 / 100 %, 0.083 / 0.109; STI 100 / 100 %, 0.054 /
// 0.085; SBNI 100 / 75 %, 0.148 / 0.281; SBI 100 / 75 %, 0.101 / 0.124. The
// floors are one hole (of 8) below; the ceilings about a quarter above
// (1.25 x + 0.02 px, rounded up to 0.05). Every miss was a refusal.
const std::map<std::string, CaseLimits> kLimits = {
    {"PTNI", {{0.875, 0.20}, {0.875, 0.25}}}, {"PTI", {{0.875, 0.15}, {0.875, 0.20}}},
    {"PBNI", {{0.625, 0.25}, {0.875, 0.30}}}, {"PBI", {{0.875, 0.25}, {0.875, 0.40}}},
    {"STNI", {{0.875, 0.15}, {0.875, 0.20}}}, {"STI", {{0.875, 0.10}, {0.875, 0.15}}},
    {"SBNI", {{0.875, 0.25}, {0.625, 0.40}}}, {"SBI", {{0.875, 0.15}, {0.625, 0.20}}},
};

std::filesystem::path set_dir() {
  return std::filesystem::path(RAF_SOURCE_DIR) / "tests" / "mechatag" / "data" / "povray-seed11";
}

TEST(PovraySet, NoWrongAnswerAndTheCommittedRecognition) {
  auto sample = mechatag::dev::load(set_dir());
  ASSERT_TRUE(sample) << sample.error().message;
  ASSERT_EQ(sample->images.size(), 32u);
  auto cases = mechatag::test::score_cases(*sample);
  for (const auto& [name, limits] : kLimits) {
    ASSERT_TRUE(cases.count(name)) << name;
    for (int noisy = 0; noisy < 2; ++noisy) {
      const auto& c = cases[name][noisy];
      const Limits& l = noisy ? limits.noise : limits.clean;
      const char* what = noisy ? " (noise)" : " (clean)";
      EXPECT_GE(c.rr(), l.min_rr) << name << what;
      if (!c.errors_px.empty()) {
        EXPECT_LE(c.mean_error_px(), l.max_mean_px) << name << what;
      }
    }
    std::printf("%-5s RR clean %.1f%% noise %.1f%%, mean err clean %.3f noise %.3f px\n",
                name.c_str(), 100 * cases[name][0].rr(), 100 * cases[name][1].rr(),
                cases[name][0].mean_error_px(), cases[name][1].mean_error_px());
  }
}

}  // namespace
