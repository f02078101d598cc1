// bench_rescue: what reading cv::aruco's rejected candidates again
// (MarkerRescue) adds and costs.
//
// 1. The hard simulated set (tests/camera/hard_set.hpp): found rate of the
//    visible part markers whose cells are >= 3 px, and false ids, for plain
//    cv::aruco::detectMarkers, the detector's full search without the rescue
//    and with it, on every frame.
// 2. Normal frames (paper-static-binned, paper-static): the full search's
//    time with the rescue against without, interleaved frame by frame in the
//    same run, and whether both find the same markers.
#include <CLI/CLI.hpp>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <set>

#include "hard_set.hpp"
#include "raf/camera/dictionary.hpp"

namespace fs = std::filesystem;
using namespace raf;
using namespace raf::camera;

namespace {

double ms_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

template <class Fn>
std::vector<DetectedMarker> timed(Fn&& fn, double& total_ms) {
  const auto t0 = std::chrono::steady_clock::now();
  auto out = fn();
  total_ms += ms_since(t0);
  return out;
}

// A crop around a part marker, enlarged 4x, for looking at what was missed.
void dump_crop(const fs::path& dir, const cv::Mat& gray, const sim::PartTruth& p,
               const std::string& name) {
  const cv::Point2d c = hard::centre(p.corners_px);
  const int half = int(hard::side(p.corners_px)) + 6;
  const cv::Rect r = cv::Rect(int(c.x) - half, int(c.y) - half, 2 * half, 2 * half) &
                     cv::Rect(0, 0, gray.cols, gray.rows);
  cv::Mat big;
  cv::resize(gray(r), big, cv::Size(), 4, 4, cv::INTER_NEAREST);
  cv::imwrite((dir / (name + ".png")).string(), big);
}

int hard_set(const fs::path& config, const cv::Ptr<cv::aruco::Dictionary>& dict,
             hard::FullSearches& det, int frames, const std::string& dump) {
  sim::FieldRenderer renderer(load_field(config / "field.json").value(),
                              load_parts(config / "parts.json").value());
  const int cells = dict->markerSize + 2;
  hard::Score plain, without, with;
  double t_plain = 0, t_without = 0, t_with = 0;
  int n = 0;
  if (!dump.empty()) fs::create_directories(dump);
  std::printf("hard set (config/scenarios/hard-binned.json, %zu poses x %d frames, 1640x1232)\n",
              hard::poses().size(), frames);
  for (const hard::Pose& pose : hard::poses()) {
    auto s = hard::scenario(config, pose);
    if (!s) {
      std::fprintf(stderr, "error: %s\n", s.error().message.c_str());
      return 1;
    }
    for (std::int64_t i = 0; i < std::min<std::int64_t>(frames, s->frame_count()); ++i) {
      const sim::SimFrame f = renderer.render(*s, i);
      cv::Mat gray;
      cv::cvtColor(f.image, gray, cv::COLOR_BGR2GRAY);
      const auto a = timed([&] { return hard::plain_detect(gray, dict); }, t_plain);
      const auto b = timed([&] { return det.without.detect(gray, 0).markers; }, t_without);
      const auto c = timed([&] { return det.with.detect(gray, 0).markers; }, t_with);
      ++n;
      hard::score(f.truth, a, cells, plain);
      hard::score(f.truth, b, cells, without);
      hard::score(f.truth, c, cells, with);
      if (dump.empty()) continue;
      for (const auto& p : f.truth.parts) {
        if (!p.visible || !hard::measurable(p.corners_px, cells)) continue;
        auto has = [&](const std::vector<DetectedMarker>& v) {
          return std::any_of(v.begin(), v.end(),
                             [&](const DetectedMarker& d) { return d.id == p.id; });
        };
        const std::string tag = std::string(has(a) ? "P" : "p") + (has(c) ? "R" : "r");
        if (!has(c)) {
          // Why: the candidates near it that plain cv::aruco rejects, read again.
          std::vector<std::vector<cv::Point2f>> corners, rejected;
          std::vector<int> ids;
          auto params = cv::aruco::DetectorParameters::create();
          cv::aruco::detectMarkers(gray, dict, corners, ids, params, rejected);
          const MarkerRescue reader(dict);
          std::printf("  missed: pose %d frame %lld part %d (%.0f px):", pose.seed, (long long)i,
                      p.id, hard::side(p.corners_px));
          for (const auto& q : rejected) {
            const cv::Point2f qc = (q[0] + q[1] + q[2] + q[3]) * 0.25f;
            if (cv::norm(cv::Point2d(qc) - hard::centre(p.corners_px)) >
                0.5 * hard::side(p.corners_px))
              continue;
            const QuadReading r = reader.read(gray, {q[0], q[1], q[2], q[3]});
            std::printf(" [%s id %d errors %d second %d contrast %.0f]",
                        to_string(r.outcome).c_str(), r.id, r.bit_errors, r.second_best,
                        r.contrast);
          }
          std::printf("\n");
        }
        dump_crop(dump, gray, p,
                  "seed" + std::to_string(pose.seed) + "_f" + std::to_string(i) + "_id" +
                      std::to_string(p.id) + "_" + tag);
      }
    }
  }
  auto row = [&](const char* what, const hard::Score& s, double ms) {
    std::printf("| %s | %d / %d | %.1f %% | %d of %d | %.0f ms |\n", what, s.found, s.measurable,
                100 * s.rate(), s.false_ids, s.detections, ms / std::max(1, n));
  };
  std::printf("| detector | found | rate | false ids | time per frame |\n|---|---|---|---|---|\n");
  row("plain detectMarkers", plain, t_plain);
  row("full search, no rescue", without, t_without);
  row("full search + rescue", with, t_with);
  std::printf("rescue - plain: %+.1f points\n", 100 * (with.rate() - plain.rate()));
  return 0;
}

// The rescue's cost on frames where it finds nothing new: the same frames
// through the full search with and without it, alternating.
int normal_frames(const fs::path& config, hard::FullSearches& det, int frames) {
  sim::FieldRenderer renderer(load_field(config / "field.json").value(),
                              load_parts(config / "parts.json").value());
  std::printf("\nnormal frames: full search with the rescue vs without, interleaved\n");
  std::printf(
      "| scenario | without | with | ratio | markers without / with |\n|---|---|---|---|---|\n");
  for (const char* name : {"paper-static-binned.json", "paper-static.json", "round3.json"}) {
    auto s = sim::Scenario::load(config / "scenarios" / name, config);
    if (!s) {
      std::fprintf(stderr, "error: %s\n", s.error().message.c_str());
      return 1;
    }
    double t_with = 0, t_without = 0;
    std::size_t m_with = 0, m_without = 0;
    const std::int64_t step = std::max<std::int64_t>(1, s->frame_count() / frames);
    int n = 0;
    for (std::int64_t i = 0; i < s->frame_count() && n < frames; i += step, ++n) {
      const sim::SimFrame f = renderer.render(*s, i);
      cv::Mat gray;
      cv::cvtColor(f.image, gray, cv::COLOR_BGR2GRAY);
      // Alternate which goes first, so that neither always has warm caches.
      if (n % 2) {
        m_with += timed([&] { return det.with.detect(gray, 0).markers; }, t_with).size();
        m_without += timed([&] { return det.without.detect(gray, 0).markers; }, t_without).size();
      } else {
        m_without += timed([&] { return det.without.detect(gray, 0).markers; }, t_without).size();
        m_with += timed([&] { return det.with.detect(gray, 0).markers; }, t_with).size();
      }
    }
    std::printf("| %s (%dx%d, %d frames) | %.1f ms | %.1f ms | x%.3f | %zu / %zu |\n", name,
                s->intrinsics().width, s->intrinsics().height, n, t_without / n, t_with / n,
                t_with / t_without, m_without, m_with);
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"bench_rescue: what re-reading rejected ArUco candidates adds and costs"};
  bool quick = false;
  std::string dump;
  app.add_flag("--quick", quick, "fewer frames (3 per pose, 2 per normal scenario)");
  int full_width = DetectorSettings{}.full_search_max_width;
  app.add_option("--full-search-max-width", full_width,
                 "The full search's image at most this wide (the detector's default otherwise)");
  app.add_option("--dump", dump, "write 4x crops of every measurable part marker to this folder");
  CLI11_PARSE(app, argc, argv);
  const fs::path config = fs::path(RAF_SOURCE_DIR) / "config";
  const auto dict =
      dictionary_by_name(load_field(config / "field.json").value().dictionary).value();
  // A full search on every frame keeps no state between frames: one pair for every set.
  hard::FullSearches det(dict, full_width);
  if (int rc = hard_set(config, dict, det, quick ? 3 : 6, dump)) return rc;
  return normal_frames(config, det, quick ? 2 : 6);
}
