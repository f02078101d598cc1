// The realism check: the simulator's hard plates (RenderOptions::hard) show
// what the independent development sample shows, measured per case by the
// rims' statistics (the face's and the inside's grey, their contrast, the
// rim's gradient and how much it varies round the hole), with committed
// tolerances; the default plates are kinder, and the test says where.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <opencv2/imgcodecs.hpp>

#include "dev_sample.hpp"
#include "raf/json_file.hpp"
#include "raf/sim/plate.hpp"

namespace {

using namespace raf;
using mechatag::dev::RimStats;

RimStats mean_of(const std::vector<RimStats>& v) {
  RimStats m;
  for (const auto& s : v) {
    m.face += s.face, m.inside += s.inside, m.contrast += s.contrast;
    m.gradient += s.gradient, m.gradient_spread += s.gradient_spread;
    m.limit_px += s.limit_px;
  }
  const double n = std::max<std::size_t>(1, v.size());
  m.face /= n, m.inside /= n, m.contrast /= n, m.gradient /= n, m.limit_px /= n;
  // The spread is a ratio to the median gradient, which is ~0 round a hole
  // whose face and inside both clip: its median over the holes, not its mean.
  std::vector<double> spreads;
  for (const auto& s : v) spreads.push_back(s.gradient_spread);
  if (!spreads.empty()) {
    std::nth_element(spreads.begin(), spreads.begin() + spreads.size() / 2, spreads.end());
    m.gradient_spread = spreads[spreads.size() / 2];
  }
  return m;
}

// Per case: the development sample's clean images, and the simulator's
// plates at the sample's poses' kind (the paper's sweep at 150 mm, a tilt
// about x and y), default and hard.
struct Measured {
  std::map<std::string, RimStats> dev, sim, hard;
};

Measured measure() {
  Measured out;
  auto sample = mechatag::dev::load(mechatag::dev::default_dir());
  EXPECT_TRUE(sample) << (sample ? "" : sample.error().message);
  if (!sample) return out;
  std::map<std::string, std::vector<RimStats>> dev, sim, hard_sim;
  for (const auto& t : sample->images) {
    const cv::Mat img = cv::imread((sample->dir / t.image).string(), cv::IMREAD_GRAYSCALE);
    for (const auto& h : t.holes) dev[t.case_name].push_back(mechatag::dev::rim_stats(img, h));
  }
  const auto doc = *load_json_file(std::string(RAF_SOURCE_DIR) + "/config/mechatag.json");
  const auto geometry = *sim::PlateGeometry::from_config(doc);
  const sim::PlateCamera camera;
  for (const auto& c : sim::PlateCase::all())
    for (const auto& pose : {sim::PlatePose::from_angles({2, -1.5, 165}, 0, 0, 0),
                             sim::PlatePose::from_angles({2, -1.5, 150}, -7, 0, 0),
                             sim::PlatePose::from_angles({2, -1.5, 180}, 0, 8, 0)})
      for (bool hard : {false, true}) {
        sim::RenderOptions o{4, 0, 0, 1};
        o.hard = hard;
        const auto img = sim::render_plate(geometry, c, camera, pose, o);
        for (const auto& h : img.truth.holes)
          (hard ? hard_sim : sim)[c.name()].push_back(mechatag::dev::rim_stats(
              img.image, mechatag::dev::TruthHole::from_rim(h.role, h.center_px, h.rim.center,
                                                            h.rim.a, h.rim.b, h.rim.angle_deg)));
      }
  for (auto& [name, v] : dev) out.dev[name] = mean_of(v);
  for (auto& [name, v] : sim) out.sim[name] = mean_of(v);
  for (auto& [name, v] : hard_sim) out.hard[name] = mean_of(v);
  return out;
}

const Measured& measured() {
  static const Measured m = measure();
  return m;
}

TEST(Realism, PrintsTheTable) {
  const auto& m = measured();
  ASSERT_EQ(m.dev.size(), 8u);
  std::printf(
      "case  contrast sim/hard/dev   rim gradient sim/hard/dev   spread sim/hard/dev   "
      "information limit px sim/hard/dev\n");
  for (const auto& [name, d] : m.dev) {
    const auto& s = m.sim.at(name);
    const auto& h = m.hard.at(name);
    std::printf(
        "%-5s %.2f / %.2f / %.2f   %6.1f / %6.1f / %6.1f   %.2f / %.2f / %.2f   %.3f / %.3f / "
        "%.3f\n",
        name.c_str(), s.contrast, h.contrast, d.contrast, s.gradient, h.gradient, d.gradient,
        s.gradient_spread, h.gradient_spread, d.gradient_spread, s.limit_px, h.limit_px,
        d.limit_px);
  }
}
// Every case of the hard plates within committed bounds of the sample:
// contrast within 0.25, rim gradient within a factor 2.5.
TEST(Realism, HardPlatesMatchTheSamplePerCase) {
  const auto& m = measured();
  ASSERT_EQ(m.dev.size(), 8u);
  for (const auto& [name, d] : m.dev) {
    const auto& h = m.hard.at(name);
    EXPECT_NEAR(h.contrast, d.contrast, 0.25) << name;
    EXPECT_LT(std::abs(std::log(h.gradient / d.gradient)), std::log(2.5))
        << name << ": rim gradient " << h.gradient << " against " << d.gradient;
  }
}

// What the pictures allow at all: each case's centre information limit
// under the sample's noise model (the Cramer-Rao floor, the bench's table).
// The hard plates are at most 3 times easier than the sample in every case
// (steel 1.3-1.9 times easier here), and within 3 times harder but for PBI:
// their clipped face leaves PBI's hole 7 times less information than the
// sample's (0.92 against 0.12 px), a harder test than the sample, not a
// kinder one. The default plates' PBI is more than 5 times easier (a dark
// disc where the sample has a faint grey one).
TEST(Realism, TheHardPlatesAllowNoMoreThanTheSampleAllows) {
  const auto& m = measured();
  ASSERT_EQ(m.dev.size(), 8u);
  for (const auto& [name, d] : m.dev) {
    const auto& h = m.hard.at(name);
    ASSERT_GT(d.limit_px, 0) << name;
    EXPECT_GT(h.limit_px, d.limit_px / 3)
        << name << ": information limit " << h.limit_px << " px against " << d.limit_px;
    if (name != "PBI") {
      EXPECT_LT(h.limit_px, 3 * d.limit_px)
          << name << ": information limit " << h.limit_px << " px against " << d.limit_px;
    }
  }
  EXPECT_LT(m.sim.at("PBI").limit_px, m.dev.at("PBI").limit_px / 5);
}

// The effects by name: a saturated PMMA face where the blind hole is a faint
// grey disc (PBI: the default plates show a dark disc), and a blind hole's
// crescent under the side light (PBNI: the rim's gradient comes and goes round
// the hole; the default plates' is even).
TEST(Realism, TheEffectsTheDefaultPlatesLack) {
  const auto& m = measured();
  ASSERT_EQ(m.dev.size(), 8u);
  EXPECT_LT(m.dev.at("PBI").contrast, 0.15);
  EXPECT_LT(m.hard.at("PBI").contrast, 0.15);
  EXPECT_GT(m.sim.at("PBI").contrast, 0.3);
  EXPECT_GE(m.hard.at("PBI").face, 254.5);  // clipped
  EXPECT_GT(m.dev.at("PBNI").gradient_spread, 0.8);
  EXPECT_GT(m.hard.at("PBNI").gradient_spread, 0.8);
  EXPECT_LT(m.sim.at("PBNI").gradient_spread, 0.4);
}

}  // namespace
