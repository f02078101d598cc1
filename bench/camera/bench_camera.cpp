// bench_camera: per-frame time and detection rate of the raf-camera pipeline
// against plain cv::aruco::detectMarkers with default parameters, on the
// same raf-sim frames, at 3280x2464 and 1640x1232. Reported as ratios from
// one run (never as absolute pass/fail times).
//
//   bench_camera [--quick | --check] [--frames N] [--renders N] [--plain-frames N] [--config DIR]
//
// --check is the ctest: 3 renders per resolution (each with its own noise:
// a sequence of one render repeated flatters the tracker), the pipeline on
// 10 frames with plain detectMarkers on every third of them (up to seconds
// each at 8 MP), no full-search-every-frame run; exit 1 when a target is not
// met. Plain detectMarkers always runs between the pipeline's frames, so
// that both see the same load of the shared machine.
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
using Json = nlohmann::json;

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
  int frames = 0;
  double rate() const { return expected ? double(found) / expected : 0; }
};

int count_found(const std::set<int>& expected, const std::vector<int>& ids) {
  int n = 0;
  for (int id : std::set<int>(ids.begin(), ids.end())) n += expected.count(id);
  return n;
}

double ms_since(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

// Plain detectMarkers on one frame, added to `r` (time and detections).
void plain_detect(const cv::Mat& gray, const std::set<int>& truth,
                  const cv::Ptr<cv::aruco::Dictionary>& dict, Run& r) {
  static const auto params = cv::aruco::DetectorParameters::create();
  std::vector<std::vector<cv::Point2f>> corners;
  std::vector<int> ids;
  const auto t0 = Clock::now();
  cv::aruco::detectMarkers(gray, dict, corners, ids, params);
  r.ms_per_frame += ms_since(t0);  // a sum until the end of the run
  r.found += count_found(truth, ids);
  r.expected += int(truth.size());
  ++r.frames;
}

struct Inputs {
  const std::vector<cv::Mat>& images;
  const std::vector<cv::Mat>& grays;
  const std::vector<std::set<int>>& truth;
};

// The frames of one resolution, in order, through one pipeline. When
// `plain` is given, plain detectMarkers runs on every `plain_every`-th frame
// between the pipeline's frames: both are timed in the same seconds, so a
// change of the machine's load (it is shared) moves both alike.
Run pipeline_run(const std::string& name, const Inputs& in, const Field& field,
                 const PartsConfig& parts, const Intrinsics& k, DetectorSettings ds,
                 Run* plain = nullptr, std::size_t plain_every = 1,
                 const cv::Ptr<cv::aruco::Dictionary>& dict = nullptr) {
  Run r{name};
  PipelineSettings ps;
  ps.detector = ds;
  auto pipeline = CameraPipeline::create(field, parts, k, ps).value();
  for (std::size_t i = 0; i < in.images.size(); ++i) {
    const auto t0 = Clock::now();
    const auto d = pipeline->process(in.images[i], std::int64_t(i), std::int64_t(i) * 100'000'000);
    r.ms_per_frame += ms_since(t0);
    std::vector<int> ids;
    for (const auto& m : d.markers) ids.push_back(m.id);
    r.found += count_found(in.truth[i], ids);
    r.expected += int(in.truth[i].size());
    ++r.frames;
    if (plain && i % plain_every == 0) plain_detect(in.grays[i], in.truth[i], dict, *plain);
  }
  r.ms_per_frame /= std::max(r.frames, 1);
  if (plain) plain->ms_per_frame /= std::max(plain->frames, 1);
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
  bool quick = false, check = false;
  int frames = 30, renders = 6, plain_frames = 0;
  std::string config = std::string(RAF_SOURCE_DIR) + "/config";
  app.add_flag("--quick", quick, "For a test: 15 frames cycled from 3 renders");
  app.add_option("--frames", frames, "Frames per resolution (two full searches in 30)");
  app.add_option("--renders", renders,
                 "Distinct rendered frames (8 MP renders are slow); the sequence cycles them");
  app.add_option("--plain-frames", plain_frames,
                 "Time plain detectMarkers on about N frames spread over the run (0: all)");
  app.add_option("--config", config, "Configuration folder");
  app.add_flag(
      "--check", check,
      "For ctest: 1 render, 10 pipeline frames, 2 plain frames, no full-search-every-frame "
      "run; exit 1 unless the targets are met");
  CLI11_PARSE(app, argc, argv);
  if (quick) frames = 15, renders = 3;
  // Fewer frames than the full-search period (15) weigh the full search more,
  // so the ratio --check sees is, if anything, below the steady state's.
  if (check) frames = 10, renders = 3, plain_frames = 3;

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
    const Inputs in{images, grays, truth};
    DetectorSettings no_tracking;
    no_tracking.tracking = false;
    const Run full = check ? Run{"pipeline, decimated full search every frame (not run)"}
                           : pipeline_run("pipeline, decimated full search every frame", in, field,
                                          parts, k, no_tracking);
    Run plain{"plain detectMarkers (default parameters)"};
    const std::size_t plain_every =
        plain_frames > 0 ? std::max<std::size_t>(1, images.size() / std::size_t(plain_frames)) : 1;
    const Run tracked = pipeline_run("pipeline (tracking, full search every 15 frames)", in, field,
                                     parts, k, DetectorSettings{}, &plain, plain_every, dict);
    std::printf("\n%s, %dx%d, %zu frames (%d renders)\n", scenario_name.c_str(), k.image_size.width,
                k.image_size.height, images.size(), renders);
    for (const Run* r : std::initializer_list<const Run*>{&plain, &full, &tracked}) {
      if (r->frames == 0) continue;
      std::printf(
          "  %-52s %9.1f ms/frame over %2d  detection %5.1f %% (%d/%d)  full searches %d  "
          "speed-up x%.1f\n",
          r->name.c_str(), r->ms_per_frame, r->frames, 100 * r->rate(), r->found, r->expected,
          r->full_searches, plain.ms_per_frame / r->ms_per_frame);
    }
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
                      {"full_search_ms", full.frames ? Json(full.ms_per_frame) : Json()},
                      {"full_search_rate", full.frames ? Json(full.rate()) : Json()},
                      {"pipeline_ms", tracked.ms_per_frame},
                      {"pipeline_rate", tracked.rate()},
                      {"speedup", plain.ms_per_frame / tracked.ms_per_frame},
                      {"target", target},
                      {"met", ok}});
  }
  std::printf("\n%s\n", report.dump().c_str());
  return all_ok ? 0 : 1;
}
