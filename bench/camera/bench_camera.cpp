// bench_camera: per-frame time and detection rate of the raf-camera pipeline
// against plain cv::aruco::detectMarkers with default parameters, on the
// same raf-sim frames, at 3280x2464 and 1640x1232. Reported as ratios from
// one run (never as absolute pass/fail times).
//
//   bench_camera [--quick] [--frames N] [--config DIR]
#include <CLI/CLI.hpp>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>
#include <set>
#include <thread>

#include "raf/camera/dictionary.hpp"
#include "raf/camera/pipeline.hpp"
#include "raf/camera/sim_intrinsics.hpp"
#include "raf/sim/field_sim.hpp"

namespace {

using namespace raf;
using namespace raf::camera;
using Clock = std::chrono::steady_clock;

// The markers a detector should find in a frame: visible field and part markers.
std::set<int> expected_ids(const sim::FrameTruth& t) {
  std::set<int> ids;
  for (const auto& m : t.markers)
    if (m.visible) ids.insert(m.id);
  for (const auto& p : t.parts)
    if (p.visible) ids.insert(p.id);
  return ids;
}

struct Run {
  std::string name;
  double ms_per_frame = 0;
  int found = 0, expected = 0;
  int full_searches = 0;
  double rate() const { return expected ? double(found) / expected : 0; }
};

int count_found(const std::set<int>& expected, const std::vector<int>& ids) {
  int n = 0;
  for (int id : std::set<int>(ids.begin(), ids.end())) n += expected.count(id);
  return n;
}

Run plain_detect(const std::vector<cv::Mat>& grays, const std::vector<std::set<int>>& truth,
                 const cv::Ptr<cv::aruco::Dictionary>& dict) {
  Run r{"plain detectMarkers (default parameters)"};
  auto params = cv::aruco::DetectorParameters::create();
  const auto t0 = Clock::now();
  for (std::size_t i = 0; i < grays.size(); ++i) {
    std::vector<std::vector<cv::Point2f>> corners;
    std::vector<int> ids;
    cv::aruco::detectMarkers(grays[i], dict, corners, ids, params);
    r.found += count_found(truth[i], ids);
    r.expected += int(truth[i].size());
  }
  r.ms_per_frame =
      std::chrono::duration<double, std::milli>(Clock::now() - t0).count() / grays.size();
  return r;
}

Run pipeline_run(const std::string& name, const std::vector<cv::Mat>& frames,
                 const std::vector<std::set<int>>& truth, const Field& field,
                 const PartsConfig& parts, const Intrinsics& k, DetectorSettings ds) {
  Run r{name};
  PipelineSettings ps;
  ps.detector = ds;
  auto pipeline = CameraPipeline::create(field, parts, k, ps).value();
  const auto t0 = Clock::now();
  for (std::size_t i = 0; i < frames.size(); ++i) {
    const auto d = pipeline->process(frames[i], std::int64_t(i), std::int64_t(i) * 100'000'000);
    std::vector<int> ids;
    for (const auto& m : d.markers) ids.push_back(m.id);
    r.found += count_found(truth[i], ids);
    r.expected += int(truth[i].size());
  }
  r.ms_per_frame =
      std::chrono::duration<double, std::milli>(Clock::now() - t0).count() / frames.size();
  r.full_searches = pipeline->detector().full_searches();
  return r;
}

std::string cpu_model() {
  std::ifstream in("/proc/cpuinfo");
  std::string line;
  while (std::getline(in, line))
    if (line.rfind("model name", 0) == 0) return line.substr(line.find(':') + 2);
  return "unknown";
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"raf-camera pipeline vs plain cv::aruco::detectMarkers on raf-sim frames"};
  bool quick = false;
  int frames = 30, renders = 6;
  std::string config = std::string(RAF_SOURCE_DIR) + "/config";
  app.add_flag("--quick", quick, "For a test: 15 frames cycled from 3 renders");
  app.add_option("--frames", frames, "Frames per resolution (two full searches in 30)");
  app.add_option("--renders", renders,
                 "Distinct rendered frames (8 MP renders are slow); the sequence cycles them");
  app.add_option("--config", config, "Configuration folder");
  CLI11_PARSE(app, argc, argv);
  if (quick) frames = 15, renders = 3;

