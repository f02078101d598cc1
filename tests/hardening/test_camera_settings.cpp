// raf-camera's own settings (services.json "camera"), like the other
// services': a wrong type or a value out of range is a clear error naming
// the key, exit 2, before any source is opened.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>

#include "raf/json_file.hpp"

namespace {

namespace fs = std::filesystem;
using raf::Json;

struct Case {
  std::vector<std::string> path;  // under services.json
  Json value;
  std::string expected;  // in the error
};

std::string run(const std::string& cmd, int& status) {
  std::string out;
  FILE* p = ::popen(cmd.c_str(), "r");
  char buf[4096];
  std::size_t n;
  while ((n = std::fread(buf, 1, sizeof buf, p)) > 0) out.append(buf, n);
  status = ::pclose(p);
  status = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return out;
}

TEST(CameraSettings, WrongTypesAndNonsenseNameTheKeyAndExit2) {
  const std::vector<Case> cases = {
      {{"camera", "min_field_markers"}, "4", "camera.min_field_markers: expected an integer"},
      {{"camera", "min_field_markers"}, 4294967297LL, "camera.min_field_markers"},
      {{"camera", "min_field_markers"}, 0, "camera.min_field_markers: must be 1..1000"},
      {{"camera", "reprojection_error_max_px"}, "3", "camera.reprojection_error_max_px"},
      {{"camera", "reprojection_error_max_px"}, -1, "camera.reprojection_error_max_px: must be"},
      {{"camera", "reprojection_error_max_px"}, 1e308, "camera.reprojection_error_max_px: must"},
      {{"camera", "camera_id"}, 7, "camera.camera_id"},
      {{"camera", "camera_id"}, "", "camera.camera_id: must not be empty"},
      {{"camera", "smoothing", "method"}, 5, "camera.smoothing.method"},
      {{"camera", "smoothing", "alpha_movin"}, 0.5, "camera.smoothing.alpha_movin: unknown key"},
      {{"camera", "detector", "trackin"}, false, "camera.detector.trackin: unknown key"},
      {{"camera", "pub_bnd"}, "tcp://*:5551", "camera.pub_bnd: unknown key"},
      {{"camera", "smoothing", "alpha_moving"}, 2, "alpha_moving must be in (0, 1]"},
      {{"camera", "smoothing", "forget_after_s"}, 1e308, "camera.smoothing.forget_after_s"},
      {{"camera", "smoothing", "reacquire_after"}, -1, "camera.smoothing.reacquire_after"},
      {{"camera", "smoothing", "kalman", "measurement_noise_mm"}, 0, "measurement_noise_mm"},
      {{"camera", "detector"},
       Json{{"full_search_max_width", 1e9}},
       "camera.detector.full_search_max_width"},
      {{"camera", "detector"},
       Json{{"full_search_interval_ms", "1000"}},
       "camera.detector.full_search_interval_ms"},
  };
  const fs::path dir =
      fs::temp_directory_path() / ("raf_camera_settings_" + std::to_string(getpid()));
  for (const auto& c : cases) {
    fs::remove_all(dir);
    fs::copy(fs::path(RAF_SOURCE_DIR) / "config", dir, fs::copy_options::recursive);
    Json services = raf::load_json_file(dir / "services.json").value();
    Json* at = &services;
    for (std::size_t i = 0; i + 1 < c.path.size(); ++i) at = &(*at)[c.path[i]];
    (*at)[c.path.back()] = c.value;
    std::ofstream(dir / "services.json") << services.dump(1);
    int status = 0;
    // The settings are read before any source is opened.
    const auto out =
        run("timeout 20 " + std::string(RAF_BINARY_DIR) + "/services/camera/raf-camera --config " +
                dir.string() + " --max-frames 1 --jsonl /dev/null 2>&1",
            status);
    EXPECT_EQ(status, 2) << c.expected << ": " << out;
    EXPECT_NE(out.find(c.expected), std::string::npos) << "want '" << c.expected << "': " << out;
  }
  fs::remove_all(dir);
}

}  // namespace
