// A recorded match replayed as users replay one: raf-sim renders the
// round-3 run captured at 2 fps into a folder (frames, ground truth,
// timestamps.txt), `raf-camera --source images:DIR` reads it with the
// capture stamps of timestamps.txt, and `raf-referee --replay` scores its
// output. At 2 fps a part moves far between frames and tracking alone loses
// it; every visible part must still be reported in every frame, and the run
// must score what it earned (8).
#include <gtest/gtest.h>

#include <cstdio>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <set>

#include "test_data.hpp"

namespace raf::camera {
namespace {

namespace fs = std::filesystem;
using Json = nlohmann::json;

Json read_json(const fs::path& file) {
  std::ifstream in(file);
  return Json::parse(in, nullptr, false);
}

// The simulator's camera as an OpenCV intrinsics file for raf-camera.
void write_intrinsics(const Json& truth, const fs::path& file) {
  const Json& k = truth["intrinsics"];
  cv::FileStorage fsw(file.string(), cv::FileStorage::WRITE);
  const cv::Mat m = (cv::Mat_<double>(3, 3) << k["fx"].get<double>(), 0, k["cx"].get<double>(), 0,
                     k["fy"].get<double>(), k["cy"].get<double>(), 0, 0, 1);
  cv::Mat d(1, 5, CV_64F);
  for (int i = 0; i < 5; ++i) d.at<double>(i) = k["dist"][std::size_t(i)].get<double>();
  fsw << "image_width" << k["width_px"].get<int>() << "image_height" << k["height_px"].get<int>()
      << "camera_matrix" << m << "distortion_coefficients" << d;
}

TEST(CameraReplay, Round3At2FpsEveryVisiblePartInEveryFrameAndScores8) {
  const test::TempDir dir{"raf-camera-replay"};
  const fs::path config = test::config_dir();
  Json scenario = read_json(config / "scenarios" / "round3.json");
  ASSERT_TRUE(scenario.is_object());
  scenario["fps"] = 2;
  const fs::path scenario_file = dir / "round3-2fps.json";
  std::ofstream(scenario_file) << scenario.dump(1);

  const fs::path frames = dir / "frames";
  const fs::path bin(RAF_BINARY_DIR);
  {
    test::Process sim(
        {(bin / "services" / "sim" / "raf-sim").string(), "--scenario", scenario_file.string(),
         "--out", frames.string(), "--config", config.string()},
        dir / "sim.out", dir / "sim.err");
    ASSERT_EQ(sim.wait(std::chrono::minutes(25)), 0) << sim.err();
  }
  // raf-sim stamps from 0 (scenario time); a camera's recording carries
  // wall-clock capture stamps: the same times moved to a day in 2025.
  constexpr std::int64_t kT0 = 1'765'678'000'000'000'000;
  std::map<std::string, std::int64_t> stamp_of;
  {
    std::ifstream stamps(frames / "timestamps.txt");
    ASSERT_TRUE(stamps) << "raf-sim wrote no timestamps.txt";
    for (std::string name; stamps >> name;) stamps >> stamp_of[name];
  }
  ASSERT_EQ(stamp_of.size(), 320u);  // 160 s at 2 fps
  ASSERT_EQ(stamp_of.at("frame_000003.png"), 1'500'000'000);
  {
    std::ofstream stamps(frames / "timestamps.txt");
    for (auto& [name, t] : stamp_of) stamps << name << " " << (t += kT0) << "\n";
  }

  const fs::path intrinsics = dir / "k.yml";
  write_intrinsics(read_json(frames / "frame_000000.json"), intrinsics);
  const fs::path jsonl = dir / "run.jsonl";
  {
    test::Process camera({test::binary("raf-camera").string(), "--source",
                          "images:" + frames.string(), "--intrinsics", intrinsics.string(),
                          "--config", config.string(), "--jsonl", jsonl.string()},
                         dir / "camera.out", dir / "camera.err");
    ASSERT_EQ(camera.wait(std::chrono::minutes(25)), 0) << camera.err();
  }

  // A visible part that no search could read in a frame (in frame 38 part
  // 42 stands in the robot's shadow; plain detectMarkers misses it too) must
  // be reported again in the next frame: never two frames in a row missed.
  std::ifstream lines(jsonl);
  int frames_seen = 0, visible = 0, reported = 0;
  std::set<int> missed_before;
  std::string misses, twice;
  for (std::string line; std::getline(lines, line);) {
    const Json d = Json::parse(line, nullptr, false);
    ASSERT_TRUE(d.is_object()) << line;
    const std::string name = d["source_name"];
    // The capture stamp is the recording's, not the replay's clock.
    EXPECT_EQ(d["t_capture_ns"].get<std::int64_t>(), stamp_of.at(name)) << name;
    std::set<int> ids;
    for (const auto& p : d["parts"]) ids.insert(p["id"].get<int>());
    const Json truth = read_json(frames / (name.substr(0, name.rfind('.')) + ".json"));
    std::set<int> missed;
    for (const auto& p : truth["parts"]) {
      if (!p["visible"].get<bool>()) continue;
      const int id = p["id"].get<int>();
      ++visible;
      if (ids.count(id)) {
        ++reported;
        continue;
      }
      missed.insert(id);
      const std::string what = " " + name + ":" + std::to_string(id);
      if (misses.size() < 400) misses += what;
      if (missed_before.count(id) && twice.size() < 400) twice += what;
    }
    missed_before = missed;
    ++frames_seen;
  }
  std::printf("  %d frames: %d of %d visible part observations reported; missed:%s\n", frames_seen,
              reported, visible, misses.empty() ? " none" : misses.c_str());
  EXPECT_EQ(frames_seen, 320);
  EXPECT_GT(visible, 1000);
  EXPECT_GE(reported, 0.995 * visible) << "visible parts not reported (frame:id):" << misses;
  EXPECT_TRUE(twice.empty()) << "visible parts missed in two frames in a row:" << twice;

  const auto out = dir / "referee.out";
  test::Process referee(
      {(bin / "services" / "referee" / "raf-referee").string(), "--replay", jsonl.string(),
       "--round", "3", "--parts", "40:B,41:G,42:G,43:R", "--config", config.string()},
      out, dir / "referee.err");
  ASSERT_EQ(referee.wait(std::chrono::minutes(2)), 0) << referee.err();
  const Json result = Json::parse(referee.out(), nullptr, false);
  ASSERT_TRUE(result.is_object()) << referee.out();
  std::printf("  raf-referee --replay: score %s\n", result["score"].dump().c_str());
  EXPECT_EQ(result["score"], 8) << result.dump();
  EXPECT_EQ(result["delivered"], 4) << result.dump();
}

}  // namespace
}  // namespace raf::camera
