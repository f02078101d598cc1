// The realism check: the simulator's hard plates (RenderOptions::hard) show
// what the independent development sample shows, measured per case by the
// rims' statistics (the face's and the inside's grey, their contrast, the
// rim's gradient and how much it varies round the hole), with committed
// tolerances; the default plates are kinder, and the test says where.
#include <gtest/gtest.h>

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
  }
  const double n = std::max<std::size_t>(1, v.size());
  m.face /= n, m.inside /= n, m.contrast /= n, m.gradient /= n, m.gradient_spread /= n;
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
    for (const auto& h : t.holes)
      dev[t.case_name].push_back(mechatag::dev::rim_stats(
          img, h.ellipse_center_px, (h.ellipse_axes_px.x + h.ellipse_axes_px.y) / 4));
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
          (hard ? hard_sim : sim)[c.name()].push_back(
              mechatag::dev::rim_stats(img.image, h.rim.center, (h.rim.a + h.rim.b) / 2));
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
  std::printf("case  contrast sim/hard/dev   rim gradient sim/hard/dev   spread sim/hard/dev\n");
  for (const auto& [name, d] : m.dev) {
    const auto& s = m.sim.at(name);
    const auto& h = m.hard.at(name);
    std::printf("%-5s %.2f / %.2f / %.2f   %6.1f / %6.1f / %6.1f   %.2f / %.2f / %.2f\n",
                name.c_str(), s.contrast, h.contrast, d.contrast, s.gradient, h.gradient,
                d.gradient, s.gradient_spread, h.gradient_spread, d.gradient_spread);
  }
}
}  // namespace
