// The detector on our own POV-Ray renders (services/sim/povray, a second
// renderer beside the plate simulator), 8 cases x 4 poses per committed set
// in tests/mechatag/data: povray-seed11 (direct light only),
// povray-radiosity-seed13 (with diffuse interreflection, fainter rims),
// povray-far-seed21 (the far plates) and povray-fresnel-seed41 (PMMA blind
// holes whose surface reflects as a dielectric's, 8 poses each), each
// clean and with the development sample's noise model, scored against the
// render's truth. No wrong answer anywhere; per case the recognition and the
// mean centre error are held to committed figures a margin off the current
// ones.
#include <gtest/gtest.h>

#include <map>
#include <memory>
#include <opencv2/imgcodecs.hpp>

#include "dev_sample.hpp"
#include "raf/mechatag/config.hpp"
#include "raf/mechatag/detector.hpp"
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

// The floors are one hole (of 8) below the measured recognition; the ceilings
// about a quarter above the measured mean error (1.25 x + 0.02 px, rounded up
// to 0.05). Every miss was a refusal.

// povray-seed11, measured (bench_mechatag --dev on the folder; each centre
// from the pose's rim shape moved to its points, the pose with the rims'
// common offset), recognition clean / noise and mean error clean / noise:
// PTNI 100 / 100 %, 0.123 / 0.165 px; PTI 100 / 100 %, 0.039 / 0.052; PBNI
// 75 / 100 %, 0.157 / 0.197; PBI 100 / 100 %, 0.160 / 0.270; STNI 100 / 100
// %, 0.060 / 0.089; STI 100 / 100 %, 0.033 / 0.054; SBNI 100 / 75 %, 0.152 /
// 0.299; SBI 100 / 75 %, 0.102 / 0.136.
const std::map<std::string, CaseLimits> kSeed11 = {
    {"PTNI", {{0.875, 0.20}, {0.875, 0.25}}}, {"PTI", {{0.875, 0.10}, {0.875, 0.10}}},
    {"PBNI", {{0.625, 0.25}, {0.875, 0.30}}}, {"PBI", {{0.875, 0.25}, {0.875, 0.40}}},
    {"STNI", {{0.875, 0.10}, {0.875, 0.15}}}, {"STI", {{0.875, 0.10}, {0.875, 0.10}}},
    {"SBNI", {{0.875, 0.25}, {0.625, 0.40}}}, {"SBI", {{0.875, 0.15}, {0.625, 0.20}}},
};

// povray-radiosity-seed13, measured the same way: PTNI 100 / 100 %, 0.161 /
// 0.107 px; PTI 100 / 100 %, 0.167 / 0.079; PBNI 75 / 100 %, 0.139 / 0.554;
// PBI 75 / 75 %, 0.328 / 0.692; STNI 100 / 100 %, 0.136 / 0.156; STI 100 /
// 100 %, 0.151 / 0.072; SBNI 100 / 100 %, 0.246 / 0.376; SBI 75 / 75 %, 0.115
// / 0.133.
const std::map<std::string, CaseLimits> kRadiositySeed13 = {
    {"PTNI", {{0.875, 0.25}, {0.875, 0.20}}}, {"PTI", {{0.875, 0.25}, {0.875, 0.15}}},
    {"PBNI", {{0.625, 0.20}, {0.875, 0.75}}}, {"PBI", {{0.625, 0.45}, {0.625, 0.90}}},
    {"STNI", {{0.875, 0.20}, {0.875, 0.25}}}, {"STI", {{0.875, 0.25}, {0.875, 0.15}}},
    {"SBNI", {{0.875, 0.35}, {0.875, 0.50}}}, {"SBI", {{0.625, 0.20}, {0.625, 0.20}}},
};

