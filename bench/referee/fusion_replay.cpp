// fusion_replay: a two-camera demo folder (scripts/demo --cameras 2 --out
// DIR) replayed through the referee's fusion, offline, against the
// simulator's truth frames the demo rendered (DIR/truth-cam0): each
// camera's mean error, the fused mean error and the plain mean of the two
// cameras' readings, on the frames both cameras and the truth have, in all
// and split into the parts at rest and the parts carried. The same data
// through two builds compares two fusions on equal terms. The fused
// position at a frame is the one after every frame stamped up to its stamp
// (both cameras' frames of one simulated instant, when they stamp it
// alike). With --scenario the truth is that of every frame, from the
// scenario itself, not only of the few frames the demo rendered: the parts
// carried are a few samples of the rendered frames, hundreds of these.
#include <CLI/CLI.hpp>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>

#include "raf/referee/fusion.hpp"
#include "raf/sim/field_sim.hpp"

namespace {

using raf::proto::Detections;
using raf::referee::Vec2d;
using Json = nlohmann::json;
using Truth = std::map<std::int64_t, std::map<int, Vec2d>>;  // frame -> part -> true position

std::vector<Detections> read_tap(const std::filesystem::path& file) {
  std::vector<Detections> out;
  std::ifstream in(file);
  std::string line;
  while (std::getline(in, line)) {
    const auto r = Json::parse(line, nullptr, false);
    if (r.is_discarded() || r.value("topic", "") != "detections") continue;
    out.push_back(r.at("msg").get<Detections>());
  }
  return out;
}

Truth read_truth(const std::filesystem::path& dir) {
  Truth out;
  for (const auto& e : std::filesystem::directory_iterator(dir)) {
    if (e.path().extension() != ".json") continue;
    std::ifstream in(e.path());
    const auto t = Json::parse(in);
    for (const auto& p : t.at("parts")) {
      out[t.at("frame").get<std::int64_t>()][p.at("id").get<int>()] =
          Vec2d(p.at("x_mm").get<double>(), p.at("y_mm").get<double>());
    }
  }
  return out;
}

// The truth of the frames given and of the frames on either side (which
// tell a part at rest from a part carried).
std::optional<Truth> scenario_truth(const std::filesystem::path& file,
                                    const std::filesystem::path& config_dir,
                                    const std::vector<std::int64_t>& frames) {
  auto scenario = raf::sim::Scenario::load(file, config_dir);
  if (!scenario) {
    std::fprintf(stderr, "%s\n", scenario.error().message.c_str());
    return std::nullopt;
  }
  Truth out;
  for (const auto frame : frames) {
    for (auto f = std::max<std::int64_t>(0, frame - 1);
         f <= std::min(frame + 1, scenario->frame_count() - 1); ++f) {
      if (out.count(f)) continue;
      for (const auto& p : scenario->parts_at(f)) out[f][p.id] = Vec2d(p.x_mm, p.y_mm);
    }
  }
  return out;
}

std::optional<Vec2d> raw_of(const Detections& d, int id) {
  for (const auto& p : d.parts) {
    if (p.id == id && p.smoothing != "invalid") {
      return Vec2d(p.raw_x_mm.value_or(p.x_mm), p.raw_y_mm.value_or(p.y_mm));
    }
  }
  return std::nullopt;
}

// Mean errors of each source over a set of samples.
struct Errors {
  int n = 0;
  double cam0 = 0, cam1 = 0, fused = 0, mean_of_two = 0;
  void add(double e0, double e1, double ef, double em) {
    ++n;
    cam0 += e0;
    cam1 += e1;
    fused += ef;
    mean_of_two += em;
  }
  void merge(const Errors& o) {
    n += o.n;
    cam0 += o.cam0;
    cam1 += o.cam1;
    fused += o.fused;
    mean_of_two += o.mean_of_two;
  }
  Json json() const {
    const auto mm = [this](double sum) { return n ? std::round(sum / n * 1e4) / 1e4 : 0.0; };
    return {{"samples", n},
            {"cam0_mm", mm(cam0)},
            {"cam1_mm", mm(cam1)},
            {"fused_mm", mm(fused)},
            {"mean_of_two_mm", mm(mean_of_two)}};
  }
};

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"A two-camera demo folder replayed through the referee's fusion, against the truth"};
  std::filesystem::path dir;
  double height_sigma_mm = raf::referee::TrackerSettings{}.height_sigma_mm;
  double skip_mm = 5;
  std::filesystem::path scenario;
  bool list_carried = false;
  app.add_option("dir", dir, "the demo's --out folder")->required()->check(CLI::ExistingDirectory);
  app.add_option("--scenario", scenario,
                 "the truth of every frame from this scenario (the first camera's view, e.g. "
                 "DIR/config/scenarios/round3.json) instead of the frames the demo rendered")
      ->check(CLI::ExistingFile);
  app.add_option("--height-sigma-mm", height_sigma_mm, "the parts' height known to within");
  app.add_option("--skip-mm", skip_mm,
                 "leave out a fused error beyond this (a part moved between the two views' "
                 "frames: the demo paces its cameras apart)");
  app.add_flag("--list-carried", list_carried, "a line for each sample of a carried part");
  CLI11_PARSE(app, argc, argv);

  auto all = read_tap(dir / "detections.jsonl");
  std::map<std::int64_t, Detections> second;
  for (auto& d : read_tap(dir / "detections-cam1.jsonl")) {
    second[d.frame] = d;
    all.push_back(d);
  }
  std::stable_sort(all.begin(), all.end(),
                   [](const auto& a, const auto& b) { return a.t_capture_ns < b.t_capture_ns; });
  Truth truth;
  if (scenario.empty()) {
    truth = read_truth(dir / "truth-cam0");
  } else {
    std::vector<std::int64_t> frames;
    for (const auto& d : all) {
      if (d.camera_id == "cam0" && second.count(d.frame)) frames.push_back(d.frame);
    }
    auto from_scenario = scenario_truth(scenario, dir / "config", frames);
    if (!from_scenario) return 1;
    truth = std::move(*from_scenario);
  }

  raf::referee::FusionSettings settings;
  settings.tracker.height_sigma_mm = height_sigma_mm;
  raf::referee::Fusion fusion(settings);
  // At rest: the truth has the part where it is at the truth frame before
  // or after (the demo renders the truth only now and then); carried: not.
  const auto at_rest = [&](decltype(truth)::const_iterator here, int id, const Vec2d& t) {
    const auto same = [&](decltype(truth)::const_iterator it) {
      const auto p = it->second.find(id);
      return p != it->second.end() && (p->second - t).norm() < 1e-6;
    };
    return (here != truth.begin() && same(std::prev(here))) ||
           (std::next(here) != truth.end() && same(std::next(here)));
  };
  std::array<Errors, 2> split;  // at rest, carried
  int skipped = 0;
  std::size_t added = 0;
  for (const auto& d : all) {
    // One host: the capture stamps are already the referee's time.
    for (; added < all.size() && all[added].t_capture_ns <= d.t_capture_ns; ++added) {
      fusion.add(raf::referee::camera_frame(all[added], all[added].t_capture_ns, settings));
    }
    const auto at = truth.find(d.frame);
    const auto other = second.find(d.frame);
    if (d.camera_id != "cam0" || at == truth.end() || other == second.end()) continue;
    for (const auto& [id, t] : at->second) {
      const auto a = raw_of(d, id), b = raw_of(other->second, id);
      const auto fused = fusion.part(id, d.t_capture_ns);
      if (!a || !b || !fused) continue;
      const double e = (fused->estimate.position - t).norm();
      if (e > skip_mm) {
        ++skipped;
        continue;
      }
      const bool rest = at_rest(at, id, t);
      split[rest ? 0 : 1].add((*a - t).norm(), (*b - t).norm(), e, ((*a + *b) / 2 - t).norm());
      if (!rest && list_carried) {
        std::printf(
            "carried: frame %lld part %d at %.0f mm/s: cam0 %.3f, cam1 %.3f, fused %.3f mm\n",
            static_cast<long long>(d.frame), id, fused->estimate.velocity.norm(), (*a - t).norm(),
            (*b - t).norm(), e);
      }
    }
  }
  Errors all_samples;
  for (const auto& e : split) all_samples.merge(e);
  const int n = all_samples.n;
  if (n == 0) {
    std::fprintf(stderr, "%s: no frame that both cameras and the truth have\n", dir.c_str());
    return 1;
  }
  Json out = all_samples.json();
  out["skipped"] = skipped;
  out["at_rest"] = split[0].json();
  out["carried"] = split[1].json();
  std::printf("%s\n", out.dump().c_str());
  return 0;
}
