// bench_sim: frames per second of raf-sim's field renderer for a 1640x1232
// frame, photometry on and off, static and moving camera, each as a ratio to
// baselines timed in the same run on the same machine (a full-frame
// cv::warpPerspective and a cv::GaussianBlur of the frame).
//   bench_sim [--quick] [--config DIR]
#include <algorithm>
#include <chrono>
#include <cstring>
#include <functional>
#include <iostream>
#include <opencv2/core/utility.hpp>
#include <opencv2/imgproc.hpp>
#include <string>
#include <vector>

#include "raf/field.hpp"
#include "raf/sim/field_sim.hpp"

namespace fs = std::filesystem;

namespace {

// Median seconds per call over `reps * runs` calls, each timed on its own (a
// loaded machine's hiccups and a renderer's one-off caches do not skew it).
double time_per_call(const std::function<void()>& fn, int reps, int runs) {
  std::vector<double> t;
  for (int i = 0; i < reps * runs; ++i) {
    const auto start = std::chrono::steady_clock::now();
    fn();
    t.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
  }
  std::sort(t.begin(), t.end());
  return t[t.size() / 2];
}

// The paper's camera and parts, the parts moving so that their regions are
// re-rendered every frame; `moving_camera` makes every frame a new pose.
nlohmann::json bench_scenario(bool photometry, bool moving_camera) {
  nlohmann::json j = {
      {"schema", "raf.sim.scenario/1"}, {"seed", 3}, {"fps", 30}, {"duration_s", 100}};
  j["camera"] = {{"profile", "pi-v2-binned"}};
  if (moving_camera)
    j["camera_path"] = {{{"t_s", 0}, {"eye_mm", {-850, 600, 900}}, {"target_mm", {0, 0, 0}}},
                        {{"t_s", 100}, {"eye_mm", {850, 600, 900}}, {"target_mm", {0, 0, 0}}}};
  else
    j["camera"].update({{"eye_mm", {-850, 600, 900}}, {"target_mm", {0, 0, 0}}});
  j["parts"] = nlohmann::json::array();
  // Each part moves away from the walls it starts beside (a scenario may not
  // push a part through a wall).
  const int ids[4] = {40, 41, 42, 43};
  const double xs[4] = {-388, 307, 245, 695}, ys[4] = {-150, 150, -535, -535};
  const double dx[4] = {-50, -50, -50, 30}, dy[4] = {10, 10, 60, 60};
  const double yaw0[4] = {90, 90, 0, 0}, yaw1[4] = {60, 60, -30, -30};
  for (int i = 0; i < 4; ++i)
    j["parts"].push_back({{"id", ids[i]},
                          {"type", i == 0   ? "R"
                                   : i == 1 ? "G"
                                            : "B"},
                          {"path",
                           {{{"t_s", 0}, {"x_mm", xs[i]}, {"y_mm", ys[i]}, {"yaw_deg", yaw0[i]}},
                            {{"t_s", 100},
                             {"x_mm", xs[i] + dx[i]},
                             {"y_mm", ys[i] + dy[i]},
                             {"yaw_deg", yaw1[i]}}}}});
  j["clutter"] = {{{"name", "robot"},
                   {"size_mm", {200, 200, 150}},
                   {"path",
                    {{{"t_s", 0}, {"x_mm", 0}, {"y_mm", -300}},
                     {{"t_s", 100}, {"x_mm", 200}, {"y_mm", 300}}}}}};
  j["photometry"] = photometry ? nlohmann::json("realistic") : nlohmann::json("off");
  return j;
}

}  // namespace

int main(int argc, char** argv) {
  bool quick = false;
  std::string only;  // run the cases whose name contains it (for profiling)
  fs::path config = fs::path(RAF_SOURCE_DIR) / "config";
  for (int i = 1; i < argc; ++i) {
    if (!std::strcmp(argv[i], "--quick"))
      quick = true;
    else if (!std::strcmp(argv[i], "--config") && i + 1 < argc)
      config = argv[++i];
    else if (!std::strcmp(argv[i], "--only") && i + 1 < argc)
      only = argv[++i];
    else {
      std::cerr << "usage: bench_sim [--quick] [--config DIR] [--only SUBSTRING]\n";
      return 2;
    }
  }
  auto field = raf::load_field(config / "field.json");
  auto parts = raf::load_parts(config / "parts.json");
  if (!field || !parts) {
    std::cerr << (!field ? field.error().message : parts.error().message) << "\n";
    return 1;
  }
  const int reps = quick ? 3 : 10, runs = quick ? 1 : 3;
  std::cout << "bench_sim: 1640x1232, " << cv::getNumThreads() << " threads, "
            << (quick ? "quick" : "full") << " (median of " << runs * reps << " frames)\n";

  cv::Mat frame(1232, 1640, CV_8UC3), out;
  cv::randu(frame, 0, 255);
  const cv::Matx33d h(1.01, 0.02, -5, -0.01, 0.99, 3, 1e-6, 2e-6, 1);
  const double t_warp =
      time_per_call([&] { cv::warpPerspective(frame, out, h, frame.size()); }, reps * 5, runs);
  const double t_blur =
      time_per_call([&] { cv::GaussianBlur(frame, out, cv::Size(), 1.0); }, reps * 5, runs);
  std::cout << "baseline warpPerspective: " << 1 / t_warp << " fps\n";
  std::cout << "baseline GaussianBlur:    " << 1 / t_blur << " fps\n";

  // A case is a shipped scenario (from a frame on) or the bench's own.
  struct Case {
    const char* name;
    bool photometry, moving;
    const char* shipped;  // file in config/scenarios, or null
    std::int64_t first_frame;
  };
  for (const Case c :
       {Case{"paper-static-binned (nothing moves), photometry off", false, false,
             "paper-static-binned.json", 0},
        Case{"paper-static-binned (nothing moves), photometry on ", true, false,
             "paper-static-binned.json", 0},
        Case{"moving parts and robot, static camera, photometry off", false, false, nullptr, 0},
        Case{"moving parts and robot, static camera, photometry on ", true, false, nullptr, 0},
        Case{"round3 from t = 40 s (robot carrying), as shipped (photometry on)", true, false,
             "round3.json", 400},
        Case{"moving camera, photometry off", false, true, nullptr, 0},
        Case{"moving camera, photometry on ", true, true, nullptr, 0}}) {
    if (std::string(c.name).find(only) == std::string::npos) continue;
    auto scenario = c.shipped ? raf::sim::Scenario::load(config / "scenarios" / c.shipped, config)
                              : raf::sim::Scenario::from_json(
                                    bench_scenario(c.photometry, c.moving), "bench", config);
    if (!scenario) {
      std::cerr << scenario.error().message << "\n";
      return 1;
    }
    raf::sim::FieldRenderer renderer(*field, *parts);
    std::int64_t frame_index = c.first_frame;
    const std::int64_t frames = scenario->frame_count();
    // Warm-up frames: the ray grid, the cached background, the noise pool.
    for (int i = 0; i < (c.moving ? 1 : 3); ++i)
      (void)renderer.render(*scenario, frame_index++, !c.photometry);
    const int n = c.moving ? std::max(1, reps / 3) : reps;
    const double t = time_per_call(
        [&] { (void)renderer.render(*scenario, frame_index++ % frames, !c.photometry); }, n, runs);
    std::cout << "sim " << c.name << ": " << 1 / t << " fps, " << t / t_warp
              << " x warpPerspective, " << t / t_blur << " x GaussianBlur\n";
  }
  return 0;
}
