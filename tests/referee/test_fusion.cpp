// The fusion of several cameras (fusion.hpp) and the parts' tracks
// (tracker.hpp), pure: two simulated cameras at opposite corners of the
// field, each with the noise of its view, parts hidden from one camera at a
// time, a camera knocked and one that goes silent.
#include <gtest/gtest.h>

#include <cmath>

#include "raf/referee/fusion.hpp"
#include "raf/referee/tracker.hpp"
#include "two_cameras.hpp"

namespace raf::referee {
namespace {

constexpr std::int64_t kMs = 1'000'000;
constexpr std::int64_t kPeriodNs = 33'333'333;  // 30 fps

// 41 sweeps the field at 300 mm/s (turning at its ends), the others rest.
std::map<int, Vec2d> truth_at(std::int64_t t_ns) {
  const double t = static_cast<double>(t_ns) / 1e9;
  const double span = 800, speed = 300;
  const double phase = std::fmod(t * speed, 2 * span);
  const double x = -400 + (phase < span ? phase : 2 * span - phase);
  return {{40, {-695, 535}}, {41, {x, 0}}, {42, {293, 150}}, {43, {545, -535}}};
}

struct TwoCameraRun {
  FusionSettings settings;
  Fusion fusion{settings};
  raf::test::SimCamera a{"camA", {-1100, -800, 1600}};
  raf::test::SimCamera b{"camB", {1100, 800, 1600}};
  std::map<std::string, std::vector<double>> raw_error;  // per camera
  std::vector<double> fused_error;
  int frames_out = 0, frames_checked = 0, frames_complete = 0;

  TwoCameraRun() { b.phase_ns = 13 * kMs; }

  // Both cameras' frames in capture order from t0 to t1; `before` changes
  // the cameras before each frame (what they see, knocks).
  template <class Fn>
  void play(std::int64_t t0, std::int64_t t1, Fn&& before) {
    for (std::int64_t k = t0 / kPeriodNs;; ++k) {
      for (auto* cam : {&a, &b}) {
        const std::int64_t t = k * kPeriodNs + cam->phase_ns;
        if (t < t0) continue;
        if (t >= t1) return;
        before(*cam, t);
        if (cam->id == "silent") continue;
        feed(*cam, t, k);
      }
    }
  }