// povray-far-seed21 (distances only: 208.6, 156.7, 181.8 and 200.7 mm; at
// 200 mm the lens's defocus blurs an edge by about 2 px), rendered by the
// scene with the cone's fix, measured the same way: PTNI 100 / 100 %, 0.128 /
// 0.123 px; PTI 100 / 100 %, 0.025 / 0.089; PBNI 100 / 100 %, 0.160 / 0.459;
// PBI 100 / 100 %, 0.397 / 0.393; STNI 100 / 100 %, 0.052 / 0.253; STI 100 /
// 100 %, 0.048 / 0.189; SBNI 100 / 100 %, 0.050 / 0.200; SBI 100 / 100 %,
// 0.042 / 0.166; PBI and STNI with noise each have one image found through
// a faint partner (75 % and 0.345 / 0.178 px without). (The former scene's renders of these poses,
// whose blind holes showed a flat cap lit like the face, gave wrong answers on the ring-lit blind
// holes from 181.8 mm on; these give none, over ten draws of the noise nor at twice its variance:
// bench/mechatag/REPORT.md, far plates.)
const std::map<std::string, CaseLimits> kFarSeed21 = {
    {"PTNI", {{0.875, 0.16}, {0.875, 0.16}}}, {"PTI", {{0.875, 0.05}, {0.875, 0.11}}},
    {"PBNI", {{0.875, 0.20}, {0.875, 0.57}}}, {"PBI", {{0.875, 0.50}, {0.875, 0.50}}},
    {"STNI", {{0.875, 0.07}, {0.875, 0.32}}}, {"STI", {{0.875, 0.06}, {0.875, 0.24}}},
    {"SBNI", {{0.875, 0.07}, {0.875, 0.25}}}, {"SBI", {{0.875, 0.06}, {0.875, 0.21}}},
};

// povray-fresnel-seed41: ring-lit and room-lit PMMA blind holes only (8
// poses each, 154.7-223.2 mm), rendered by the scene whose PMMA reflects by
// Fresnel's law (services/sim/povray/README.md, "How it compares"): at the
// development sample's own poses that scene answers PBI 0.263 px and PBNI
// 0.365 px over ten draws, the sample 0.369 and 0.303 (the scene before, 0.082
// and 0.117). Measured here (16 holes a case): PBI 100 / 87.5 %, 0.240 / 0.267
// px; PBNI 100 / 100 %, 0.220 / 0.485 px; PBI/004 with noise refused (rims
// against the pose's circles 0.76 px), and its committed draw's PBI/000 found
// through a faint partner. Floors one hole (of 16) below.
const std::map<std::string, CaseLimits> kFresnelSeed41 = {
    {"PBNI", {{0.9375, 0.30}, {0.9375, 0.65}}},
    {"PBI", {{0.9375, 0.35}, {0.8125, 0.40}}},
};

void expect_committed_figures(const std::string& folder,
                              const std::map<std::string, CaseLimits>& limits,
                              mechatag::test::PoseCeiling pose = {}, std::size_t images = 32) {
  auto sample = mechatag::dev::load(mechatag::test::committed_set(folder));
  ASSERT_TRUE(sample) << sample.error().message;
  ASSERT_EQ(sample->images.size(), images);
  auto cases = mechatag::test::score_cases(*sample, pose);
  for (const auto& [name, l] : limits) {
    ASSERT_TRUE(cases.count(name)) << name;
    for (int noisy = 0; noisy < 2; ++noisy) {
      const auto& c = cases[name][noisy];
      const Limits& lim = noisy ? l.noise : l.clean;
      const char* what = noisy ? " (noise)" : " (clean)";
      EXPECT_GE(c.rr(), lim.min_rr) << folder << " " << name << what;
      if (!c.errors_px.empty()) {
        EXPECT_LE(c.mean_error_px(), lim.max_mean_px) << folder << " " << name << what;
      }
    }
    std::printf("%s %-5s RR clean %.1f%% noise %.1f%%, mean err clean %.3f noise %.3f px\n",
                folder.c_str(), name.c_str(), 100 * cases[name][0].rr(), 100 * cases[name][1].rr(),
                cases[name][0].mean_error_px(), cases[name][1].mean_error_px());
  }
}

TEST(PovraySet, NoWrongAnswerAndTheCommittedRecognition) {
  expect_committed_figures("povray-seed11", kSeed11);
}

