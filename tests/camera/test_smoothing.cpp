#include <gtest/gtest.h>

#include "raf/camera/settings.hpp"
#include "raf/camera/smoothing.hpp"
#include "raf/json_file.hpp"

namespace raf::camera {
namespace {

TEST(Smoothing, IirFollowsThePapersBounds) {
  PartSmoother s(SmoothingSettings{});  // 15 / 150 mm, a = 0.15 / 0.70
  EXPECT_EQ(s.update(40, 100, 100, 0, 0).state, "new");
  auto a = s.update(40, 110, 100, 0, 33'000'000);  // 10 mm: stationary
  EXPECT_EQ(a.state, "stationary");
  EXPECT_NEAR(a.x, 100 + 0.15 * 10, 1e-9);
  auto b = s.update(40, 101.5 + 100, 100, 0, 66'000'000);  // 100 mm: moving
  EXPECT_EQ(b.state, "moving");
  EXPECT_NEAR(b.x, 101.5 + 0.70 * 100, 1e-9);
  auto c = s.update(40, b.x + 400, 100, 0, 99'000'000);  // 400 mm: invalid, discarded
  EXPECT_EQ(c.state, "invalid");
  EXPECT_NEAR(c.x, b.x, 1e-9);
}

TEST(Smoothing, IirReacquiresAPartThatReallyJumped) {
  PartSmoother s(SmoothingSettings{});
  s.update(41, 0, 0, 0, 0);
  EXPECT_EQ(s.update(41, 500, 0, 0, 1).state, "invalid");
  EXPECT_EQ(s.update(41, 501, 0, 0, 2).state, "invalid");
  auto r = s.update(41, 502, 0, 0, 3);
  EXPECT_EQ(r.state, "new");
  EXPECT_NEAR(r.x, 502, 1e-9);
  // A single wild reading among good ones never restarts the track.
  PartSmoother t(SmoothingSettings{});
  t.update(42, 0, 0, 0, 0);
  for (int i = 1; i < 10; ++i) {
    EXPECT_EQ(t.update(42, i % 2 ? 900 : 1, 0, 0, i).state, i % 2 ? "invalid" : "stationary");
  }
}

TEST(Smoothing, IirReducesNoiseOnAStationaryPart) {
  PartSmoother s(SmoothingSettings{});
  std::srand(1);
  double raw_err = 0, smooth_err = 0;
  for (int i = 0; i < 400; ++i) {
    const double noise = (std::rand() / double(RAND_MAX) - 0.5) * 4;  // +-2 mm
    auto out = s.update(43, 200 + noise, -100, 0, i * 33'000'000LL);
    if (i > 50) raw_err += noise * noise, smooth_err += (out.x - 200) * (out.x - 200);
  }
  EXPECT_LT(smooth_err, 0.3 * raw_err);
}

TEST(Smoothing, KalmanTracksConstantVelocityWithoutLag) {
  SmoothingSettings cfg;
  cfg.method = "kalman";
  PartSmoother k(cfg), iir(SmoothingSettings{});
  double last_k = 0, last_iir = 0;
  for (int i = 0; i < 90; ++i) {
    const double t = i / 30.0, x = 300 * t;  // 300 mm/s
    last_k = k.update(44, x, 0, 0, std::int64_t(t * 1e9)).x - x;
    last_iir = iir.update(44, x, 0, 0, std::int64_t(t * 1e9)).x - x;
  }
  EXPECT_LT(std::abs(last_k), 1.0);
  EXPECT_GT(std::abs(last_iir), 1.5);  // the IIR lags a moving part
  EXPECT_EQ(k.update(44, 300 * 3.0, 0, 0, 3'000'000'000).state, "moving");
}

TEST(Smoothing, SettingsFromServicesJson) {
  auto services = load_json_file(std::string(RAF_SOURCE_DIR) + "/config/services.json");
  ASSERT_TRUE(services.ok());
  auto s = load_camera_settings(*services, "services.json");
  ASSERT_TRUE(s.ok()) << s.error().message;
  EXPECT_EQ(s->pipeline.smoothing.method, "iir");
  EXPECT_DOUBLE_EQ(s->pipeline.smoothing.alpha_stationary, 0.15);
  EXPECT_DOUBLE_EQ(s->pipeline.smoothing.high_bound_mm, 150);
  EXPECT_EQ(s->pipeline.extrinsics.min_markers, 4);
  Json bad = *services;
  bad["camera"]["smoothing"]["method"] = "median";
  auto e = load_camera_settings(bad, "services.json");
  ASSERT_FALSE(e.ok());
  EXPECT_NE(e.error().message.find("camera.smoothing"), std::string::npos) << e.error().message;
  EXPECT_NE(e.error().message.find("median"), std::string::npos);
}

TEST(Smoothing, DetectorScheduleIsInTimeAndTheFrameCountIsRefused) {
  auto services = load_json_file(std::string(RAF_SOURCE_DIR) + "/config/services.json");
  ASSERT_TRUE(services.ok());
  Json j = *services;
  j["camera"]["detector"] = {{"full_search_interval_ms", 500},
                             {"full_search_in_background", false}};
  auto s = load_camera_settings(j, "services.json");
  ASSERT_TRUE(s.ok()) << s.error().message;
  EXPECT_DOUBLE_EQ(s->pipeline.detector.full_search_interval_ms, 500);
  EXPECT_FALSE(s->pipeline.detector.full_search_in_background);
  j["camera"]["detector"] = {{"full_search_every", 15}};
  auto e = load_camera_settings(j, "services.json");
  ASSERT_FALSE(e.ok());
  EXPECT_NE(e.error().message.find("camera.detector.full_search_every"), std::string::npos)
      << e.error().message;
  EXPECT_NE(e.error().message.find("full_search_interval_ms"), std::string::npos);
  j["camera"]["detector"] = {{"full_search_interval_ms", 0}};
  e = load_camera_settings(j, "services.json");
  ASSERT_FALSE(e.ok());
  EXPECT_NE(e.error().message.find("must be > 0"), std::string::npos) << e.error().message;
}

}  // namespace
}  // namespace raf::camera
