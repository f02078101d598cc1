// The hard simulated set (hard_set.hpp: small part markers at the far end
// of a binned frame, parts moving during the exposure, glare, dim corners,
// JPEG q80; four camera poses, six frames each): the detector with the
// rescue finds at least 20 points more of the measurable visible part
// markers than plain cv::aruco::detectMarkers, and no false id.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <opencv2/imgproc.hpp>
#include <optional>

#include "hard_set.hpp"
#include "raf/camera/dictionary.hpp"
#include "raf/camera/pipeline.hpp"
#include "test_data.hpp"

namespace raf::camera {
namespace {

TEST(RescueAccuracy, HardSetFoundRateAndNoFalseIds) {
  const auto config = test::config_dir();
  const auto dict = dictionary_by_name(test::shipped_field().dictionary).value();
  const int cells = dict->markerSize + 2;
  sim::FieldRenderer renderer(test::shipped_field(), test::shipped_parts());
  hard::Score plain, without, with;
  for (const hard::Pose& pose : hard::poses()) {
    auto s = hard::scenario(config, pose);
    ASSERT_TRUE(s.ok()) << s.error().message;
    hard::FullSearches det(dict);
    hard::Score p, w, r;
    for (std::int64_t i = 0; i < s->frame_count(); ++i) {
      const sim::SimFrame f = renderer.render(*s, i);
      cv::Mat gray;
      cv::cvtColor(f.image, gray, cv::COLOR_BGR2GRAY);
      hard::score(f.truth, hard::plain_detect(gray, dict), cells, p);
      hard::score(f.truth, det.without.detect(gray, 0).markers, cells, w);
      hard::score(f.truth, det.with.detect(gray, 0).markers, cells, r);
    }
    std::printf("  eye (%.0f, %.0f, %.0f): plain %d/%d, detector %d/%d, with rescue %d/%d\n",
                pose.eye[0], pose.eye[1], pose.eye[2], p.found, p.measurable, w.found, w.measurable,
                r.found, r.measurable);
    for (auto [total, one] :
         {std::pair(&plain, &p), std::pair(&without, &w), std::pair(&with, &r)}) {
      total->measurable += one->measurable;
      total->found += one->found;
      total->detections += one->detections;
      total->false_ids += one->false_ids;
    }
  }
  std::printf(
      "  hard set: plain detectMarkers %d/%d (%.1f %%), detector without rescue %d/%d (%.1f %%), "
      "with rescue %d/%d (%.1f %%); false ids %d / %d / %d of %d / %d / %d detections\n",
      plain.found, plain.measurable, 100 * plain.rate(), without.found, without.measurable,
      100 * without.rate(), with.found, with.measurable, 100 * with.rate(), plain.false_ids,
      without.false_ids, with.false_ids, plain.detections, without.detections, with.detections);
  ASSERT_GE(with.measurable, 60);
  EXPECT_GE(with.rate(), plain.rate() + 0.20);
  EXPECT_GE(with.rate(), without.rate());
  EXPECT_EQ(with.false_ids, 0);
}

// The part-corner gate (a part whose marker corners lie off a square of its
// size is not reported) on the same hard set, through the whole pipeline:
// what it sets aside are sightings far worse than the ones it keeps, and it
// costs few of the measurable visible parts the pipeline reports without it.
TEST(RescueAccuracy, ThePartCornerGateSetsAsideOnlyFarWorseSightings) {
  const auto config = test::config_dir();
  const auto dict = dictionary_by_name(test::shipped_field().dictionary).value();
  const int cells = dict->markerSize + 2;
  sim::FieldRenderer renderer(test::shipped_field(), test::shipped_parts());
  int measurable = 0, kept = 0, set_aside = 0;
  std::vector<double> kept_mm, set_aside_mm;
  for (const hard::Pose& pose : hard::poses()) {
    auto s = hard::scenario(config, pose);
    ASSERT_TRUE(s.ok()) << s.error().message;
    auto make = [&](double gate_px) {
      PipelineSettings settings;
      settings.smoothing_enabled = false;
      settings.part_corners.min_px = gate_px;
      return std::move(CameraPipeline::create(test::shipped_field(), test::shipped_parts(),
                                              s->intrinsics(), settings)
                           .value());
    };
    auto gated = make(PartCornerGate{}.min_px), open = make(0);
    for (std::int64_t i = 0; i < s->frame_count(); ++i) {
      const sim::SimFrame f = renderer.render(*s, i);
      const auto with = gated->analyse(f.image, i, f.truth.t_capture_ns);
      const auto without = open->analyse(f.image, i, f.truth.t_capture_ns);
      for (const auto& t : f.truth.parts) {
        if (!t.visible || !hard::measurable(t.corners_px, cells)) continue;
        ++measurable;
        auto error_of = [&](const FrameResult& r) -> std::optional<double> {
          for (const auto& p : r.parts)
            if (p.id == t.id) return std::hypot(p.measured.x_mm - t.x_mm, p.measured.y_mm - t.y_mm);
          return std::nullopt;
        };
        const auto open_error = error_of(without);
        if (!open_error) continue;
        if (error_of(with)) {
          ++kept;
          kept_mm.push_back(*open_error);
        } else {
          ++set_aside;
          set_aside_mm.push_back(*open_error);
        }
      }
    }
  }
  auto median = [](std::vector<double> v) {
    if (v.empty()) return 0.0;
    std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2), v.end());
    return v[v.size() / 2];
  };
  std::printf(
      "  hard set, %d measurable visible parts: reported %d, set aside by the gate %d; "
      "error median kept %.2f mm, set aside %.2f mm\n",
      measurable, kept + set_aside, set_aside, median(kept_mm), median(set_aside_mm));
  ASSERT_GE(kept + set_aside, 60);
  EXPECT_LE(set_aside, (kept + set_aside) / 50) << "the gate costs more than 2 % of the sightings";
  if (!set_aside_mm.empty()) {
    EXPECT_GT(median(set_aside_mm), 2 * median(kept_mm));
  }
}

}  // namespace
}  // namespace raf::camera