// The poses' ceilings here are this set's own: on the face-on plate at 214.9
// mm (pose 000; the lens's defocus there is a blur of sigma 2.3 px, against
// 0.45-1.45 px at the other sets' 150-180 mm), every hole within 2 px, but
// three found poses further off than the 2.5 mm / 10 deg the dev sample and
// seed 11 hold: SBNI/000 clean 4.38 mm (depth) / 8.5 deg, with noise 1.89 mm
// / 11.9 deg; PBNI/000 with noise 1.03 mm / 11.4 deg (confidence 0.20-0.25).
// A circle's image fixes a face-on plate's tilt only to second order, and
// the rims' size (the depth) suffers the blur most. Ceilings a quarter above
// those: 5.5 mm, 15 deg.
TEST(PovraySet, WithRadiosityNoWrongAnswerAndTheCommittedRecognition) {
  expect_committed_figures("povray-radiosity-seed13", kRadiositySeed13, {5.5, 15.0});
}

// The far end of the paper's distance sweep, every case (see kFarSeed21):
// no wrong answer and the committed recognition. The poses' ceilings are this
// set's own, as the radiosity set's: every hole within 2 px, but the PMMA
// blind plates' poses, face-on at 181.8-208.6 mm (a blur of sigma 1.6-2.1
// px), up to 3.55 mm off in depth (PBNI/003 with noise) and 11.9 deg in
// their normal (the same), where the other sets hold 2.5 mm and 10 deg. A
// quarter above those: 4.5 mm, 15 deg.
TEST(PovraySet, FarPlatesNoWrongAnswerAndTheCommittedRecognition) {
  expect_committed_figures("povray-far-seed21", kFarSeed21, {4.5, 15.0});
}

// PMMA blind holes as hard as the development sample's (see kFresnelSeed41):
// no wrong answer and the committed recognition. The poses' ceilings are this
// set's own, as the far set's: the face-on plates at 221.6 and 223.2 mm (a
// blur of sigma 2.4 px) found with noise 2.72 mm off in depth (PBI/000) and
// 11.2 deg in their normal (PBI/000, PBNI/004), every hole within 2 px. A
// quarter above those: 3.5 mm, 15 deg.
TEST(PovraySet, FresnelPmmaBlindNoWrongAnswerAndTheCommittedRecognition) {
  expect_committed_figures("povray-fresnel-seed41", kFresnelSeed41, {3.5, 15.0}, 16);
}

// Two renders with the radiosity settings first tried (count 150,
// error_bound 0.6: not converged, the hole's wall up to 29 grey off a
// converged render), kept because the detector answered wrongly on both,
// clean, before max_outer_edge_ratio (2.12 and 2.94 px off; their ratios
// 3.6 and 2.96). On an arc of the
// large rim the rim's edge is faint, and its rays took an edge 5-7 px inside
// the hole for it; the pose bent with it, and every check on the plate
// (roundness, sizes, spacing) passed. The sectors' mean grey profile shows the
// true rim outside the fitted one, the pair is refused, and the search goes on
// to the right one (measured 0.07 and 0.14 px off).
TEST(PovraySet, AnEdgeInsideTheHoleOnAFaintArcIsNotTakenForTheRim) {
  auto sample = mechatag::dev::load(mechatag::test::committed_set("povray-radiosity-rough-seed13"));
  ASSERT_TRUE(sample) << sample.error().message;
  ASSERT_EQ(sample->images.size(), 2u);
  const auto committed = mechatag::test::committed_config();
  ASSERT_TRUE(committed);
  const mechatag::MechaTagConfig& config = *committed;
  auto without_check = config;
  without_check.detector.max_outer_edge_ratio = 1e9;
  for (const auto& t : sample->images) {
    const cv::Mat img = cv::imread((sample->dir / t.image).string(), cv::IMREAD_GRAYSCALE);
    ASSERT_FALSE(img.empty()) << t.image;
    const auto s =
        mechatag::dev::score(mechatag::Detector(config).detect(img, sample->calibration), t);
    EXPECT_FALSE(s.wrong) << t.image << ": found with a hole " << s.max_error_px << " px off";
    EXPECT_EQ(s.recognised, 2) << t.image << ": " << s.failure;
    for (double e : s.errors_px) EXPECT_LT(e, 0.5) << t.image;
    // The images still hold what the check is for: without it, the wrong answer.
    const auto unchecked =
        mechatag::dev::score(mechatag::Detector(without_check).detect(img, sample->calibration), t);
    EXPECT_TRUE(unchecked.wrong) << t.image
                                 << ": no longer answered wrongly without the check; "
                                    "this test needs another image";
  }
}

}  // namespace
