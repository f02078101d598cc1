// raf-sim-plates: writes the paper's sweep of MechaTag plate images, each with
// its ground truth as JSON beside it (NAME.png + NAME.json).
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <sstream>

#include "raf/json_file.hpp"
#include "raf/runtime.hpp"
#include "raf/sim/plate.hpp"

namespace {

std::vector<std::string> split(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream in(s);
  for (std::string item; std::getline(in, item, ',');)
    if (!item.empty()) out.push_back(item);
  return out;
}

std::string image_name(const std::string& case_name, const raf::sim::SweepPoint& p) {
  std::ostringstream n;
  n << case_name << "_" << p.sweep << "_" << (p.value < 0 ? "m" : "p")
    << static_cast<int>(std::abs(p.value));
  return n.str();
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app("raf-sim-plates: MechaTag plate images over the paper's sweeps, with ground truth");
  raf::CommonOptions common;
  raf::add_common_options(app, common);
  std::string out_dir = "plates";
  std::string cases = "PTNI,PTI,PBNI,PBI,STNI,STI,SBNI,SBI";
  std::string sweeps = "distance,x,y,z";
  double read_noise = 0, shot_noise = 0;
  std::uint64_t seed = 1;
  int supersample = 8;
  bool hard = false;
  app.add_option("--out", out_dir, "Output folder")->capture_default_str();
  app.add_option("--cases", cases, "Comma-separated cases")->capture_default_str();
  app.add_option("--sweeps", sweeps, "Comma-separated sweeps: distance, x, y, z")
      ->capture_default_str();
  app.add_option("--read-noise", read_noise, "Read noise sigma (grey levels)");
  app.add_option("--shot-noise", shot_noise, "Shot noise variance per grey level");
  app.add_option("--seed", seed, "Noise seed")->capture_default_str();
  app.add_option("--supersample", supersample, "Samples per pixel side at edges")
      ->capture_default_str();
  app.add_flag("--hard", hard,
               "The hard effects: directional room light shadowed by the rim, PMMA saturated by "
               "the ring light, optical blur before the sensor clips");
  CLI11_PARSE(app, argc, argv);
  if (!raf::setup_logging(common.log_level)) return 2;
  raf::install_shutdown_handlers();

  const auto config_file = raf::find_config_dir(common.config_dir) / "mechatag.json";
  const auto cfg = raf::load_json_file(config_file);
  if (!cfg) {
    spdlog::error("{}", cfg.error().message);
    return 1;
  }
  const auto geometry = raf::sim::PlateGeometry::from_config(*cfg);
  if (!geometry) {
    spdlog::error("{}: {}", config_file.string(), geometry.error().message);
    return 1;
  }
  const auto camera = raf::sim::PlateCamera::from_config(*cfg);
  const double wd = cfg->value("camera", raf::Json::object()).value("working_distance_mm", 150.0);
  std::filesystem::create_directories(out_dir);
  const auto wanted_sweeps = split(sweeps);
  std::uint64_t index = 0;
  for (const auto& name : split(cases)) {
    const auto which = raf::sim::PlateCase::parse(name);
    if (!which) {
      spdlog::error("{}", which.error().message);
      return 2;
    }
    for (const auto& point : raf::sim::paper_sweep(wd)) {
      if (std::find(wanted_sweeps.begin(), wanted_sweeps.end(), point.sweep) == wanted_sweeps.end())
        continue;
      if (raf::shutdown_requested()) return 130;
      raf::sim::RenderOptions options{supersample, read_noise, shot_noise, seed + index++};
      options.hard = hard;
      auto img = raf::sim::render_plate(*geometry, *which, camera, point.pose, options);
      img.truth.sweep = point.sweep;
      img.truth.sweep_value = point.value;
      const auto base = std::filesystem::path(out_dir) / image_name(name, point);
      cv::imwrite(base.string() + ".png", img.image);
      std::ofstream(base.string() + ".json") << raf::sim::to_json(img.truth).dump(2) << "\n";
      spdlog::info("wrote {}.png", base.string());
    }
  }
  return 0;
}