  auto field = load_field(config + "/field.json").value();
  auto parts = load_parts(config + "/parts.json").value();
  auto dict = dictionary_by_name(field.dictionary).value();
  std::printf("machine: %u threads (nproc), %s; OpenCV %s, %d OpenCV threads\n",
              std::thread::hardware_concurrency(), cpu_model().c_str(), CV_VERSION,
              cv::getNumThreads());
  nlohmann::json report = nlohmann::json::array();
  bool all_ok = true;
  for (const std::string scenario_name : {"paper-static.json", "paper-static-binned.json"}) {
    auto scenario = sim::Scenario::load(config + "/scenarios/" + scenario_name, config).value();
    sim::FieldRenderer renderer(field, parts);
    std::vector<cv::Mat> images, grays;
    std::vector<std::set<int>> truth;
    for (int i = 0; i < renders && i < scenario.frame_count(); ++i) {
      auto f = renderer.render(scenario, i);
      cv::Mat gray;
      cv::cvtColor(f.image, gray, cv::COLOR_BGR2GRAY);
      images.push_back(f.image), grays.push_back(gray), truth.push_back(expected_ids(f.truth));
    }
    // The static camera's sequence: the renders again and again (each has
    // its own noise), so the tracker meets its full search every 15 frames.
    for (int i = int(images.size()); i < frames; ++i)
      images.push_back(images[i % renders]), grays.push_back(grays[i % renders]),
          truth.push_back(truth[i % renders]);
    const auto k = to_intrinsics(scenario.intrinsics());
    const Run plain = plain_detect(grays, truth, dict);
    DetectorSettings no_tracking;
    no_tracking.tracking = false;
    const Run full = pipeline_run("pipeline, decimated full search every frame", images, truth,
                                  field, parts, k, no_tracking);
    const Run tracked = pipeline_run("pipeline (tracking, full search every 15 frames)", images,
                                     truth, field, parts, k, DetectorSettings{});
    std::printf("\n%s, %dx%d, %zu frames (%d renders)\n", scenario_name.c_str(), k.image_size.width,
                k.image_size.height, images.size(), renders);
    for (const Run* r : {&plain, &full, &tracked})
      std::printf(
          "  %-52s %9.1f ms/frame  detection %5.1f %% (%d/%d)  full searches %d  speed-up x%.1f\n",
          r->name.c_str(), r->ms_per_frame, 100 * r->rate(), r->found, r->expected,
          r->full_searches, plain.ms_per_frame / r->ms_per_frame);
    const double target = k.image_size.width > 2000 ? 20 : 5;
    const bool ok =
        plain.ms_per_frame / tracked.ms_per_frame >= target && tracked.rate() >= plain.rate();
    std::printf("  target x%.0f with no lower detection rate: %s\n", target,
                ok ? "met" : "NOT met");
    all_ok = all_ok && ok;
    report.push_back({{"scenario", scenario_name},
                      {"width", k.image_size.width},
                      {"frames", images.size()},
                      {"plain_ms", plain.ms_per_frame},
                      {"plain_rate", plain.rate()},
                      {"full_search_ms", full.ms_per_frame},
                      {"full_search_rate", full.rate()},
                      {"pipeline_ms", tracked.ms_per_frame},
                      {"pipeline_rate", tracked.rate()},
                      {"speedup", plain.ms_per_frame / tracked.ms_per_frame},
                      {"target", target},
                      {"met", ok}});
  }
  std::printf("\n%s\n", report.dump().c_str());
  return all_ok ? 0 : 1;
}
