// raf-sim: renders a scenario's frames to image files with a ground-truth
// JSON beside each one, plus timestamps.txt for `raf-camera --source images:DIR`.
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <opencv2/imgcodecs.hpp>
#include <thread>

#include "raf/field.hpp"
#include "raf/runtime.hpp"
#include "raf/sim/field_sim.hpp"

namespace fs = std::filesystem;

namespace {

std::string frame_stem(std::int64_t index) {
  char name[32];
  std::snprintf(name, sizeof name, "frame_%06lld", static_cast<long long>(index));
  return name;
}

int list_scenarios(const fs::path& config_dir) {
  const fs::path dir = config_dir / "scenarios";
  std::error_code ec;
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(dir, ec))
    if (e.path().extension() == ".json") files.push_back(e.path());
  std::sort(files.begin(), files.end());
  for (const auto& f : files) {
    auto s = raf::sim::Scenario::load(f, config_dir);
    if (!s) {
      std::cout << f.string() << ": " << s.error().message << "\n";
      continue;
    }
    const auto in = s->intrinsics();
    std::cout << f.string() << ": " << s->name() << ", " << s->frame_count() << " frames at "
              << s->fps() << " fps, " << in.width << "x" << in.height << "\n";
  }
  return files.empty() ? 1 : 0;
}

bool write_frame(const fs::path& out_dir, const std::string& stem, const std::string& ext,
                 int jpeg_quality, const raf::sim::SimFrame& frame) {
  const fs::path image = out_dir / (stem + "." + ext);
  std::vector<int> params;
  // Fast PNG compression: the files are scratch data and zlib's default
  // level costs more than rendering a frame.
  params = ext == "jpg" ? std::vector<int>{cv::IMWRITE_JPEG_QUALITY, jpeg_quality}
                        : std::vector<int>{cv::IMWRITE_PNG_COMPRESSION, 1};
  if (!cv::imwrite(image.string(), frame.image, params)) return false;
  std::ofstream truth(out_dir / (stem + ".json"));
  truth << raf::sim::to_json(frame.truth).dump(1) << "\n";
  return bool(truth);
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"raf-sim: synthetic frames of the Robot@Factory field with ground truth"};
  raf::CommonOptions common;
  raf::add_common_options(app, common);
  std::string scenario_file, out_dir = "raf-sim-out";
  bool noiseless = false, list = false, realtime = false;
  std::int64_t max_frames = -1, first = 0;
  app.add_option("--scenario", scenario_file,
                 "scenario JSON (default: <config>/scenarios/paper-static-binned.json)");
  app.add_option("--out", out_dir, "output folder for frames, ground truth and timestamps.txt");
  app.add_flag("--noiseless", noiseless,
               "no noise, blur, vignetting, uneven light, shadows or JPEG");
  app.add_option("--frames", max_frames, "render at most N frames");
  app.add_option("--first", first, "first frame index to render");
  app.add_flag("--realtime", realtime, "pace the output at the scenario's frame rate");
  app.add_flag("--list", list, "list the shipped scenarios and exit");
  CLI11_PARSE(app, argc, argv);
  if (!raf::setup_logging(common.log_level)) {
    std::cerr << "raf-sim: bad --log-level '" << common.log_level << "'\n";
    return 2;
  }
  raf::install_shutdown_handlers();
  const fs::path config_dir = raf::find_config_dir(common.config_dir);
  if (list) return list_scenarios(config_dir);
  if (scenario_file.empty())
    scenario_file = (config_dir / "scenarios" / "paper-static-binned.json").string();

  auto field = raf::load_field(config_dir / "field.json");
  auto parts = raf::load_parts(config_dir / "parts.json");
  if (!field || !parts) {
    spdlog::error("{}", !field ? field.error().message : parts.error().message);
    return 1;
  }
  auto scenario = raf::sim::Scenario::load(scenario_file, config_dir);
  if (!scenario) {
    spdlog::error("{}", scenario.error().message);
    return 1;
  }
  std::error_code ec;
  fs::create_directories(out_dir, ec);
  if (ec) {
    spdlog::error("{}: cannot create folder: {}", out_dir, ec.message());
    return 1;
  }
  raf::sim::FieldRenderer renderer(*field, *parts);
  const std::int64_t total = scenario->frame_count();
  const std::int64_t last = max_frames < 0 ? total : std::min(total, first + max_frames);
  const std::string ext = scenario->image_format();
  std::ofstream stamps(fs::path(out_dir) / "timestamps.txt");
  const auto start = std::chrono::steady_clock::now();
  spdlog::info("{}: frames {}..{} of {} to {}", scenario_file, first, last - 1, total, out_dir);
  for (std::int64_t i = first; i < last && !raf::shutdown_requested(); ++i) {
    if (realtime) {
      const auto due = start + std::chrono::nanoseconds(scenario->t_capture_ns(i - first));
      while (std::chrono::steady_clock::now() < due && !raf::shutdown_requested())
        std::this_thread::sleep_for(std::min<std::chrono::nanoseconds>(
            due - std::chrono::steady_clock::now(), std::chrono::milliseconds(50)));
    }
    const raf::sim::SimFrame frame = renderer.render(*scenario, i, noiseless);
    const std::string stem = frame_stem(i);
    if (!write_frame(out_dir, stem, ext, scenario->jpeg_quality(), frame)) {
      spdlog::error("{}: cannot write frame {}", out_dir, i);
      return 1;
    }
    stamps << stem << "." << ext << " " << frame.truth.t_capture_ns << "\n" << std::flush;
    int visible = 0;
    for (const auto& p : frame.truth.parts) visible += p.visible;
    const double elapsed =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    std::cerr << "\rraf-sim: frame " << (i + 1) << "/" << last << ", " << visible
              << " parts visible, " << (i + 1 - first) / std::max(elapsed, 1e-9) << " fps   "
              << std::flush;
  }
  std::cerr << "\n";
  return 0;
}
