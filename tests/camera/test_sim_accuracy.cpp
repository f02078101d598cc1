// Accuracy against raf-sim's ground truth, with the committed tolerances of
// issue 4: mean absolute error <= 2 mm in x and in y, every visible part
// detected in >= 99 % of the frames. Frame counts are small because an 8 MP
// frame takes seconds to render; bench/camera sweeps more.
#include <gtest/gtest.h>

#include <cstdio>

#include "raf/camera/pipeline.hpp"
#include "raf/runtime.hpp"
#include "raf/sim/field_sim.hpp"

namespace raf::camera {
namespace {

namespace fs = std::filesystem;

struct Score {
  double sum_dx = 0, sum_dy = 0, max_err = 0;
  int measured = 0, visible = 0;
  int pose_frames = 0, frames = 0;
  double max_pose_mm = 0;
  double mae_x() const { return measured ? sum_dx / measured : 1e9; }
  double mae_y() const { return measured ? sum_dy / measured : 1e9; }
  double detection_rate() const { return visible ? double(measured) / visible : 0; }
};

class SimAccuracy : public ::testing::Test {
 protected:
  void SetUp() override {
    config = fs::path(RAF_SOURCE_DIR) / "config";
    auto f = load_field(config / "field.json");
    auto p = load_parts(config / "parts.json");
    ASSERT_TRUE(f.ok() && p.ok());
    field = *f, parts = *p;
  }

  sim::Scenario scenario(const std::string& name) {
    auto s = sim::Scenario::load(config / "scenarios" / name, config);
    EXPECT_TRUE(s.ok()) << (s ? "" : s.error().message);
    return *s;
  }

  // Modifies a scenario's JSON (camera, frames) for one test.
  sim::Scenario variant(const std::string& base, const std::function<void(Json&)>& edit) {
    Json j = scenario(base).json();
    edit(j);
    auto s = sim::Scenario::from_json(j, base + " (variant)", config);
    EXPECT_TRUE(s.ok()) << (s ? "" : s.error().message);
    return *s;
  }

  Score run(const sim::Scenario& s, std::int64_t frames, bool smoothing = false,
            std::vector<proto::Detections>* out = nullptr) {
    sim::FieldRenderer renderer(field, parts);
    PipelineSettings ps;
    ps.smoothing_enabled = smoothing;
    auto pipeline = CameraPipeline::create(field, parts, s.intrinsics(), ps).value();
    Score score;
    for (std::int64_t i = 0; i < std::min(frames, s.frame_count()); ++i) {
      const sim::SimFrame f = renderer.render(s, i);
      pipeline->set_intrinsics(f.truth.intrinsics);
      const auto d = pipeline->process(f.image, i, f.truth.t_capture_ns);
      if (out) out->push_back(d);
      ++score.frames;
      if (d.pose_valid) {
        ++score.pose_frames;
        const cv::Vec3d eye = f.truth.camera.position_mm();
        for (int a = 0; a < 3; ++a)
          score.max_pose_mm =
              std::max(score.max_pose_mm, std::abs(d.camera_pose->position_mm[a] - eye[a]));
      }
      for (const auto& t : f.truth.parts) {
        if (!t.visible) continue;
        ++score.visible;
        for (const auto& p : d.parts) {
          if (p.id != t.id) continue;
          ++score.measured;
          const double dx = std::abs(p.x_mm - t.x_mm), dy = std::abs(p.y_mm - t.y_mm);
          score.sum_dx += dx, score.sum_dy += dy;
          score.max_err = std::max({score.max_err, dx, dy});
        }
      }
    }
    std::printf(
        "  %lld frames, pose in %d, camera within %.2f mm, parts %d/%d visible, MAE x %.3f "
        "y %.3f mm, max %.3f mm\n",
        (long long)score.frames, score.pose_frames, score.max_pose_mm, score.measured,
        score.visible, score.mae_x(), score.mae_y(), score.max_err);
    return score;
  }

  static void expect_paper_bounds(const Score& s) {
    EXPECT_EQ(s.pose_frames, s.frames);
    EXPECT_GT(s.visible, 0);
    EXPECT_GE(s.detection_rate(), 0.99);
    EXPECT_LE(s.mae_x(), 2.0);
    EXPECT_LE(s.mae_y(), 2.0);
  }

  fs::path config;
  Field field;
  PartsConfig parts;
};

TEST_F(SimAccuracy, PaperDiagonalViewFullResolution) {
  expect_paper_bounds(run(scenario("paper-static.json"), 2));
}

TEST_F(SimAccuracy, PaperDiagonalViewBinned) {
  // At 1640x1232 the far part markers are ~13 px wide: the bound still
  // holds here, the margin is what shrinks (the test prints the figures).
  expect_paper_bounds(run(scenario("paper-static-binned.json"), 3));
}

TEST_F(SimAccuracy, OverheadView) {
  auto s = variant("paper-static-binned.json", [](Json& j) {
    j["camera"]["eye_mm"] = {0, 0, 2000};
    j["camera"]["target_mm"] = {0, 0, 0};
  });
  expect_paper_bounds(run(s, 2));
}

TEST_F(SimAccuracy, MovingCamera) {
  // The camera slides 150 mm and turns between frames at 10 fps.
  auto s = variant("paper-static-binned.json", [](Json& j) {
    j.erase("camera");
    j["camera_path"] = Json::array({
        {{"t_s", 0.0},
         {"profile", "pi-v2-binned"},
         {"eye_mm", {-850, 600, 900}},
         {"target_mm", {0, 0, 0}}},
        {{"t_s", 0.3}, {"eye_mm", {-700, 750, 1000}}, {"target_mm", {100, -50, 0}}},
    });
    j["camera"] = {
        {"profile", "pi-v2-binned"}, {"eye_mm", {-850, 600, 900}}, {"target_mm", {0, 0, 0}}};
  });
  expect_paper_bounds(run(s, 3));
}

TEST_F(SimAccuracy, KnockedCameraRecoversInTheNextFrame) {
  // Frame 1 jumps ("step") 200 mm and 10 degrees: that very frame must have
  // the new pose, from the field markers alone.
  auto s = variant("paper-static-binned.json", [](Json& j) {
    j["camera_path"] = Json::array({
        {{"t_s", 0.0}, {"eye_mm", {-850, 600, 900}}, {"target_mm", {0, 0, 0}}},
        {{"t_s", 0.1}, {"eye_mm", {-700, 450, 950}}, {"target_mm", {150, -100, 0}}, {"step", true}},
    });
  });
  std::vector<proto::Detections> out;
  const Score score = run(s, 2, false, &out);
  ASSERT_EQ(out.size(), 2u);
  EXPECT_TRUE(out[1].pose_valid);
  EXPECT_LT(score.max_pose_mm, 10.0);
  expect_paper_bounds(score);
}

}  // namespace
}  // namespace raf::camera
