// MarkerRescue: reads the markers it should, in the right orientation, and
// never reads a wrong id: random quads on real photos and on simulated
// frames, the candidates cv::aruco itself rejects there, markers of other
// dictionaries, and partly occluded markers. Each false-id test runs a few
// thousand trials and requires zero wrong ids: with none in N trials the
// rate is below 3 / N at 95 % confidence (the rule of three), which the
// test prints.
#include <gtest/gtest.h>

#include <cstdio>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <random>
#include <set>

#include "marker_patch.hpp"
#include "raf/camera/marker_detector.hpp"
#include "raf/camera/marker_rescue.hpp"
#include "raf/sim/field_sim.hpp"
#include "test_data.hpp"

namespace raf::camera {
namespace {

using test::marker_patch;
using test::PatchLook;
using test::random_quad;

cv::Ptr<cv::aruco::Dictionary> dict(cv::aruco::PREDEFINED_DICTIONARY_NAME name) {
  return cv::aruco::getPredefinedDictionary(name);
}

Quad shifted(const Quad& q, int k) {
  Quad out;
  for (int i = 0; i < 4; ++i) out[std::size_t(i)] = q[std::size_t((i + k) % 4)];
  return out;
}

double max_corner_error(const Quad& a, const Quad& b) {
  double e = 0;
  for (int i = 0; i < 4; ++i)
    e = std::max(e, double(cv::norm(a[std::size_t(i)] - b[std::size_t(i)])));
  return e;
}

void print_bound(const char* what, long trials) {
  std::printf("  %s: 0 false ids in %ld trials (rate < %.2g at 95 %%)\n", what, trials,
              3.0 / double(trials));
}

// Grey frames of the real photos shipped with the tests (and the shared
// ArUco photo when it is there).
std::vector<cv::Mat> real_photos() {
  std::vector<cv::Mat> out;
  const auto root = test::opencv_samples();
  for (const char* f : {"chessboard/left01.jpg", "chessboard/left05.jpg", "chessboard/left12.jpg",
                        "charuco/img_00.jpg", "charuco/img_02.jpg", "charuco/img_03.jpg",
                        "aruco/singlemarkersoriginal.jpg"}) {
    cv::Mat g = cv::imread((root / f).string(), cv::IMREAD_GRAYSCALE);
    if (!g.empty()) out.push_back(g);
  }
  return out;
}

TEST(MarkerRescue, DictionaryMarginIsKept) {
  const MarkerRescue r(dict(cv::aruco::DICT_5X5_100));
  std::printf("  DICT_5X5_100: minimum distance %d bits (all rotations), corrects %d\n",
              r.min_distance(), r.correctable_bits());
  EXPECT_GE(r.min_distance(), 3);
  EXPECT_EQ(r.correctable_bits(), 1);  // as cv::aruco's default (0.6 of maxCorrectionBits 3)
  // A dictionary whose code words are 1-2 bits apart corrects nothing.
  const MarkerRescue dense(dict(cv::aruco::DICT_4X4_1000));
  EXPECT_EQ(dense.correctable_bits(), std::max(0, std::min(1, (dense.min_distance() - 1) / 2)));
}

TEST(MarkerRescue, ReadsEveryIdInEveryOrientation) {
  const auto d = dict(cv::aruco::DICT_5X5_100);
  const MarkerRescue rescue(d);
  std::mt19937 rng(1);
  int read = 0, trials = 0;
  double worst = 0;
  for (int id = 0; id < 100; ++id)
    for (int k = 0; k < 4; ++k) {
      const Quad q = random_quad(34, 80, 0.08, rng);
      const auto p = marker_patch(d, id, q, 80, {0.7, 2, 0, 0, 0, 0}, rng);
      const QuadReading r = rescue.read(p.gray, shifted(q, k));
      ++trials;
      if (r.ok() && r.id == id) {
        ++read;
        worst = std::max(worst, max_corner_error(r.corners, q));
      }
      EXPECT_TRUE(!r.ok() || r.id == id) << "id " << id << " read as " << r.id;
    }
  std::printf("  %d of %d read, corners back in the marker's order (max error %.3g px)\n", read,
              trials, worst);
  EXPECT_EQ(read, trials);
  EXPECT_LT(worst, 1e-4);
  // The reversed winding reads the same marker (not its mirror image).
  const Quad q = random_quad(34, 80, 0.05, rng);
  const auto p = marker_patch(d, 7, q, 80, {}, rng);
  const QuadReading r = rescue.read(p.gray, {q[0], q[3], q[2], q[1]});
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r.id, 7);
  EXPECT_LT(max_corner_error(r.corners, q), 1e-4);
}

// Small, blurred, unevenly lit markers (cells 3.1-4.3 px, as at the far end
// of a binned frame): the rescue reads what cv::aruco's own decoding of the
// same patch misses, and never a wrong id.
TEST(MarkerRescue, ReadsSmallBlurredMarkersThatCvArucoRejects) {
  const auto d = dict(cv::aruco::DICT_5X5_100);
  const MarkerRescue rescue(d);
  std::mt19937 rng(2);
  std::uniform_real_distribution<double> side(22, 30), blur(0.8, 1.6), slope(0, 0.5);
  int trials = 0, read = 0, plain = 0, wrong = 0;
  for (int t = 0; t < 400; ++t) {
    const int id = t % 100;
    const Quad q = random_quad(side(rng), 64, 0.06, rng);
    const auto p = marker_patch(d, id, q, 64, {blur(rng), 3, 80, slope(rng), 0, 0}, rng);
    std::vector<std::vector<cv::Point2f>> corners;
    std::vector<int> ids;
    cv::aruco::detectMarkers(p.gray, d, corners, ids);
    plain += std::count(ids.begin(), ids.end(), id) > 0;
    // The quad as a detector's contour would give it: each corner off by up
    // to half a pixel.
    std::uniform_real_distribution<float> off(-0.5f, 0.5f);
    Quad noisy = q;
    for (auto& c : noisy) c += cv::Point2f(off(rng), off(rng));
    const QuadReading r = rescue.read_candidate(p.gray, noisy);
    ++trials;
    read += r.ok() && r.id == id;
    wrong += r.ok() && r.id != id;
  }
  std::printf("  %d trials: rescue reads %d, plain detectMarkers finds %d, wrong ids %d\n", trials,
              read, plain, wrong);
  EXPECT_EQ(wrong, 0);
  EXPECT_GE(read, plain);
  EXPECT_GE(read, trials * 9 / 10);
}

TEST(MarkerRescue, NoFalseIdOnRandomQuadsOverRealPhotos) {
  const auto photos = real_photos();
  ASSERT_GE(photos.size(), 6u);
  const MarkerRescue rescue(dict(cv::aruco::DICT_5X5_100));
  std::mt19937 rng(3);
  std::map<QuadReading::Outcome, long> outcomes;
  long trials = 0;
  for (const cv::Mat& g : photos) {
    std::uniform_real_distribution<double> x(0, g.cols), y(0, g.rows), side(12, 90);
    for (int t = 0; t < 5000; ++t) {
      Quad q = random_quad(side(rng), 0, 0.12, rng);
      const cv::Point2f at(float(x(rng)), float(y(rng)));
      for (auto& c : q) c += at;
      const QuadReading r = rescue.read_candidate(g, q);
      ++outcomes[r.outcome];
      ++trials;
      EXPECT_FALSE(r.ok()) << "id " << r.id;
    }
  }
  for (const auto& [o, n] : outcomes) std::printf("    %-26s %ld\n", to_string(o).c_str(), n);
  print_bound("random quads on real photos", trials);
}

// The quads cv::aruco finds and rejects on real photos (chessboard squares,
// the 6x6 markers of the ChArUco board and of the ArUco photo) are the
// candidates the detector hands to the rescue: none is a 5x5 marker.
TEST(MarkerRescue, NoFalseIdOnRejectedCandidatesOfRealPhotos) {
  const auto d = dict(cv::aruco::DICT_5X5_100);
  const MarkerRescue rescue(d);
  long trials = 0;
  std::mt19937 rng(4);
  for (const cv::Mat& g : real_photos()) {
    std::vector<std::vector<cv::Point2f>> corners, rejected;
    std::vector<int> ids;
    cv::aruco::detectMarkers(g, d, corners, ids, cv::aruco::DetectorParameters::create(), rejected);
    EXPECT_TRUE(ids.empty());
    for (const auto& c : rejected) {
      // As given, and moved by up to a pixel (the detector's corners on
      // another frame).
      for (int k = 0; k < 12; ++k) {
        std::uniform_real_distribution<float> off(k ? -1.0f : 0.0f, k ? 1.0f : 0.0f);
        Quad q{c[0], c[1], c[2], c[3]};
        for (auto& p : q) p += cv::Point2f(off(rng), off(rng));
        const QuadReading r = rescue.read_candidate(g, q);
        ++trials;
        EXPECT_FALSE(r.ok()) << "id " << r.id;
      }
    }
  }
  EXPECT_GT(trials, 1000);
  print_bound("cv::aruco's rejected candidates on real photos", trials);
}

// Other dictionaries' markers (another team's, a ChArUco board, AprilTags,
// the 900 ids of DICT_5X5_1000 beyond the first 100), blurred and noised,
// on their exact quads and on quads a pixel off.
TEST(MarkerRescue, NoFalseIdOnMarkersOfOtherDictionaries) {
  const MarkerRescue rescue(dict(cv::aruco::DICT_5X5_100));
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> side(22, 60), blur(0, 1.5);
  std::uniform_real_distribution<float> off(-1, 1);
  long trials = 0, contrast_ok = 0;
  struct Other {
    cv::aruco::PREDEFINED_DICTIONARY_NAME name;
    int first, count;
  };
  for (const Other o :
       {Other{cv::aruco::DICT_5X5_1000, 100, 900}, Other{cv::aruco::DICT_4X4_1000, 0, 400},
        Other{cv::aruco::DICT_6X6_250, 0, 250}, Other{cv::aruco::DICT_7X7_250, 0, 250},
        Other{cv::aruco::DICT_ARUCO_ORIGINAL, 0, 400},
        Other{cv::aruco::DICT_APRILTAG_36h11, 0, 400}}) {
    const auto other = dict(o.name);
    for (int id = o.first; id < o.first + o.count; ++id) {
      const Quad q = random_quad(side(rng), 96, 0.06, rng);
      const auto p = marker_patch(other, id, q, 96, {blur(rng), 2, 0, 0, 0, 0}, rng);
      for (int k = 0; k < 2; ++k) {
        Quad at = q;
        if (k)
          for (auto& c : at) c += cv::Point2f(off(rng), off(rng));
        const QuadReading r = rescue.read_candidate(p.gray, at);
        ++trials;
        contrast_ok += r.outcome != QuadReading::Outcome::LowContrast &&
                       r.outcome != QuadReading::Outcome::TooSmall;
        EXPECT_FALSE(r.ok()) << "dictionary " << int(o.name) << " id " << id << " read as " << r.id;
      }
    }
  }
  std::printf("  %ld of %ld past the contrast check\n", contrast_ok, trials);
  print_bound("markers of other dictionaries", trials);
}

// A bar over part of a marker (an arm, a robot's edge): read right or not at all.
TEST(MarkerRescue, OccludedMarkersAreNeverAnotherId) {
  const auto d = dict(cv::aruco::DICT_5X5_100);
  const MarkerRescue rescue(d);
  std::mt19937 rng(6);
  std::uniform_real_distribution<double> side(24, 60), cover(0.1, 0.6), blur(0, 1.2);
  std::uniform_int_distribution<int> grey(0, 255);
  long trials = 0, read = 0;
  for (int t = 0; t < 3000; ++t) {
    const int id = t % 100;
    const Quad q = random_quad(side(rng), 96, 0.06, rng);
    PatchLook look{blur(rng), 2, 0, 0, cover(rng), grey(rng)};
    const auto p = marker_patch(d, id, q, 96, look, rng);
    const QuadReading r = rescue.read_candidate(p.gray, q);
    ++trials;
    read += r.ok();
    EXPECT_TRUE(!r.ok() || r.id == id) << "id " << id << " read as " << r.id;
  }
  std::printf("  %ld of %ld occluded markers read (all with their own id)\n", read, trials);
  print_bound("occluded markers", trials);
}

// Random quads over simulated frames of the field: a reading must be a
// marker that is there.
TEST(MarkerRescue, NoFalseIdOnRandomQuadsOverSimulatedFrames) {
  const auto config = test::config_dir();
  auto s = sim::Scenario::load(config / "scenarios" / "hard-binned.json", config);
  ASSERT_TRUE(s.ok()) << s.error().message;
  sim::FieldRenderer renderer(test::shipped_field(), test::shipped_parts());
  const sim::SimFrame f = renderer.render(*s, 0);
  cv::Mat g;
  cv::cvtColor(f.image, g, cv::COLOR_BGR2GRAY);
  const MarkerRescue rescue(dict(cv::aruco::DICT_5X5_100));
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> x(0, g.cols), y(0, g.rows), side(12, 90);
  long trials = 0, read = 0;
  for (int t = 0; t < 20000; ++t) {
    Quad q = random_quad(side(rng), 0, 0.12, rng);
    const cv::Point2f at(float(x(rng)), float(y(rng)));
    for (auto& c : q) c += at;
    const QuadReading r = rescue.read_candidate(g, q);
    ++trials;
    if (!r.ok()) continue;
    ++read;
    // Only a quad that falls on a real marker may read, as that marker.
    const cv::Point2f c = (r.corners[0] + r.corners[1] + r.corners[2] + r.corners[3]) * 0.25f;
    bool there = false;
    auto check = [&](int id, const std::array<cv::Point2d, 4>& px) {
      const cv::Point2d tc = (px[0] + px[1] + px[2] + px[3]) * 0.25;
      there |= id == r.id && cv::norm(cv::Point2d(c) - tc) < 0.25 * cv::norm(px[0] - px[1]);
    };
    for (const auto& p : f.truth.parts) check(p.id, p.corners_px);
    for (const auto& m : f.truth.markers) check(m.id, m.corners_px);
    EXPECT_TRUE(there) << "id " << r.id << " read at " << c;
  }
  std::printf("  %ld quads, %ld fell on a real marker and read as it\n", trials, read);
  print_bound("random quads on a simulated frame", trials);
}

// On the real photos with ArUco markers (DICT_6X6_250), the detector with
// the rescue finds every marker it finds without it and every marker plain
// detectMarkers finds; with the field's dictionary it finds nothing there.
TEST(MarkerRescue, RealPhotosLoseNothing) {
  const auto d6 = dict(cv::aruco::DICT_6X6_250);
  const auto root = test::opencv_samples();
  int photos = 0;
  for (const char* f :
       {"charuco/img_00.jpg", "charuco/img_01.jpg", "charuco/img_02.jpg", "charuco/img_03.jpg",
        "aruco/singlemarkersoriginal.jpg", "charuco/chocclusion_original.jpg"}) {
    const cv::Mat g = cv::imread((root / f).string(), cv::IMREAD_GRAYSCALE);
    if (g.empty()) continue;
    ++photos;
    auto ids_of = [&](bool rescue, const cv::Ptr<cv::aruco::Dictionary>& dd) {
      DetectorSettings s;
      s.tracking = false;
      s.rescue = rescue;
      MarkerDetector det(dd, s);
      std::set<int> ids;
      for (const auto& m : det.detect(g, 0).markers) ids.insert(m.id);
      return ids;
    };
    std::vector<std::vector<cv::Point2f>> corners;
    std::vector<int> plain_ids;
    cv::aruco::detectMarkers(g, d6, corners, plain_ids);
    const std::set<int> plain(plain_ids.begin(), plain_ids.end());
    const auto with = ids_of(true, d6), without = ids_of(false, d6);
    std::printf("  %s: plain %zu, detector %zu, with rescue %zu ids\n", f, plain.size(),
                without.size(), with.size());
    for (int id : plain) EXPECT_TRUE(with.count(id)) << f << ": plain's id " << id << " lost";
    for (int id : without) EXPECT_TRUE(with.count(id)) << f << ": id " << id << " lost";
    EXPECT_TRUE(ids_of(true, dict(cv::aruco::DICT_5X5_100)).empty()) << f;
  }
  EXPECT_GE(photos, 4);
}

// The tracking detector on the real photos with ArUco markers, as a camera
// would see them: each photo as 12 frames at 30 fps, sensor noise (sigma 3)
// on each, the last six shifted by 0.1 px more each frame. In every frame it
// reports every id plain detectMarkers finds on that frame and no other id
// of the photo's dictionary than the full search found, and a marker kept
// because its pixels did not change (or searched again because they did)
// has its corners where cornerSubPix puts plain's on that frame (within
// 0.3 px on average; the shift adds up to 0.6 px).
TEST(MarkerRescue, TrackingOnRealPhotosKeepsEveryMarkerAndFollowsAShift) {
  const auto d6 = dict(cv::aruco::DICT_6X6_250);
  const auto root = test::opencv_samples();
  std::mt19937 rng(7);
  int photos = 0;
  long carried = 0, compared = 0;
  double worst = 0;
  for (const char* f :
       {"charuco/img_00.jpg", "charuco/img_01.jpg", "charuco/img_02.jpg", "charuco/img_03.jpg",
        "aruco/singlemarkersoriginal.jpg", "charuco/chocclusion_original.jpg"}) {
    const cv::Mat photo = cv::imread((root / f).string(), cv::IMREAD_GRAYSCALE);
    if (photo.empty()) continue;
    ++photos;
    MarkerDetector det(d6, DetectorSettings{});
    std::set<int> first_ids;
    for (int i = 0; i < 12; ++i) {
      const double dx = i < 6 ? 0.0 : 0.1 * (i - 5);
      cv::Mat frame;
      const cv::Matx23d shift(1, 0, dx, 0, 1, 0);
      cv::warpAffine(photo, frame, shift, photo.size(), cv::INTER_LINEAR, cv::BORDER_REPLICATE);
      std::uniform_int_distribution<int> seed(0, 1 << 30);
      cv::theRNG().state = std::uint64_t(seed(rng));
      cv::Mat noise(frame.size(), CV_16S);
      cv::randn(noise, 0, 3);
      cv::Mat noisy;
      frame.convertTo(noisy, CV_16S);
      noisy += noise;
      noisy.convertTo(frame, CV_8U);
      const Detection d = det.detect(frame, std::int64_t(i) * 33'333'333);
      std::vector<std::vector<cv::Point2f>> corners;
      std::vector<int> ids;
      cv::aruco::detectMarkers(frame, d6, corners, ids);
      std::map<int, const DetectedMarker*> got;
      for (const auto& m : d.markers) got[m.id] = &m;
      if (i == 0)
        for (const auto& m : d.markers) first_ids.insert(m.id);
      for (const auto& m : d.markers)
        EXPECT_TRUE(first_ids.count(m.id)) << f << " frame " << i << ": id " << m.id;
      carried += d.carried;
      for (std::size_t k = 0; k < ids.size(); ++k) {
        const auto it = got.find(ids[k]);
        EXPECT_NE(it, got.end()) << f << " frame " << i << ": plain's id " << ids[k] << " lost";
        if (it == got.end()) continue;
        const double side = cv::norm(corners[k][0] - corners[k][1]);
        const int half = std::clamp(int(side / 10.0), 2, 6);
        cv::cornerSubPix(
            frame, corners[k], cv::Size(half, half), cv::Size(-1, -1),
            cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 30, 0.01));
        double mean = 0;
        for (int c = 0; c < 4; ++c) mean += cv::norm(it->second->corners[c] - corners[k][c]) / 4;
        worst = std::max(worst, mean);
        ++compared;
        EXPECT_LT(mean, 0.3) << f << " frame " << i << " id " << ids[k];
      }
    }
  }
  std::printf(
      "  %d photos x 12 frames: %ld markers compared with plain's, %ld kept unchanged, "
      "worst mean corner offset %.3f px\n",
      photos, compared, carried, worst);
  EXPECT_GE(photos, 4);
  EXPECT_GT(carried, 0);  // the unchanged markers were kept, not all searched again
}

}  // namespace
}  // namespace raf::camera