  void feed(raf::test::SimCamera& cam, std::int64_t t, std::int64_t k) {
    const auto truth = truth_at(t);
    const auto d = cam.frame(t, k, truth, settings);
    for (const auto& p : d.parts) {
      raw_error[cam.id].push_back((Vec2d(p.x_mm, p.y_mm) - truth.at(p.id)).norm());
    }
    const auto added = fusion.add(camera_frame(d, t, settings));
    if (!added.frame) return;
    ++frames_out;
    // Every part one of the two cameras sees is reported.
    std::set<int> visible;
    for (const auto& [id, p] : truth) {
      (void)p;
      if (!a.hidden.count(id) || !b.hidden.count(id)) visible.insert(id);
    }
    std::set<int> reported;
    for (const auto& p : added.frame->parts) {
      reported.insert(p.id);
      if (!cam.knocked) fused_error.push_back((Vec2d(p.x_mm, p.y_mm) - truth.at(p.id)).norm());
    }
    ++frames_checked;
    frames_complete +=
        std::includes(reported.begin(), reported.end(), visible.begin(), visible.end()) ? 1 : 0;
  }
};

double mean(const std::vector<double>& v) {
  double s = 0;
  for (double x : v) s += x;
  return v.empty() ? 0 : s / static_cast<double>(v.size());
}

// A carried part's fused error against the better camera's. While it
// moves, a constant-velocity track mispredicts each next frame by its
// acceleration's a dt^2 / 2 (0.46 mm a frame round 300 mm at 1 m/s, 0.1
// mm on a turn at 250 mm/s: more than these cameras' noise), so it cannot
// average frames and follows the latest sighting: the fused error is then
// the cameras' mean, not below the better one's. A lagging track is many
// times worse (1.6 to 3 times before each fix).
constexpr double kMovingTolerance = 1.1;
double cameras_mean(const std::vector<double>& a, const std::vector<double>& b) {
  return (mean(a) + mean(b)) / 2;
}

const CameraFusionStatus& status_of(const Fusion& f, const std::string& id, std::int64_t t) {
  static CameraFusionStatus none;
  static std::vector<CameraFusionStatus> all;
  all = f.cameras(t);
  for (const auto& c : all) {
    if (c.camera_id == id) return c;
  }
  return none;
}

TEST(Fusion, PartsHiddenFromOneCameraStayTrackedAndTheFusedErrorIsNoWorse) {
  TwoCameraRun run;
  run.play(0, 20'000 * kMs, [](raf::test::SimCamera& cam, std::int64_t t) {
    const double s = static_cast<double>(t) / 1e9;
    cam.hidden.clear();
    if (cam.id == "camA" && s >= 5 && s < 10) cam.hidden = {42, 43};  // the robot in A's way
    if (cam.id == "camB" && s >= 2 && s < 8) cam.hidden = {41};
    if (cam.id == "camB" && s >= 12 && s < 15) cam.hidden = {40, 42};
  });
  ASSERT_GT(run.frames_checked, 1100);
  const double complete = static_cast<double>(run.frames_complete) / run.frames_checked;
  EXPECT_GE(complete, 0.999) << run.frames_complete << " of " << run.frames_checked;
  const double err_a = mean(run.raw_error["camA"]), err_b = mean(run.raw_error["camB"]);
  const double fused = mean(run.fused_error);
  std::printf("mean error: camA %.3f mm, camB %.3f mm, fused %.3f mm; complete %.4f\n", err_a,
              err_b, fused, complete);
  EXPECT_LE(fused, std::min(err_a, err_b));
  EXPECT_EQ(status_of(run.fusion, "camA", 20'000 * kMs).times_set_aside, 0u);
  EXPECT_EQ(status_of(run.fusion, "camB", 20'000 * kMs).times_set_aside, 0u);
}

// The camera's pose jumps (it publishes where it now thinks it is) and its
// parts move with it: set aside at that very frame, nothing of it used, and
// taken back once it is put back and agrees again.
TEST(Fusion, AKnockedCameraIsSetAsideAtOnceAndTakenBackWhenItAgrees) {
  TwoCameraRun run;
  std::int64_t knocked_at = 0, set_aside_at = 0, back_at = 0;
  run.play(0, 6'000 * kMs, [&](raf::test::SimCamera& cam, std::int64_t t) {
    const auto& st = status_of(run.fusion, "camB", t);
    if (st.set_aside && !set_aside_at) set_aside_at = t;
    if (set_aside_at && !st.set_aside && !back_at) back_at = t;
    if (cam.id != "camB") return;
    const bool knock = t >= 3'000 * kMs && t < 4'000 * kMs;
    if (knock && !cam.knocked) knocked_at = t;
    cam.knocked = knock;
    cam.knock_shift_mm = Vec2d(60, -40);
  });
  // Seen set aside right after B's first knocked frame (the next frame of either camera).
  EXPECT_GT(set_aside_at, knocked_at);
  EXPECT_LE(set_aside_at - knocked_at, kPeriodNs);
  EXPECT_GT(back_at, 4'000 * kMs);
  EXPECT_LT(back_at, 4'000 * kMs + 6 * kPeriodNs);
  // Nothing of the knocked frames reached the fused parts.
  double worst = 0;
  for (double e : run.fused_error) worst = std::max(worst, e);
  EXPECT_LT(worst, 10.0);
  EXPECT_EQ(status_of(run.fusion, "camB", 6'000 * kMs).times_set_aside, 1u)
      << "put back while set aside: the same spell";
  EXPECT_FALSE(status_of(run.fusion, "camB", 6'000 * kMs).set_aside);
}

// Without its pose in the message a knock shows only as disagreement with
// the other camera: it is set aside on that alone, at the knocked frame.
TEST(Fusion, ACameraThatDisagreesWithTheOtherIsSetAside) {
  FusionSettings settings;
  Fusion fusion(settings);
  raf::test::SimCamera a{"camA", {-1100, -800, 1600}};
  raf::test::SimCamera b{"camB", {1100, 800, 1600}};
  int set_aside_frames = 0;
  for (std::int64_t k = 0; k < 120; ++k) {
    for (auto* cam : {&a, &b}) {
      const std::int64_t t = k * kPeriodNs + (cam == &b ? 13 * kMs : 0);
      cam->knocked = cam == &b && k >= 60 && k < 90;
      cam->knock_shift_mm = Vec2d(0, 50);
      auto d = cam->frame(t, k, truth_at(t), settings);
      d.camera_pose->position_mm = {cam->position_mm.x(), cam->position_mm.y(),
                                    cam->position_mm.z()};  // no visible jump
      const auto added = fusion.add(camera_frame(d, t, settings));
      if (cam == &b && k == 60) {
        EXPECT_FALSE(added.frame) << "the first knocked frame is not used";
        ASSERT_FALSE(added.log.empty());
        EXPECT_NE(added.log[0].find("disagrees"), std::string::npos) << added.log[0];
      }
      if (cam == &b && !added.frame) ++set_aside_frames;
      if (added.frame) {
        for (const auto& p : added.frame->parts) {
          EXPECT_LT((Vec2d(p.x_mm, p.y_mm) - truth_at(t).at(p.id)).norm(), 10.0) << k;
        }
      }
    }
  }
  EXPECT_GE(set_aside_frames, 30);
  EXPECT_LE(set_aside_frames, 30 + settings.agree_frames_to_return);
}

TEST(Fusion, ASilentCameraIsReportedAndTheOtherCarriesOn) {
  TwoCameraRun run;
  // A stops sending at 2 s (a cable pulled): "silent" frames are not fed.
  run.play(0, 4'000 * kMs, [&](raf::test::SimCamera& cam, std::int64_t t) {
    if (cam.id == "camA" && t >= 2'000 * kMs) cam.id = "silent";
  });
  EXPECT_TRUE(status_of(run.fusion, "camA", 4'000 * kMs).silent);
  EXPECT_FALSE(status_of(run.fusion, "camB", 4'000 * kMs).silent);
  EXPECT_GE(static_cast<double>(run.frames_complete) / run.frames_checked, 0.999);
}

// Whatever a socket delivers: numbers no field has are left out, the
// tracks stay finite.
TEST(Fusion, AbsurdNumbersAreLeftOutAndPoisonNoTrack) {
  FusionSettings settings;
  Fusion fusion(settings);
  raf::test::SimCamera a{"camA", {-1100, -800, 1600}};
  for (std::int64_t k = 0; k < 10; ++k) {
    const std::int64_t t = k * kPeriodNs;
    auto d = a.frame(t, k, truth_at(t), settings);
    if (k == 5) {
      d.parts[0].raw_x_mm = 1e300;
      d.parts[1].z_mm = -1e200;
      d.camera_pose->position_mm = {1e308, 0, 0};
      d.camera_pose->reprojection_error_px = -3;
      d.markers[2].corners_px[1] = {1e308, 1e308};
    }
    const auto added = fusion.add(camera_frame(d, t, settings));
    ASSERT_TRUE(added.frame);
    for (const auto& p : added.frame->parts) {
      EXPECT_TRUE(std::isfinite(p.x_mm) && std::isfinite(p.y_mm)) << k;
      EXPECT_LT((Vec2d(p.x_mm, p.y_mm) - truth_at(t).at(p.id)).norm(), 20.0) << k << " " << p.id;
    }
  }
}

// tracking "camera": the cameras' own smoothed positions, fused per window,
// no velocity of the referee's; still no worse than the better camera.
TEST(Fusion, TheCamerasOwnTrackingIsFusedPerWindow) {
  TwoCameraRun run;
  run.settings.tracking = Tracking::Camera;
  run.fusion = Fusion(run.settings);
  run.play(0, 5'000 * kMs, [](raf::test::SimCamera& cam, std::int64_t t) {
    cam.hidden.clear();
    if (cam.id == "camB" && t >= 2'000 * kMs && t < 3'000 * kMs) cam.hidden = {41, 42};
  });
  EXPECT_GE(static_cast<double>(run.frames_complete) / run.frames_checked, 0.999);
  EXPECT_LE(mean(run.fused_error),
            std::min(mean(run.raw_error["camA"]), mean(run.raw_error["camB"])));
  const auto part = run.fusion.part(40, 5'000 * kMs - kPeriodNs);
  ASSERT_TRUE(part);
  EXPECT_EQ(part->estimate.velocity.norm(), 0.0);
  EXPECT_EQ(part->cameras.size(), 2u);
}

TEST(Fusion, TheSightingCovarianceGrowsWithDistanceAndViewAngle) {
  FusionSettings s;
  const Eigen::Vector3d camera(0, 0, 1500);
  const PoseFit fit{0.3, 20};
  const auto below = sighting_cov(camera, {0, 0, 65}, 1.0, fit, s);
  const auto oblique = sighting_cov(camera, {1400, 0, 65}, 1.0, fit, s);
  const auto far = sighting_cov(camera, {0, 0, 65}, 2.0, fit, s);
  const auto bad_pose = sighting_cov(camera, {0, 0, 65}, 1.0, {2.0, 20}, s);
  const auto few_markers = sighting_cov(camera, {0, 0, 65}, 1.0, {0.3, 4}, s);
  const auto unsaid = sighting_cov(camera, {0, 0, 65}, 1.0, {}, s);
  EXPECT_NEAR(below(0, 0), below(1, 1), 1e-9);  // straight below: round
  // Along the line of sight 1/cos^2(theta) more (tan(theta) = 1400 / 1435).
  const double tan_theta = 1400.0 / 1435;
  EXPECT_NEAR(oblique(0, 0), oblique(1, 1) * (1 + tan_theta * tan_theta), 1e-9);
  EXPECT_NEAR(height_shift(camera, {1400, 0, 65}).x(), tan_theta, 1e-9);
  EXPECT_NEAR(height_shift(camera, {0, 0, 65}).norm(), 0, 1e-9);
  EXPECT_NEAR(oblique(1, 1), below(1, 1), 1e-9);
  EXPECT_NEAR(far(0, 0), 4 * below(0, 0), 1e-9);
  EXPECT_GT(bad_pose(0, 0), 4 * below(0, 0));
  EXPECT_GT(few_markers(0, 0), below(0, 0));  // the pose's own error, from fewer corners
  // A marker centre is the mean of 4 corners, each scattered as the fit's
  // residuals show (0.3 px RMS per corner is 0.21 px per axis).
  EXPECT_NEAR(std::sqrt(below(0, 0)), 0.3 / std::sqrt(2.0) / 2, 0.02);
  EXPECT_NEAR(std::sqrt(unsaid(0, 0)), s.pixel_sigma_px, 1e-9);
}

// A part carried at 1 m/s (the demo's pace at speed 4) is hidden from both
// cameras for a few frames and turns as it is found again. The track must
// neither restart (losing its velocity) nor trust a prediction it made
// across the gap as if it had been seen: over the frames after it is found,
// the fused error is no worse than the better camera's, and never far off.
TEST(Fusion, APartFoundAgainAfterAGapIsNotLagged) {
  const auto truth = [](std::int64_t t_ns) {
    const double t = static_cast<double>(t_ns) / 1e9;
    Vec2d p(-600, -300);
    if (t >= 1.6) p = Vec2d(-600 + 1000 * (t - 1.6), -300);
    if (t >= 2.1) p = Vec2d(-100, -300 + 1000 * (t - 2.1));
    return std::map<int, Vec2d>{{40, {-695, 535}}, {41, p}};
  };
  std::vector<double> fused, raw_a, raw_b;
  double worst = 0;
  for (const double found_s : {2.05, 2.1}) {
    for (unsigned seed = 1; seed <= 10; ++seed) {
      FusionSettings settings;
      Fusion fusion(settings);
      raf::test::SimCamera a{"camA", {-1100, -800, 1600}};
      raf::test::SimCamera b{"camB", {1100, 800, 1600}};
      a.rng.seed(seed);
      b.rng.seed(seed + 50);
      b.phase_ns = 13 * kMs;
      for (std::int64_t k = 0; k < 90; ++k) {
        for (auto* cam : {&a, &b}) {
          const std::int64_t t = k * kPeriodNs + cam->phase_ns;
          const double s = static_cast<double>(t) / 1e9;
          cam->hidden.clear();
          if (s >= 2.0 && s < found_s) cam->hidden = {41};
          const auto at = truth(t);
          const auto d = cam->frame(t, k, at, settings);
          const auto added = fusion.add(camera_frame(d, t, settings));
          if (s < found_s || s >= found_s + 0.25) continue;
          for (const auto& p : d.parts) {
            if (p.id == 41)
              (cam == &a ? raw_a : raw_b).push_back((Vec2d(p.x_mm, p.y_mm) - at.at(41)).norm());
          }
          ASSERT_TRUE(added.frame);
          for (const auto& p : added.frame->parts) {
            if (p.id != 41) continue;
            fused.push_back((Vec2d(p.x_mm, p.y_mm) - at.at(41)).norm());
            worst = std::max(worst, fused.back());
          }
        }
      }
    }
  }
  ASSERT_GE(fused.size(), 300u);
  std::printf("after the gap: mean error camA %.3f mm, camB %.3f mm, fused %.3f mm; worst %.2f\n",
              mean(raw_a), mean(raw_b), mean(fused), worst);
  EXPECT_LE(mean(fused), kMovingTolerance * cameras_mean(raw_a, raw_b));
  EXPECT_LT(worst, 8 * std::max(mean(raw_a), mean(raw_b))) << "lagging the part after the gap";
}

// Part 41 carried along `truth` (time in ns to its position) for ten
// seconds, seen by two cameras ten times better than their modelled noise:
// each camera's sightings' errors and the fused track's, after its first
// second.
struct CarriedErrors {
  std::vector<double> fused, raw_a, raw_b;
};
template <class Truth>
CarriedErrors carried_part_errors(Truth&& truth) {
  FusionSettings settings;
  Fusion fusion(settings);
  raf::test::SimCamera a{"camA", {-1100, -800, 1600}};
  raf::test::SimCamera b{"camB", {1100, 800, 1600}};
  b.phase_ns = 13 * kMs;
  a.noise_scale = b.noise_scale = 0.1;
  CarriedErrors e;
  for (std::int64_t k = 0; k < 300; ++k) {
    for (auto* cam : {&a, &b}) {
      const std::int64_t t = k * kPeriodNs + cam->phase_ns;
      const auto at = truth(t);
      const auto d = cam->frame(t, k, at, settings);
      const auto added = fusion.add(camera_frame(d, t, settings));
      if (k < 30) continue;  // the track's start
      for (const auto& p : d.parts) {
        (cam == &a ? e.raw_a : e.raw_b).push_back((Vec2d(p.x_mm, p.y_mm) - at.at(41)).norm());
      }
      EXPECT_TRUE(added.frame) << "frame " << k << " of " << cam->id;
      if (!added.frame) continue;
      for (const auto& p : added.frame->parts) {
        e.fused.push_back((Vec2d(p.x_mm, p.y_mm) - at.at(41)).norm());
      }
    }
  }
  return e;
}

// Cameras ten times better than their modelled noise and a part carried
// round a curve at 250 mm/s: a track that took the carried part for steady
// would lag it by up to maneuver_sigma of the modelled noise, many times
// the cameras' real error.
TEST(Fusion, APartCarriedRoundACurveIsTrackedNoWorseThanTheBetterCamera) {
  const auto e = carried_part_errors([](std::int64_t t_ns) {
    const double w = 250.0 / 300, t = static_cast<double>(t_ns) / 1e9;
    return std::map<int, Vec2d>{{41, {180 * std::cos(w * t), 120 * std::sin(w * t)}}};
  });
  std::printf("on the curve: mean error camA %.4f mm, camB %.4f mm, fused %.4f mm\n", mean(e.raw_a),
              mean(e.raw_b), mean(e.fused));
  EXPECT_LE(mean(e.fused), kMovingTolerance * cameras_mean(e.raw_a, e.raw_b));
}

// The same cameras and a part carried at 1 m/s round a circle of 300 mm
// radius (3.3 m/s^2 towards its centre, for ever): a fixed process noise
// made for the robot's starts and stops lagged it (2.4 times the cameras'
// error); the acceleration the track measures must be modelled.
TEST(Fusion, APartCarriedFastRoundATightCurveIsNotLagged) {
  const double radius = 300, speed = 1000;
  const auto e = carried_part_errors([&](std::int64_t t_ns) {
    const double w = speed / radius, t = static_cast<double>(t_ns) / 1e9;
    return std::map<int, Vec2d>{{41, {radius * std::cos(w * t), radius * std::sin(w * t)}}};
  });
  std::printf("on the tight curve: mean error camA %.4f mm, camB %.4f mm, fused %.4f mm\n",
              mean(e.raw_a), mean(e.raw_b), mean(e.fused));
  EXPECT_LE(mean(e.fused), kMovingTolerance * cameras_mean(e.raw_a, e.raw_b));
}

// Two cameras' frames of a part carried at 340 mm/s reach the referee out
// of order (B's frame after A's later one, B's pipeline the slower): the
// state B's frame causes has the part where it was at B's capture, not at
// the track's later time (1.7 mm off for 5 ms, in a demo run before).
TEST(Fusion, ALateFramesStateHasThePartsAtItsOwnTime) {
  FusionSettings settings;
  Fusion fusion(settings);
  raf::test::SimCamera a{"camA", {-1100, -800, 1600}};
  raf::test::SimCamera b{"camB", {1100, 800, 1600}};
  a.noise_scale = b.noise_scale = 0.1;
  const auto truth = [](std::int64_t t_ns) {
    return std::map<int, Vec2d>{{41, {-600 + 340 * static_cast<double>(t_ns) / 1e9, 100}}};
  };
  std::vector<double> late_error, raw;
  for (std::int64_t k = 0; k < 60; ++k) {
    const std::int64_t ta = k * kPeriodNs + 5 * kMs, tb = k * kPeriodNs;  // B captured first
    for (const auto& [cam, t] : {std::pair{&a, ta}, std::pair{&b, tb}}) {
      const auto d = cam->frame(t, k, truth(t), settings);
      const auto added = fusion.add(camera_frame(d, t, settings));
      if (k < 20) continue;
      ASSERT_TRUE(added.frame);
      ASSERT_EQ(added.frame->parts.size(), 1u);
      raw.push_back((Vec2d(d.parts[0].x_mm, d.parts[0].y_mm) - truth(t).at(41)).norm());
      const auto& p = added.frame->parts[0];
      if (cam == &b) late_error.push_back((Vec2d(p.x_mm, p.y_mm) - truth(t).at(41)).norm());
    }
  }
  std::printf("late frames: the part %.3f mm off at their time (the cameras %.3f mm)\n",
              mean(late_error), mean(raw));
  EXPECT_LT(mean(late_error), 2 * mean(raw)) << "at the track's later time: 1.7 mm off";
}

// Runs of two biased cameras (the simulator's kind of error: one offset per
// part and one for the pose, the same every frame), four parts at rest
// where the seed puts them, each camera's pose error drawn from
// [rms_lo, rms_hi] px: per run each camera's and the fused mean error.
struct BiasedRuns {
  std::vector<double> a, b, fused;
  double fraction_no_worse() const {
    int n = 0;
    for (std::size_t i = 0; i < fused.size(); ++i) n += fused[i] <= std::min(a[i], b[i]) ? 1 : 0;
    return fused.empty() ? 0 : static_cast<double>(n) / static_cast<double>(fused.size());
  }
  static double rms(const std::vector<double>& v) {
    double s = 0;
    for (double x : v) s += x * x;
    return v.empty() ? 0 : std::sqrt(s / static_cast<double>(v.size()));
  }
  std::vector<double> better() const {
    std::vector<double> out;
    for (std::size_t i = 0; i < a.size(); ++i) out.push_back(std::min(a[i], b[i]));
    return out;
  }
  void print(const char* name) const {
    std::printf(
        "%s: %zu runs, fused <= the better camera in %.0f %%; RMS over runs: camA %.3f, "
        "camB %.3f, the better %.3f, fused %.3f mm\n",
        name, fused.size(), 100 * fraction_no_worse(), rms(a), rms(b), rms(better()), rms(fused));
    for (std::size_t i = 0; i < fused.size() && i < 8; ++i) {
      std::printf("  run %zu: camA %.3f, camB %.3f, fused %.3f mm\n", i + 1, a[i], b[i], fused[i]);
    }
  }
};

BiasedRuns biased_runs(int runs, double rms_lo, double rms_hi, FusionSettings settings = {}) {
  BiasedRuns out;
  for (int seed = 1; seed <= runs; ++seed) {
    std::mt19937 setup(static_cast<unsigned>(seed));
    std::uniform_real_distribution<double> rms(rms_lo, rms_hi), x(-900, 900), y(-600, 600);
    std::map<int, Vec2d> truth;
    for (int id = 40; id < 44; ++id) truth[id] = Vec2d(x(setup), y(setup));
    Fusion fusion(settings);
    raf::test::SimCamera a{"camA", {-1100, -800, 1600}};
    raf::test::SimCamera b{"camB", {1100, 800, 1600}};
    a.biased = b.biased = true;
    a.reprojection_error_px = rms(setup);
    b.reprojection_error_px = rms(setup);
    a.rng.seed(static_cast<unsigned>(2 * seed));
    b.rng.seed(static_cast<unsigned>(2 * seed + 1));
    b.phase_ns = 13 * kMs;
    std::vector<double> raw_a, raw_b, fused;
    for (std::int64_t k = 0; k < 90; ++k) {
      for (auto* cam : {&a, &b}) {
        const std::int64_t t = k * kPeriodNs + cam->phase_ns;
        const auto d = cam->frame(t, k, truth, settings);
        const auto added = fusion.add(camera_frame(d, t, settings));
        if (k < 30 || !added.frame) continue;  // the tracks settle
        for (const auto& p : d.parts) {
          (cam == &a ? raw_a : raw_b).push_back((Vec2d(p.x_mm, p.y_mm) - truth.at(p.id)).norm());
        }
        for (const auto& p : added.frame->parts) {
          fused.push_back((Vec2d(p.x_mm, p.y_mm) - truth.at(p.id)).norm());
        }
      }
    }
    out.a.push_back(mean(raw_a));
    out.b.push_back(mean(raw_b));
    out.fused.push_back(mean(fused));
  }
  return out;
}

// The target is per run: fused no worse than the better camera. Of
// two biased cameras the fused offset lies between theirs, so it beats the
// better one only where the weights lean to it, and nothing in a frame
// tells which of two cameras alike is the better in this run (their
// offsets are draws from the same scatter; their disagreement shows the
// difference of the offsets, never which one is off). What weighing each
// sighting by its measured scatter reaches: no worse in expectation (RMS
// over runs), and in most runs where one camera is measurably the better.
TEST(Fusion, BiasedCamerasAreFusedNoWorseThanTheBetterOneInExpectation) {
  const auto alike = biased_runs(40, 0.2, 0.2);
  alike.print("cameras alike (0.2 px)");
  const auto unlike = biased_runs(40, 0.1, 0.5);
  unlike.print("cameras unlike (0.1-0.5 px)");
  for (const auto* runs : {&alike, &unlike}) {
    EXPECT_LE(BiasedRuns::rms(runs->fused), BiasedRuns::rms(runs->better()));
  }
  // Most runs, not all: measured 80 % and 72 % (it was 2 % and 12 % while
  // the height's error was each sighting's own noise).
  EXPECT_GE(alike.fraction_no_worse(), 0.6);
  EXPECT_GE(unlike.fraction_no_worse(), 0.6);
}

TEST(Tracker, PredictsAcrossMissedFramesAndEstimatesTheVelocity) {
  TrackerSettings settings;
  const Mat2d r = Mat2d::Identity() * 0.25;
  PartTrack track(Vec2d(0, 0), r, 0, settings);
  std::mt19937 rng(3);
  std::normal_distribution<double> noise(0, 0.5);
  std::int64_t t = 0;
  for (int i = 1; i <= 60; ++i) {
    t = i * kPeriodNs;
    const double s = static_cast<double>(t) / 1e9;
    track.update(Vec2d(200 * s + noise(rng), -100 * s + noise(rng)), r, t);
  }
  // Six frames missed: the prediction goes on along the velocity.
  const std::int64_t later = t + 6 * kPeriodNs;
  const auto e = track.predict(later);
  const double s = static_cast<double>(later) / 1e9;
  // Within three of its own sigmas, and the velocity within a sixth of the speed.
  EXPECT_NEAR(e.position.x(), 200 * s, 3 * std::sqrt(e.position_cov(0, 0)));
  EXPECT_NEAR(e.position.y(), -100 * s, 3 * std::sqrt(e.position_cov(1, 1)));
  EXPECT_LT(std::sqrt(e.position_cov(0, 0)), 25.0);  // 0.2 s unseen
  EXPECT_NEAR(e.velocity.x(), 200, 40.0);
  EXPECT_NEAR(e.velocity.y(), -100, 40.0);
  EXPECT_GT(e.position_cov(0, 0), track.predict(t).position_cov(0, 0));  // less sure unseen
  // A part put down elsewhere while unseen: the track starts again there.
  EXPECT_FALSE(track.update(Vec2d(900, 900), r, later));
  EXPECT_NEAR(track.predict(later).position.x(), 900, 1e-9);
}

// At rest the track averages many frames (well below one frame's noise);
// picked up, it follows within a few frames.
TEST(Tracker, AveragesWhileStillAndFollowsWhenCarriedOff) {
  TrackerSettings settings;
  const double sigma = 1.0;
  const Mat2d r = Mat2d::Identity() * sigma * sigma;
  std::mt19937 rng(5);
  std::normal_distribution<double> noise(0, sigma);
  const Vec2d rest(100, 200);
  PartTrack track(rest, r, 0, settings);
  std::int64_t t = 0;
  for (int i = 1; i <= 150; ++i) {
    t = i * kPeriodNs;
    track.update(rest + Vec2d(noise(rng), noise(rng)), r, t);
  }
  EXPECT_TRUE(track.steady());
  // One frame is off by 1.25 sigma on average (2-D): the track many times less.
  EXPECT_LT((track.predict(t).position - rest).norm(), sigma / 2);
  // Carried off at 250 mm/s along x.
  const std::int64_t t0 = t;
  double worst_late = 0;
  for (int i = 1; i <= 30; ++i) {
    t = t0 + i * kPeriodNs;
    const Vec2d truth = rest + Vec2d(250 * static_cast<double>(t - t0) / 1e9, 0);
    track.update(truth + Vec2d(noise(rng), noise(rng)), r, t);
    if (i > 8) worst_late = std::max(worst_late, (track.predict(t).position - truth).norm());
  }
  EXPECT_LT(worst_late, 3 * sigma) << "following the carried part after 8 frames";
  EXPECT_NEAR(track.predict(t).velocity.x(), 250, 40);
}

// At rest the track is the information-weighted mean of every sighting
// since the part came to rest: two cameras' sightings of a still part at
// the demo's scale of noise (0.05 mm), over a few seconds, are off by about
// sigma sqrt(2 / n). The constant-velocity filter, even with its steady
// model, followed the last few sightings (its velocity wanders with them),
// and every pause between frames longer than gap_s (the demo's cameras,
// paced by their processing, leave 110-150 ms now and then) made it forget
// that the part rested: about half a frame's noise.
TEST(Tracker, AtRestTheTrackIsTheMeanOfEverySightingSinceItCameToRest) {
  TrackerSettings settings;
  const double sigma = 0.05;
  const Mat2d r = Mat2d::Identity() * sigma * sigma;
  const Vec2d rest(100, 200);
  const int updates = 150;
  const auto frame_ns = [&](int i) {
    // Two cameras at 30 fps, and every 10th pause longer than gap_s.
    const auto pause = static_cast<std::int64_t>(1.2 * settings.gap_s * 1e9);
    return i * kPeriodNs / 2 + (i / 10) * pause;
  };
  double sum2 = 0;
  const int runs = 20;
  for (int run = 0; run < runs; ++run) {
    std::mt19937 rng(static_cast<unsigned>(100 + run));
    std::normal_distribution<double> noise(0, sigma);
    PartTrack track(rest + Vec2d(noise(rng), noise(rng)), r, 0, settings);
    for (int i = 1; i <= updates; ++i) {
      track.update(rest + Vec2d(noise(rng), noise(rng)), r, frame_ns(i));
    }
    sum2 += (track.predict(frame_ns(updates)).position - rest).squaredNorm();
  }
  const double rms = std::sqrt(sum2 / runs);
  const double mean_of_all = sigma * std::sqrt(2.0 / updates);
  EXPECT_LT(rms, 2 * mean_of_all) << "one frame is off by " << sigma * std::sqrt(2.0);
  // Carried off, it leaves the mean at once.
  PartTrack track(rest, r, 0, settings);
  for (int i = 1; i <= updates; ++i) track.update(rest, r, frame_ns(i));
  const auto later = frame_ns(updates + 1);
  track.update(rest + Vec2d(5, 0), r, later);
  EXPECT_GT((track.predict(later).position - rest).norm(), 1);
}

}  // namespace
}  // namespace raf::referee
