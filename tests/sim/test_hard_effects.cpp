// The effects that make a binned frame hard, each measured on the rendered
// image against the same frame without it: glare spots (their added light),
// vignetting (the corners' fall-off), JPEG q80 (the encoder's own round
// trip, with its block artefacts), a moving part's smear over the exposure
// (its length and its centre, i.e. the truth), and the hard scenario itself.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "raf/json_file.hpp"
#include "raf/sim/field_sim.hpp"

namespace fs = std::filesystem;
using raf::sim::FieldRenderer;
using raf::sim::Scenario;
using raf::sim::SimFrame;

namespace {

const fs::path kConfig = fs::path(RAF_SOURCE_DIR) / "config";

FieldRenderer make_renderer() {
  return FieldRenderer(raf::load_field(kConfig / "field.json").value(),
                       raf::load_parts(kConfig / "parts.json").value());
}

// paper-static-binned with every photometric effect off but `photometry`.
nlohmann::json base(const nlohmann::json& photometry) {
  nlohmann::json j =
      raf::load_json_file(kConfig / "scenarios" / "paper-static-binned.json").value();
  nlohmann::json p = {{"preset", "off"}};
  for (const auto& [k, v] : photometry.items()) p[k] = v;
  j["photometry"] = p;
  return j;
}

Scenario scenario(const nlohmann::json& j) {
  auto s = Scenario::from_json(j, "test", kConfig);
  EXPECT_TRUE(s.ok()) << (s.ok() ? "" : s.error().message);
  return *s;
}

cv::Mat grey(const cv::Mat& bgr) {
  cv::Mat g;
  cv::cvtColor(bgr, g, cv::COLOR_BGR2GRAY);
  return g;
}

TEST(HardEffects, GlareSpotAddsItsLightWhereItIs) {
  const double x = 900, y = 500, sigma = 30, gain = 0.35;
  FieldRenderer r = make_renderer();
  const cv::Mat off = r.render(scenario(base({})), 0).image;
  const cv::Mat on =
      r.render(scenario(base(
                   {{"glare", {{{"x_px", x}, {"y_px", y}, {"sigma_px", sigma}, {"gain", gain}}}}})),
               0)
          .image;
  int checked = 0;
  double worst = 0, outside = 0;
  for (int v = 0; v < on.rows; ++v)
    for (int u = 0; u < on.cols; ++u)
      for (int c = 0; c < 3; ++c) {
        const double before = off.at<cv::Vec3b>(v, u)[c], after = on.at<cv::Vec3b>(v, u)[c];
        const double r2 = (u - x) * (u - x) + (v - y) * (v - y);
        if (r2 > 25 * sigma * sigma) {
          outside = std::max(outside, std::abs(after - before));
          continue;
        }
        const double expected = 255 * gain * std::exp(-0.5 * r2 / (sigma * sigma));
        if (before + expected > 254) continue;  // saturated
        worst = std::max(worst, std::abs(after - before - expected));
        ++checked;
      }
  std::printf(
      "  glare: %d samples within 0.5 level of 255 * %.2f * exp(-r^2 / 2 sigma^2) (max %.2f)\n",
      checked, gain, worst);
  EXPECT_GT(checked, 30000);
  EXPECT_LE(worst, 0.51);
  EXPECT_EQ(outside, 0);
}

TEST(HardEffects, VignettingDimsTheCornersByItsFraction) {
  const double v = 0.5;
  FieldRenderer r = make_renderer();
  const cv::Mat off = grey(r.render(scenario(base({})), 0).image);
  const cv::Mat on = grey(r.render(scenario(base({{"vignetting", v}})), 0).image);
  // The ratio of the two frames along the diagonal, in 16 x 16 patches,
  // against 1 - v r2 (2 - r2), r2 = 1 at the corners.
  const double cx = (off.cols - 1) / 2.0, cy = (off.rows - 1) / 2.0;
  double worst = 0;
  for (double f : {0.0, 0.25, 0.5, 0.75, 0.98}) {
    for (const auto& [sx, sy] :
         {std::pair(-1, -1), std::pair(1, -1), std::pair(1, 1), std::pair(-1, 1)}) {
      const double px = cx + sx * f * cx, py = cy + sy * f * cy;
      const cv::Rect box(int(px) - 8, int(py) - 8, 16, 16);
      const cv::Rect patch = box & cv::Rect(0, 0, off.cols, off.rows);
      const double ratio = cv::mean(on(patch))[0] / cv::mean(off(patch))[0];
      const cv::Point2d c = cv::Point2d(patch.tl() + patch.br()) * 0.5 - cv::Point2d(0.5, 0.5);
      const double r2 = ((c.x - cx) * (c.x - cx) + (c.y - cy) * (c.y - cy)) / (cx * cx + cy * cy);
      const double expected = 1 - v * r2 * (2 - r2);
      if (f > 0.9)
        std::printf("  corner (%d, %d): ratio %.3f (expected %.3f)\n", sx, sy, ratio, expected);
      worst = std::max(worst, std::abs(ratio - expected));
    }
  }
  EXPECT_LT(worst, 0.03);
}

// High-frequency energy (DCT coefficients with u + v >= 8) of the 8 x 8
// blocks on JPEG's grid against blocks offset by 4 px, the median over the
// blocks (the flat floor, not the edges): the encoder quantizes the first
// and not the second, so their ratio falls far below 1 (1 without).
double block_hf_ratio(const cv::Mat& g) {
  auto hf = [&](int offset) {
    std::vector<double> energy;
    for (int y = offset; y + 8 <= g.rows; y += 8)
      for (int x = offset; x + 8 <= g.cols; x += 8) {
        cv::Mat block, c;
        g(cv::Rect(x, y, 8, 8)).convertTo(block, CV_32F);
        cv::dct(block, c);
        double sum = 0;
        for (int v = 0; v < 8; ++v)
          for (int u = 8 - v; u < 8; ++u) sum += double(c.at<float>(v, u)) * c.at<float>(v, u);
        energy.push_back(sum);
      }
    std::nth_element(energy.begin(), energy.begin() + std::ptrdiff_t(energy.size() / 2),
                     energy.end());
    return energy[energy.size() / 2];
  };
  return hf(0) / hf(4);
}

TEST(HardEffects, JpegQ80IsTheEncodersRoundTripWithItsBlocks) {
  FieldRenderer r = make_renderer();
  const cv::Mat off = r.render(scenario(base({{"read_noise_dn", 3}})), 0).image;
  const cv::Mat on =
      r.render(scenario(base({{"read_noise_dn", 3}, {"jpeg_quality", 80}})), 0).image;
  std::vector<std::uint8_t> bytes;
  cv::imencode(".jpg", off, bytes, {cv::IMWRITE_JPEG_QUALITY, 80});
  const cv::Mat expected = cv::imdecode(bytes, cv::IMREAD_UNCHANGED);
  EXPECT_EQ(cv::norm(on, expected, cv::NORM_INF), 0);
  cv::Mat d;
  cv::absdiff(grey(on), grey(off), d);
  const double mean_abs = cv::mean(d)[0];
  const double ratio_on = block_hf_ratio(grey(on)), ratio_off = block_hf_ratio(grey(off));
  std::printf(
      "  JPEG q80: mean |error| %.2f levels; high-frequency energy on the 8 x 8 grid / "
      "off it: %.3f (without JPEG %.3f)\n",
      mean_abs, ratio_on, ratio_off);
  EXPECT_GT(mean_abs, 0.5);
  EXPECT_LT(ratio_on, 0.7);
  EXPECT_NEAR(ratio_off, 1.0, 0.03);
}

// A part moving at 400 mm/s, the shutter open 50 ms: it is smeared over the
// 20 mm it travels, and the smear is centred on where the truth puts it (the
// middle of the exposure); a part standing still is not touched.
TEST(HardEffects, ExposureSmearsAMovingPartOverItsPath) {
  auto moving = [](double exposure_s) {
    nlohmann::json j = base({{"exposure_time_s", exposure_s}});
    j["parts"][1] = {
        {"id", 41},
        {"type", "G"},
        {"path",
         {{{"t_s", 0}, {"x_mm", 100}, {"y_mm", 150}, {"yaw_deg", 90}},
          {{"t_s", 1}, {"x_mm", 500}, {"y_mm", 150}, {"yaw_deg", 90}, {"carried", true}}}}};
    return scenario(j);
  };
  FieldRenderer r = make_renderer();
  const Scenario still = moving(0), smeared = moving(0.05);
  const SimFrame a = r.render(still, 5), b = r.render(smeared, 5);
  const SimFrame before = r.render(still, 4);
  const cv::Mat ga = grey(a.image), gb = grey(b.image);
  const auto& part = a.truth.parts[1];
  ASSERT_EQ(part.id, 41);
  ASSERT_TRUE(part.visible);
  // The expected smear: the image motion over 50 ms (the part moves
  // linearly; its image motion over 0.1 s is the truth's).
  const auto centre = [](const std::array<cv::Point2d, 4>& q) {
    return (q[0] + q[1] + q[2] + q[3]) * 0.25;
  };
  const cv::Point2d motion =
      (centre(part.corners_px) - centre(before.truth.parts[1].corners_px)) * 0.5;
  const double expected = cv::norm(motion);
  const cv::Point2d dir = motion / expected;
  // The region of the part's top (its white square around the marker).
  cv::Rect2d box = cv::boundingRect(
      std::vector<cv::Point2f>({cv::Point2f(part.corners_px[0]), cv::Point2f(part.corners_px[1]),
                                cv::Point2f(part.corners_px[2]), cv::Point2f(part.corners_px[3])}));
  const cv::Rect roi(int(box.x) - 3, int(box.y) - 3, int(box.width) + 6, int(box.height) + 6);
  // The box filter along the motion that best turns the still frame into
  // the smeared one.
  const int pad = int(2 * expected) + 4;
  const cv::Rect work =
      cv::Rect(roi.x - pad, roi.y - pad, roi.width + 2 * pad, roi.height + 2 * pad) &
      cv::Rect(0, 0, ga.cols, ga.rows);
  const cv::Rect inner = roi - work.tl();
  cv::Mat gbf;
  gb(work).convertTo(gbf, CV_32F);
  double best_len = 0, best_err = 1e9;
  for (double len = 0; len <= 2 * expected; len += 0.25) {
    cv::Mat sum = cv::Mat::zeros(work.size(), CV_32F);
    const int taps = 41;
    for (int k = 0; k < taps; ++k) {
      const double s = len * ((k + 0.5) / taps - 0.5);
      const cv::Mat m = (cv::Mat_<double>(2, 3) << 1, 0, s * dir.x, 0, 1, s * dir.y);
      cv::Mat shifted;
      cv::warpAffine(ga(work), shifted, m, work.size(), cv::INTER_LINEAR, cv::BORDER_REPLICATE);
      cv::accumulate(shifted, sum);
    }
    sum /= taps;
    const double err = cv::mean(cv::abs(sum(inner) - gbf(inner)))[0];
    if (err < best_err) best_err = err, best_len = len;
  }
  // The smear's centre: the darkness-weighted centroid of the region.
  auto centroid = [&](const cv::Mat& g) {
    cv::Mat dark;
    cv::Mat(255 - g(roi)).convertTo(dark, CV_64F);
    const cv::Moments m = cv::moments(dark);
    return cv::Point2d(m.m10 / m.m00, m.m01 / m.m00);
  };
  const double shift = cv::norm(centroid(gb) - centroid(ga));
  std::printf(
      "  smear: %.2f px measured (box filter fit, residual %.2f levels), %.2f px expected; "
      "centre moved %.3f px\n",
      best_len, best_err, expected, shift);
  EXPECT_GT(expected, 8);
  EXPECT_NEAR(best_len, expected, std::max(1.0, 0.1 * expected));
  EXPECT_LT(shift, 0.15);
  // Part 40 stands still: its region is the same bytes.
  const auto& still_part = a.truth.parts[0];
  const cv::Rect r40 =
      cv::boundingRect(std::vector<cv::Point2f>(
          {cv::Point2f(still_part.corners_px[0]), cv::Point2f(still_part.corners_px[2]),
           cv::Point2f(still_part.corners_px[1]), cv::Point2f(still_part.corners_px[3])})) &
      cv::Rect(0, 0, ga.cols, ga.rows);
  EXPECT_EQ(cv::norm(ga(r40), gb(r40), cv::NORM_INF), 0);
}

TEST(HardEffects, ExposureIsTheSameBytesInSequenceAndFromScratch) {
  nlohmann::json j = raf::load_json_file(kConfig / "scenarios" / "hard-binned.json").value();
  const Scenario s = scenario(j);
  FieldRenderer seq = make_renderer(), fresh = make_renderer();
  cv::Mat last;
  for (int i = 0; i < 3; ++i) last = seq.render(s, i).image;
  EXPECT_EQ(cv::norm(last, fresh.render(s, 2).image, cv::NORM_INF), 0);
  // Nothing moving: an exposure changes nothing.
  FieldRenderer r = make_renderer();
  const cv::Mat a = r.render(scenario(base({})), 1).image;
  const cv::Mat b = r.render(scenario(base({{"exposure_time_s", 0.05}})), 1).image;
  EXPECT_EQ(cv::norm(a, b, cv::NORM_INF), 0);
}

TEST(HardEffects, BadGlareAndExposureAreRefusedNamingTheKey) {
  auto error = [](const nlohmann::json& photometry) {
    auto s = Scenario::from_json(base(photometry), "test", kConfig);
    return s.ok() ? std::string() : s.error().message;
  };
  EXPECT_NE(error({{"glare", {{{"x_px", 5000}, {"y_px", 10}}}}}).find("photometry.glare[0].x_px"),
            std::string::npos);
  EXPECT_NE(error({{"glare", {{{"x_px", 5}, {"y_px", 10}, {"gain", -1}}}}}).find("gain"),
            std::string::npos);
  EXPECT_NE(error({{"glare", 3}}).find("photometry.glare"), std::string::npos);
  // paper-static-binned runs at 10 fps: the shutter is open 0.1 s at most.
  EXPECT_NE(error({{"exposure_time_s", 0.2}}).find("photometry.exposure_time_s"),
            std::string::npos);
  EXPECT_EQ(error({{"exposure_time_s", 0.1}}), "");
}

// The shipped hard scenario shows what its description says: part markers
// 22-30 px across at the far end, the effects switched on.
TEST(HardEffects, HardScenarioHasSmallFarMarkers) {
  const Scenario s =
      scenario(raf::load_json_file(kConfig / "scenarios" / "hard-binned.json").value());
  FieldRenderer r = make_renderer();
  const SimFrame f = r.render(s, 0);
  EXPECT_EQ(f.image.cols, 1640);
  int small = 0;
  for (const auto& p : f.truth.parts) {
    double w = 0;
    for (int i = 0; i < 4; ++i)
      w = std::max(w, cv::norm(p.corners_px[i] - p.corners_px[(i + 1) % 4]));
    std::printf("  part %d: %s, %.1f px across\n", p.id, p.visible ? "visible" : "hidden", w);
    small += p.visible && w >= 22 && w <= 30;
  }
  EXPECT_GE(small, 3);
  const auto& ph = s.json()["photometry"];
  EXPECT_EQ(ph["jpeg_quality"], 80);
  EXPECT_GT(ph["exposure_time_s"].get<double>(), 0);
  EXPECT_FALSE(ph["glare"].empty());
  EXPECT_GE(ph["vignetting"].get<double>(), 0.5);
}

}  // namespace
