// The hard simulated set (hard_set.hpp: small part markers at the far end
// of a binned frame, parts moving during the exposure, glare, dim corners,
// JPEG q80; four camera poses, six frames each): the detector with the
// rescue finds at least 20 points more of the measurable visible part
// markers than plain cv::aruco::detectMarkers, and no false id.
#include <gtest/gtest.h>

#include <cstdio>
#include <opencv2/imgproc.hpp>

#include "hard_set.hpp"
#include "raf/camera/dictionary.hpp"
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

}  // namespace
}  // namespace raf::camera
