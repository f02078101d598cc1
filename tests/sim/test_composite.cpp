// The renderer's two layers (a cached static background, the moving parts,
// robots and their shadows composed over it, a static camera redrawing only
// what moved) against a direct single-layer render of the same frame: every
// pixel traced through the whole scene at 4 x 4 samples, each sample under
// its own shadows. Uses the simulator's internal scene (services/sim/src).
#include <gtest/gtest.h>

#include <cstdlib>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include "raf/json_file.hpp"
#include "raf/sim/field_sim.hpp"
#include "raygrid.hpp"
#include "scenario_impl.hpp"
#include "scene.hpp"

namespace fs = std::filesystem;
using namespace raf::sim;

namespace {

const fs::path kConfig = fs::path(RAF_SOURCE_DIR) / "config";

// Every pixel of `region` traced through the whole scene at once (static
// and moving things in one trace, every sample under its own shadows, no
// culling, no background layer, no shortcut), with the renderer's sampling
// rule: the average of its four corners when they agree (same surface and
// marker cell), else 4 x 4 samples inside it.
cv::Mat direct_render(const Scene& scene, const RayGrid& grid, const CameraPose& pose,
                      const cv::Rect& region) {
  cv::Matx33d r;
  cv::Rodrigues(pose.rvec, r);
  const cv::Matx33d r_t = r.t();
  const cv::Vec3d eye = pose.position_mm();
  auto trace = [&](const cv::Vec2f& xy) {
    return scene.trace({eye, r_t * cv::Vec3d(xy[0], xy[1], 1.0)}, true);
  };
  cv::Mat out(region.size(), CV_8UC3);
  constexpr int kSuper = 4;
  cv::parallel_for_(cv::Range(0, region.height), [&](const cv::Range& rows) {
    for (int y = rows.start; y < rows.end; ++y)
      for (int x = 0; x < region.width; ++x) {
        const int i = region.y + y, j = region.x + x;
        const cv::Vec2f a = grid.at(i, j), b = grid.at(i, j + 1), c = grid.at(i + 1, j),
                        d = grid.at(i + 1, j + 1);
        const Sample sa = trace(a), sb = trace(b), sc = trace(c), sd = trace(d);
        cv::Vec3f sum;
        if (sa.key == sb.key && sa.key == sc.key && sa.key == sd.key) {
          sum = (sa.bgr + sb.bgr + sc.bgr + sd.bgr) * 0.25f;
        } else {
          for (int sy = 0; sy < kSuper; ++sy)
            for (int sx = 0; sx < kSuper; ++sx) {
              const float u = (sx + 0.5f) / kSuper, v = (sy + 0.5f) / kSuper;
              sum += trace((a * (1 - u) + b * u) * (1 - v) + (c * (1 - u) + d * u) * v).bgr;
            }
          sum *= 1.0f / (kSuper * kSuper);
        }
        out.at<cv::Vec3b>(y, x) = {cv::saturate_cast<std::uint8_t>(sum[0]),
                                   cv::saturate_cast<std::uint8_t>(sum[1]),
                                   cv::saturate_cast<std::uint8_t>(sum[2])};
      }
  });
  return out;
}

}  // namespace

TEST(SimComposite, TwoLayersEqualADirectRenderOfTheFrame) {
  auto field = raf::load_field(kConfig / "field.json");
  auto parts = raf::load_parts(kConfig / "parts.json");
  ASSERT_TRUE(field.ok() && parts.ok());
  // A part and a robot moving in front of a static camera, with strong
  // shadows (the only photometry, so the output is the clean frame).
  const auto j = nlohmann::json::parse(R"({
    "schema": "raf.sim.scenario/1", "seed": 3, "fps": 10, "frames": 4,
    "camera": {"profile": "pi-v2-binned", "eye_mm": [-850, 600, 900], "target_mm": [0, 0, 0]},
    "photometry": {"preset": "off", "shadow_strength": 0.6},
    "parts": [{"id": 40, "type": "R", "path": [{"t_s": 0, "x_mm": -250, "y_mm": -150},
                                               {"t_s": 0.3, "x_mm": -150, "y_mm": -100, "yaw_deg": 30}]},
              {"id": 41, "type": "G", "x_mm": 307, "y_mm": 150, "yaw_deg": -90}],
    "clutter": [{"name": "robot", "size_mm": [200, 200, 150],
                 "path": [{"t_s": 0, "x_mm": 0, "y_mm": -300},
                          {"t_s": 0.3, "x_mm": 100, "y_mm": -200, "yaw_deg": 20}]}]})");
  auto s = Scenario::from_json(j, "composite", kConfig);
  ASSERT_TRUE(s.ok()) << s.error().message;
  FieldRenderer renderer(*field, *parts);
  constexpr int kFrame = 3;
  SimFrame frame;
  for (int f = 0; f <= kFrame; ++f) frame = renderer.render(*s, f, false);

  const Scenario::Impl& impl = *s->impl();
  const double t = impl.time_s(kFrame);
  Scene scene(*field, *parts);
  scene.set_dynamic(impl, t, true);
  const RayGrid grid(impl.intrinsics);
  const CameraPose pose = impl.camera_pose(t);
  // Around the moving part and the robot (their shadows fall within 100 px).
  std::vector<cv::Point2f> pts;
  for (const auto& p : frame.truth.parts)
    if (p.id == 40)
      for (const auto& c : p.corners_px) pts.emplace_back(c);
  std::vector<cv::Point3d> robot;
  for (int dx : {-1, 1})
    for (int dy : {-1, 1})
      for (int z : {0, 150}) robot.emplace_back(100 + 100 * dx, -200 + 100 * dy, z);
  for (const auto& p : project_points(impl.intrinsics, pose, robot)) pts.emplace_back(p);
  cv::Rect region = cv::boundingRect(pts);
  region = cv::Rect(region.x - 100, region.y - 100, region.width + 200, region.height + 200) &
           cv::Rect(0, 0, frame.image.cols, frame.image.rows);
  ASSERT_GT(region.area(), 100 * 100);

  const cv::Mat direct = direct_render(scene, grid, pose, region);
  cv::Mat diff;
  cv::absdiff(frame.image(region), direct, diff);
  cv::Mat grey_diff;
  cv::cvtColor(diff, grey_diff, cv::COLOR_BGR2GRAY);
  const double max = cv::norm(diff, cv::NORM_INF);
  const double mean = cv::mean(diff.reshape(1))[0];
  const double over2 = double(cv::countNonZero(grey_diff > 2)) / double(region.area());
  std::cout << "[ composite vs direct ] " << region << ": mean " << mean << " levels, max " << max
            << ", pixels over 2 levels " << 100 * over2 << " %\n";
  if (std::getenv("RAF_SIM_VERBOSE"))
    for (int y = 0; y < grey_diff.rows; ++y)
      for (int x = 0; x < grey_diff.cols; ++x)
        if (grey_diff.at<std::uint8_t>(y, x) > 2)
          std::cout << "  (" << region.x + x << ", " << region.y + y << ") layers "
                    << frame.image(region).at<cv::Vec3b>(y, x) << " direct "
                    << direct.at<cv::Vec3b>(y, x) << "\n";
  // Measured: mean 0.005 levels, max 6, 0.03 % of the pixels over 2 levels,
  // all of them edges under a moving shadow (the shortcut darkens the
  // background's pixel by the light at its centre, the direct render each
  // sample by its own; a missing or misplaced shadow or part would be tens
  // of levels over hundreds of pixels).
  EXPECT_LT(mean, 0.02);
  EXPECT_LT(over2, 0.001);
  EXPECT_LE(max, 8.0);
}
