// raf-sim's field renderer against its own ground truth: cv::aruco must find
// every visible marker where the truth says, to a fraction of a pixel.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdlib>
#include <fstream>
#include <iomanip>
#include <map>
#include <opencv2/aruco.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <sstream>

#include "raf/json_file.hpp"
#include "raf/sim/field_sim.hpp"

namespace fs = std::filesystem;
using raf::sim::FieldRenderer;
using raf::sim::Scenario;
using raf::sim::SimFrame;

namespace {

const fs::path kConfig = fs::path(RAF_SOURCE_DIR) / "config";

bool well_seen(const std::array<cv::Point2d, 4>& c, double min_side_px = 25);
// 7 cells of at least 3 px (see measurable()).
constexpr double kMinMeasurableHeightPx = 7 * 3;
double min_height_over_side(const std::array<cv::Point2d, 4>& c);
bool measurable(const std::array<cv::Point2d, 4>& c);

FieldRenderer make_renderer() {
  auto field = raf::load_field(kConfig / "field.json");
  auto parts = raf::load_parts(kConfig / "parts.json");
  EXPECT_TRUE(field.ok() && parts.ok());
  return FieldRenderer(*field, *parts);
}

Scenario scenario_from(const nlohmann::json& j) {
  auto s = Scenario::from_json(j, "test", kConfig);
  EXPECT_TRUE(s.ok()) << (s.ok() ? "" : s.error().message);
  return *s;
}

nlohmann::json paper_parts() {
  return nlohmann::json::parse(R"([
    {"id": 40, "type": "R", "x_mm": -388, "y_mm": -150, "yaw_deg": 90},
    {"id": 41, "type": "G", "x_mm": 307, "y_mm": 150, "yaw_deg": -90},
    {"id": 42, "type": "B", "x_mm": 245, "y_mm": -535, "yaw_deg": 0},
    {"id": 43, "type": "B", "x_mm": 695, "y_mm": -500, "yaw_deg": -35}])");
}

std::optional<std::array<cv::Point2d, 4>> edge_fit_corners(const cv::Mat& grey,
                                                           const std::array<cv::Point2d, 4>& c,
                                                           const raf::Intrinsics& in);

struct Accuracy {
  int expected = 0;                // visible in the truth
  int found = 0;                   // of those, detected
  int spurious = 0;                // detected with an id or at a place the truth does not have
  double mean_px = 0, max_px = 0;  // cv::aruco's own corners
  std::string max_at;              // which corner is the farthest
  double measurable_max_px = 0;    // cv::aruco's own, measurable markers only
  // The detected corners refined by fitting lines to the marker's edges,
  // over the measurable markers (see measurable()).
  int measurable_expected = 0, refined = 0;
  double refined_mean_px = 0, refined_max_px = 0;
  std::vector<int> missed;
  std::vector<int> detected;
  // Visible but not measurable (see measurable()): may be missed, and their
  // corners are not refined; each with why.
  std::vector<std::string> exempt;
  std::vector<std::string> worst;  // refined corners beyond 0.3 px
};

// cv::aruco as the test runs it: DICT_5X5_100, CORNER_REFINE_SUBPIX with a
// 3 px window (OpenCV's default 5 px lets corners of small markers stray into
// neighbouring cells), up to 100 iterations to 0.001 px.
cv::Ptr<cv::aruco::DetectorParameters> detector_parameters() {
  auto params = cv::aruco::DetectorParameters::create();
  params->cornerRefinementMethod = cv::aruco::CORNER_REFINE_SUBPIX;
  params->cornerRefinementWinSize = 3;
  params->cornerRefinementMaxIterations = 100;
  params->cornerRefinementMinAccuracy = 0.001;
  return params;
}

// Detects markers and compares each detected corner with the ground truth.
Accuracy check_detection(const SimFrame& frame) {
  std::map<int, std::array<cv::Point2d, 4>> truth, all;
  for (const auto& m : frame.truth.markers) {
    all[m.id] = m.corners_px;
    if (m.visible) truth[m.id] = m.corners_px;
  }
  for (const auto& p : frame.truth.parts) {
    all[p.id] = p.corners_px;
    if (p.visible) truth[p.id] = p.corners_px;
  }
  auto dict = cv::aruco::getPredefinedDictionary(cv::aruco::DICT_5X5_100);
  std::vector<std::vector<cv::Point2f>> corners;
  std::vector<int> ids;
  cv::aruco::detectMarkers(frame.image, dict, corners, ids, detector_parameters());
  cv::Mat grey;
  cv::cvtColor(frame.image, grey, cv::COLOR_BGR2GRAY);
  grey.convertTo(grey, CV_32F);
  Accuracy a;
  a.expected = int(truth.size());
  for (const auto& [id, c] : truth) {
    if (measurable(c)) {
      ++a.measurable_expected;
      continue;
    }
    std::ostringstream why;
    why << id << " (" << std::fixed << std::setprecision(1) << min_height_over_side(c)
        << " px high over a side, under " << kMinMeasurableHeightPx << ")";
    a.exempt.push_back(why.str());
  }
  double sum = 0, refined_sum = 0;
  int n = 0;
  std::map<int, bool> seen;
  for (std::size_t i = 0; i < ids.size(); ++i) {
    auto it = truth.find(ids[i]);
    if (it == truth.end()) {
      // Found although the truth calls it hidden (e.g. part of its quiet zone
      // covered): fine if it is where that marker is, wrong otherwise.
      const auto any = all.find(ids[i]);
      if (any == all.end() || cv::norm(cv::Point2d(corners[i][0]) - any->second[0]) > 30) {
        ++a.spurious;
        if (std::getenv("RAF_SIM_VERBOSE"))
          std::cout << "unexpected " << ids[i] << " at " << corners[i][0] << "\n";
      }
      continue;
    }
    seen[ids[i]] = true;
    std::array<cv::Point2d, 4> detected;
    for (int k = 0; k < 4; ++k) detected[std::size_t(k)] = corners[i][std::size_t(k)];
    if (std::getenv("RAF_SIM_VERBOSE")) {
      std::cout << "marker " << ids[i] << " side " << cv::norm(it->second[0] - it->second[1])
                << ":";
      for (int k = 0; k < 4; ++k)
        std::cout << " " << detected[std::size_t(k)] - it->second[std::size_t(k)];
      std::cout << "\n";
    }
    for (int k = 0; k < 4; ++k) {
      const double e = cv::norm(detected[std::size_t(k)] - it->second[std::size_t(k)]);
      sum += e;
      ++n;
      if (e > a.max_px) {
        a.max_px = e;
        a.max_at = std::to_string(ids[i]) + " corner " + std::to_string(k) + ", side " +
                   std::to_string(int(cv::norm(it->second[0] - it->second[1]))) + " px";
      }
    }
    if (!measurable(it->second)) continue;
    for (int k = 0; k < 4; ++k)
      a.measurable_max_px = std::max(
          a.measurable_max_px, cv::norm(detected[std::size_t(k)] - it->second[std::size_t(k)]));
    // Twice: the second fit samples the edges from better corners.
    auto fit = edge_fit_corners(grey, detected, frame.truth.intrinsics);
    if (fit) fit = edge_fit_corners(grey, *fit, frame.truth.intrinsics);
    if (!fit) {
      a.worst.push_back(std::to_string(ids[i]) + ": edges not measured");
      continue;
    }
    ++a.refined;
    for (int k = 0; k < 4; ++k) {
      const double e = cv::norm((*fit)[std::size_t(k)] - it->second[std::size_t(k)]);
      refined_sum += e;
      a.refined_max_px = std::max(a.refined_max_px, e);
      if (e > 0.3)
        a.worst.push_back(std::to_string(ids[i]) + " corner " + std::to_string(k) + ": " +
                          std::to_string(e) + " px");
    }
  }
  a.found = int(seen.size());
  a.detected = ids;
  for (const auto& [id, c] : truth)
    if (!seen.count(id)) {
      a.missed.push_back(id);
      if (std::getenv("RAF_SIM_VERBOSE"))
        std::cout << "missed " << id << " sides " << cv::norm(c[0] - c[1]) << " "
                  << cv::norm(c[1] - c[2]) << " " << cv::norm(c[2] - c[3]) << " "
                  << cv::norm(c[3] - c[0]) << "\n";
    }
  a.mean_px = n ? sum / n : 0;
  a.refined_mean_px = a.refined ? refined_sum / (4 * a.refined) : 0;
  return a;
}

// A marker seen well enough to measure its corners: sides of at least 25 px
// and not foreshortened below half (grazing wall markers are left out).
bool well_seen(const std::array<cv::Point2d, 4>& c, double min_side_px) {
  double lo = 1e9, hi = 0;
  for (int i = 0; i < 4; ++i) {
    const double side = cv::norm(c[std::size_t(i)] - c[std::size_t((i + 1) % 4)]);
    lo = std::min(lo, side);
    hi = std::max(hi, side);
  }
  return lo >= min_side_px && lo / hi >= 0.5;
}

// A marker whose edges can be measured: its cells at least 3 px across in
// both directions of the image, i.e. the quadrilateral at least 7 x 3 px
// high over each of its sides (area / side). The edge profile is sampled
// 2.5 px either side of an edge, into the one-cell black border and the
// white quiet zone; a smaller or more oblique marker (a wall marker seen
// edge-on) blurs its border into its inner cells.
double min_height_over_side(const std::array<cv::Point2d, 4>& c) {
  double area = 0;
  for (int i = 0; i < 4; ++i) area += c[std::size_t(i)].cross(c[std::size_t((i + 1) % 4)]);
  area = std::abs(area) / 2;
  double lo = 1e9;
  for (int i = 0; i < 4; ++i)
    lo = std::min(lo, area / cv::norm(c[std::size_t(i)] - c[std::size_t((i + 1) % 4)]));
  return lo;
}

bool measurable(const std::array<cv::Point2d, 4>& c) {
  return min_height_over_side(c) >= kMinMeasurableHeightPx;
}

double bilinear(const cv::Mat& g, cv::Point2d p) {
  const int x = int(std::floor(p.x)), y = int(std::floor(p.y));
  if (x < 0 || y < 0 || x + 1 >= g.cols || y + 1 >= g.rows) return -1;
  const double fx = p.x - x, fy = p.y - y;
  return (g.at<float>(y, x) * (1 - fx) + g.at<float>(y, x + 1) * fx) * (1 - fy) +
         (g.at<float>(y + 1, x) * (1 - fx) + g.at<float>(y + 1, x + 1) * fx) * fy;
}

// Corners measured from the image without the detector: points where each
// black border edge crosses half-way between black and its white quiet zone,
// undistorted, fitted with a straight line per edge, adjacent lines intersected
// and projected back through the lens.
std::optional<std::array<cv::Point2d, 4>> edge_fit_corners(const cv::Mat& grey,
                                                           const std::array<cv::Point2d, 4>& c,
                                                           const raf::Intrinsics& in) {
  const cv::Point2d centre = (c[0] + c[1] + c[2] + c[3]) * 0.25;
  std::array<cv::Vec4f, 4> lines;
  for (int e = 0; e < 4; ++e) {
    const cv::Point2d a = c[std::size_t(e)], b = c[std::size_t((e + 1) % 4)];
    const cv::Point2d dir = (b - a) / cv::norm(b - a);
    cv::Point2d n(-dir.y, dir.x);
    if (n.dot((a + b) * 0.5 - centre) < 0) n = -n;
    std::vector<cv::Point2f> edge;
    for (int k = 0; k < 12; ++k) {
      const cv::Point2d p = a + (0.2 + 0.6 * k / 11.0) * (b - a);
      // The edge's offset from the area under the profile (exact for
      // box-filtered pixels, unlike a half-level crossing).
      const double black = bilinear(grey, p - 2.5 * n), white = bilinear(grey, p + 2.5 * n);
      if (black < 0 || white < 0 || white - black < 60) {
        if (std::getenv("RAF_SIM_VERBOSE"))
          std::cout << "edge " << e << " at " << p << ": black " << black << " white " << white
                    << "\n";
        return std::nullopt;
      }
      double dark = 0;
      constexpr double kStep = 0.01;
      for (double s = -2 + kStep / 2; s < 2; s += kStep)
        dark += std::clamp((white - bilinear(grey, p + s * n)) / (white - black), 0.0, 1.0) * kStep;
      edge.push_back(cv::Point2f(p + (dark - 2) * n));
    }
    if (edge.size() < 8) return std::nullopt;
    std::vector<cv::Point2f> undistorted;
    cv::undistortPoints(
        edge, undistorted, camera_matrix(in), dist_coeffs(in), cv::noArray(), cv::noArray(),
        cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 100, 1e-12));
    cv::fitLine(undistorted, lines[std::size_t(e)], cv::DIST_L2, 0, 1e-9, 1e-9);
  }
  std::vector<cv::Point3d> corners3;
  for (int e = 0; e < 4; ++e) {
    const cv::Vec4f& l1 = lines[std::size_t((e + 3) % 4)];
    const cv::Vec4f& l2 = lines[std::size_t(e)];
    // p1 + s d1 = p2 + t d2
    const double det = double(l1[0]) * -l2[1] + double(l2[0]) * l1[1];
    const double dx = l2[2] - l1[2], dy = l2[3] - l1[3];
    const double s = (dx * -l2[1] + l2[0] * dy) / det;
    corners3.emplace_back(l1[2] + s * l1[0], l1[3] + s * l1[1], 1.0);
  }
  std::vector<cv::Point2d> px;
  cv::projectPoints(corners3, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0), camera_matrix(in),
                    dist_coeffs(in), px);
  return std::array<cv::Point2d, 4>{px[0], px[1], px[2], px[3]};
}

struct EdgeFit {
  int measured = 0;
  double mean_px = 0, max_px = 0;
};

EdgeFit check_edge_fit(const SimFrame& frame) {
  cv::Mat grey;
  cv::cvtColor(frame.image, grey, cv::COLOR_BGR2GRAY);
  grey.convertTo(grey, CV_32F);
  EdgeFit r;
  double sum = 0;
  auto measure = [&](int id, const std::array<cv::Point2d, 4>& truth) {
    if (!well_seen(truth, 30)) return;
    auto fit = edge_fit_corners(grey, truth, frame.truth.intrinsics);
    if (!fit) return;
    ++r.measured;
    for (int k = 0; k < 4; ++k) {
      const double e = cv::norm((*fit)[std::size_t(k)] - truth[std::size_t(k)]);
      if (std::getenv("RAF_SIM_VERBOSE") && e > 0.1)
        std::cout << "edge fit " << id << " corner " << k << " "
                  << (*fit)[std::size_t(k)] - truth[std::size_t(k)] << " side "
                  << cv::norm(truth[0] - truth[1]) << "\n";
      sum += e;
      r.max_px = std::max(r.max_px, e);
    }
  };
  for (const auto& m : frame.truth.markers)
    if (m.visible) measure(m.id, m.corners_px);
  for (const auto& p : frame.truth.parts)
    if (p.visible) measure(p.id, p.corners_px);
  r.mean_px = r.measured ? sum / (4 * r.measured) : 0;
  return r;
}

std::string describe(const Accuracy& a) {
  std::ostringstream s;
  s << a.found << "/" << a.expected << " visible markers found, " << a.spurious
    << " unexpected, cv::aruco's corners mean " << a.mean_px << " px, max " << a.max_px << " px ("
    << a.max_at << "), on measurable markers max " << a.measurable_max_px
    << " px from the truth; refined by edge lines " << a.refined << "/" << a.measurable_expected
    << " measurable, mean " << a.refined_mean_px << " px, max " << a.refined_max_px << " px";
  for (const auto& w : a.worst) s << "; " << w;
  if (!a.missed.empty()) {
    s << ", missed:";
    for (int id : a.missed) s << " " << id;
  }
  if (!a.exempt.empty()) {
    s << "; exempt from detection and refinement (not measurable):";
    for (const auto& e : a.exempt) s << " " << e;
  }
  return s.str();
}

// Every visible marker cv::aruco missed is one of the exempt (unmeasurable).
void expect_only_exempt_missed(const Accuracy& a) {
  for (int id : a.missed) {
    const std::string prefix = std::to_string(id) + " (";
    const bool exempt = std::any_of(a.exempt.begin(), a.exempt.end(),
                                    [&](const std::string& e) { return e.rfind(prefix, 0) == 0; });
    EXPECT_TRUE(exempt) << "missed measurable marker " << id << ": " << describe(a);
  }
}

// The two checks of a noiseless frame against its ground truth:
// - geometry: corners measured from the edges around the true corners (no
//   detector) within 0.2 px of the truth, 0.05 px on average, on markers of
//   30 px and more;
// - cv::aruco (detector_parameters()) finds every measurable visible marker
//   (see measurable(); the others, wall markers seen nearly edge-on, may be
//   missed) and nothing that is not there, and its corners refined by lines
//   fitted to the marker's four edges (edge_fit_corners seeded with the
//   detected corners, twice) are each within 0.3 px of the truth.
//   cv::aruco's own corners are bounded as regressions (mean 0.3 px), not
//   at 0.3 px each: cornerSubPix is exact for chessboard saddles, not for
//   the L-shaped outer corner of a marker, and pulls it 0.2-0.35 px into
//   the black square even on 55 px markers (also on a marker warped with
//   cv::warpPerspective), while the rendered edges agree with the truth
//   within 0.03-0.04 px on average.
void expect_truth_matches_image(const SimFrame& frame, const std::string& what, int min_markers) {
  const EdgeFit e = check_edge_fit(frame);
  std::cout << "[ " << what << " ] edge fit on " << e.measured << " markers: mean " << e.mean_px
            << " px, max " << e.max_px << " px\n";
  EXPECT_GE(e.measured, min_markers / 2);
  EXPECT_LT(e.mean_px, 0.05);
  EXPECT_LT(e.max_px, 0.2);
  const Accuracy a = check_detection(frame);
  std::cout << "[ " << what << " ] aruco: " << describe(a) << "\n";
  std::cout << "[ " << what << " ] exempt (visible, not measurable, may be missed):";
  for (const auto& e : a.exempt) std::cout << " " << e;
  std::cout << (a.exempt.empty() ? " none\n" : "\n");
  EXPECT_GE(a.expected, min_markers);
  EXPECT_GE(a.measurable_expected, min_markers);
  EXPECT_GE(a.found, a.expected - 2) << describe(a);
  expect_only_exempt_missed(a);
  EXPECT_EQ(a.refined, a.measurable_expected) << describe(a);
  EXPECT_LE(a.refined_max_px, 0.3) << describe(a);
  EXPECT_EQ(a.spurious, 0) << describe(a);
  // Regression bounds on cv::aruco's own corners, as measured with margin
  // (pinhole / distorted: mean 0.26 / 0.23 px; max on measurable markers
  // 0.39 / 0.57 px; max on all, the exempt ones included, 1.74 / 0.72 px).
  EXPECT_LE(a.mean_px, 0.3) << describe(a);
  EXPECT_LE(a.measurable_max_px, 0.75) << describe(a);
  EXPECT_LE(a.max_px, 2.5) << describe(a);
}

nlohmann::json base_scenario() {
  return {{"schema", "raf.sim.scenario/1"},
          {"seed", 7},
          {"fps", 10},
          {"frames", 2},
          {"photometry", "off"},
          {"parts", paper_parts()}};
}

}  // namespace

TEST(SimField, PinholeCameraTruthMatchesTheImage) {
  auto j = base_scenario();
  j["camera"] = {{"width_px", 1640},
                 {"height_px", 1232},
                 {"fx", 1357.1},
                 {"fy", 1357.1},
                 {"cx", 820},
                 {"cy", 616},
                 {"eye_mm", {-300, -900, 1300}},
                 {"target_mm", {0, 0, 0}}};
  const SimFrame frame = make_renderer().render(scenario_from(j), 0, true);
  expect_truth_matches_image(frame, "pinhole", 30);
}

TEST(SimField, DistortedPaperCameraTruthMatchesTheImage) {
  auto s = Scenario::load(kConfig / "scenarios" / "paper-static-binned.json", kConfig);
  ASSERT_TRUE(s.ok()) << s.error().message;
  const SimFrame frame = make_renderer().render(*s, 0, true);
  ASSERT_FALSE(frame.truth.intrinsics.dist.empty());
  ASSERT_NE(frame.truth.intrinsics.dist[0], 0.0);
  expect_truth_matches_image(frame, "distorted", 25);
  int parts_visible = 0;
  for (const auto& p : frame.truth.parts) parts_visible += p.visible;
  EXPECT_GE(parts_visible, 3);
}

TEST(SimField, RobotHidesThePartItStandsOn) {
  auto j = base_scenario();
  j["camera"] = {
      {"profile", "pi-v2-binned"}, {"eye_mm", {0, -700, 1500}}, {"target_mm", {0, 0, 0}}};
  j["clutter"] = {
      {{"name", "robot"}, {"size_mm", {200, 200, 160}}, {"x_mm", -388}, {"y_mm", -150}}};
  const SimFrame frame = make_renderer().render(scenario_from(j), 0, true);
  std::map<int, bool> visible;
  for (const auto& p : frame.truth.parts) visible[p.id] = p.visible;
  EXPECT_FALSE(visible[40]);
  EXPECT_TRUE(visible[41]);
  const Accuracy a = check_detection(frame);
  EXPECT_EQ(std::count(a.detected.begin(), a.detected.end(), 40), 0) << describe(a);
  EXPECT_EQ(std::count(a.detected.begin(), a.detected.end(), 41), 1) << describe(a);
  EXPECT_EQ(a.spurious, 0) << describe(a);
  EXPECT_EQ(a.refined, a.measurable_expected) << describe(a);
  expect_only_exempt_missed(a);
}

TEST(SimField, SameSeedSameBytesOtherSeedOtherBytes) {
  auto s = Scenario::load(kConfig / "scenarios" / "paper-static-binned.json", kConfig);
  ASSERT_TRUE(s.ok()) << s.error().message;
  const cv::Mat a = make_renderer().render(*s, 1, false).image;
  const cv::Mat b = make_renderer().render(*s, 1, false).image;
  ASSERT_EQ(a.size(), b.size());
  EXPECT_EQ(cv::norm(a, b, cv::NORM_INF), 0.0);
  auto j = s->json();
  j["seed"] = 41;
  const cv::Mat c = make_renderer().render(scenario_from(j), 1, false).image;
  EXPECT_GT(cv::norm(a, c, cv::NORM_L1), 0.0);
  // Noise differs from frame to frame of one scenario.
  const cv::Mat d = make_renderer().render(*s, 2, false).image;
  EXPECT_GT(cv::norm(a, d, cv::NORM_L1), 0.0);
}

// A static camera redraws only what moved and blurs only there: frames drawn
// one after the other must be the bytes of frames drawn from scratch.
TEST(SimField, IncrementalFramesEqualFramesDrawnFromScratch) {
  auto j = base_scenario();
  j["camera"] = {
      {"profile", "pi-v2-binned"}, {"eye_mm", {-850, 600, 900}}, {"target_mm", {0, 0, 0}}};
  j["frames"] = 6;
  j["photometry"] = "realistic";
  j["parts"][0]["path"] = {{{"t_s", 0}, {"x_mm", -250}, {"y_mm", -150}, {"yaw_deg", 0}},
                           {{"t_s", 0.5}, {"x_mm", -150}, {"y_mm", -100}, {"yaw_deg", 30}}};
  j["clutter"] = {{{"name", "robot"},
                   {"size_mm", {200, 200, 150}},
                   {"path",
                    {{{"t_s", 0}, {"x_mm", 0}, {"y_mm", -300}},
                     {{"t_s", 0.5}, {"x_mm", 100}, {"y_mm", -200}, {"yaw_deg", 20}}}}}};
  const Scenario s = scenario_from(j);
  FieldRenderer sequence = make_renderer();
  for (int frame = 0; frame < 6; ++frame) {
    const bool noiseless = frame == 3;  // switching the photometry off and on again
    const cv::Mat a = sequence.render(s, frame, noiseless).image;
    const cv::Mat b = make_renderer().render(s, frame, noiseless).image;
    ASSERT_EQ(a.size(), b.size());
    EXPECT_EQ(cv::norm(a, b, cv::NORM_INF), 0.0) << "frame " << frame;
  }
  // One renderer switching scenarios: A (defocus 1.5 px) frame 0, B (no
  // defocus, photometry still on) frames 0 and 1, then A frame 1. A's blurred
  // frame must not be patched from where B's frames changed.
  auto ja = j, jb = j;
  ja["photometry"] = {{"defocus_sigma_px", 1.5}};
  jb["photometry"] = {{"defocus_sigma_px", 0}};
  const Scenario a = scenario_from(ja), b = scenario_from(jb);
  FieldRenderer switching = make_renderer();
  const std::vector<std::pair<const Scenario*, int>> order = {{&a, 0}, {&b, 0}, {&b, 1}, {&a, 1}};
  for (const auto& [scenario, frame] : order) {
    const cv::Mat x = switching.render(*scenario, frame, false).image;
    const cv::Mat y = make_renderer().render(*scenario, frame, false).image;
    EXPECT_EQ(cv::norm(x, y, cv::NORM_INF), 0.0)
        << (scenario == &a ? "A" : "B") << " frame " << frame << " after switching scenarios";
  }
}

// The defocus is an 8-bit fixed-point Gaussian; over the whole allowed range
// of sigma it must stay the Gaussian cv::GaussianBlur gives, within a level
// (measured: the same bytes; rounding each tap and adding the loss to the
// centre gave 2 levels at 4 px and 3 at 8 px).
TEST(SimField, DefocusIsGaussianOverItsWholeRange) {
  auto j = base_scenario();
  j["camera"] = {
      {"profile", "pi-v2-binned"}, {"eye_mm", {-850, 600, 900}}, {"target_mm", {0, 0, 0}}};
  FieldRenderer r = make_renderer();
  const cv::Mat clean = r.render(scenario_from(j), 0, true).image;
  for (double sigma : {0.6, 1.5, 4.0, 8.0}) {
    j["photometry"] = {{"preset", "off"}, {"defocus_sigma_px", sigma}};
    const cv::Mat blurred = r.render(scenario_from(j), 0, false).image;
    cv::Mat reference, diff;
    cv::GaussianBlur(clean, reference, cv::Size(), sigma, sigma, cv::BORDER_REFLECT_101);
    cv::absdiff(blurred, reference, diff);
    const double max = cv::norm(diff, cv::NORM_INF);
    const double mean = cv::mean(diff.reshape(1))[0];
    std::cout << "[ defocus " << sigma << " px ] vs cv::GaussianBlur: mean " << mean
              << " levels, max " << max << " (blur changed the frame by up to "
              << cv::norm(blurred, clean, cv::NORM_INF) << ")\n";
    EXPECT_GT(cv::norm(blurred, clean, cv::NORM_INF), 20.0) << "sigma " << sigma;
    EXPECT_LE(max, 1.0) << "sigma " << sigma;
    EXPECT_LT(mean, 0.01) << "sigma " << sigma;
  }
}

TEST(SimField, BadScenariosAreRefusedNamingTheKey) {
  auto good = base_scenario();
  good["camera"] = {
      {"profile", "pi-v2-binned"}, {"eye_mm", {0, -700, 1500}}, {"target_mm", {0, 0, 0}}};
  ASSERT_TRUE(Scenario::from_json(good, "s.json", kConfig).ok());
  auto expect_error = [&](nlohmann::json j, const std::string& needle) {
    auto r = Scenario::from_json(j, "s.json", kConfig);
    ASSERT_FALSE(r.ok()) << "accepted, expected an error with " << needle;
    EXPECT_NE(r.error().message.find(needle), std::string::npos) << r.error().message;
  };
  auto j = good;
  j["parts"][1]["id"] = 99;
  expect_error(j, "parts[1].id: unknown part id 99");
  j = good;
  j["camera"]["eye_mm"] = {0, 0, -10};
  expect_error(j, "camera.eye_mm: camera at or below the floor");
  j = good;
  j["camera"]["eye_mm"] = {-470, 575, 65};
  expect_error(j, "camera.eye_mm: camera inside wall 'incoming_wall'");
  j = good;
  j.erase("camera");
  expect_error(j, "camera: missing");
  j = good;
  j["camera"]["profile"] = "no-such-camera";
  expect_error(j, "camera.profile");
  j = good;
  j["parts"][0]["type"] = "X";
  expect_error(j, "parts[0].type");
  j = good;
  j["parts"][0] = {
      {"id", 40},
      {"type", "R"},
      {"path", {{{"t_s", 1}, {"x_mm", 0}, {"y_mm", 0}}, {{"t_s", 0.5}, {"x_mm", 0}, {"y_mm", 0}}}}};
  expect_error(j, "parts[0].path[1].t_s");
  j = good;
  j["photometry"] = {{"vignetting", "lots"}};
  expect_error(j, "photometry.vignetting");
  // Photometry out of its range (a huge defocus or motion blur would
  // allocate gigabytes or overflow the kernel's size).
  for (const auto& [key, value] :
       std::vector<std::pair<std::string, nlohmann::json>>{{"defocus_sigma_px", 1e6},
                                                           {"defocus_sigma_px", 1e9},
                                                           {"defocus_sigma_px", 8.5},
                                                           {"defocus_sigma_px", -1},
                                                           {"motion_blur_px", 1e5},
                                                           {"motion_blur_px", -2},
                                                           {"read_noise_dn", -0.5},
                                                           {"read_noise_dn", 1e4},
                                                           {"shot_noise_gain", -1},
                                                           {"exposure", 0},
                                                           {"exposure", -1},
                                                           {"exposure", 1e3},
                                                           {"gamma", 0},
                                                           {"gamma", 100},
                                                           {"jpeg_quality", 101},
                                                           {"jpeg_quality", -5},
                                                           {"vignetting", 1},
                                                           {"light_gradient", -0.1},
                                                           {"shadow_strength", 1.5},
                                                           {"shadow_blur_mm", 0},
                                                           {"shadow_blur_mm", 1e6},
                                                           {"shadow_offset_mm", {1e7, 0}},
                                                           {"motion_blur_angle_deg", 1e30},
                                                           {"light_angle_deg", -1e30}}) {
    j = good;
    j["photometry"] = {{key, value}};
    expect_error(j, "s.json: photometry." + key + ": must");
  }
  for (const auto& [key, value] : std::vector<std::pair<std::string, nlohmann::json>>{
           {"defocus_sigma_px", 8}, {"motion_blur_px", 50}, {"jpeg_quality", 1}}) {
    j = good;
    j["photometry"] = {{key, value}};
    EXPECT_TRUE(Scenario::from_json(j, "s.json", kConfig).ok()) << key << " " << value;
  }
  j = good;
  j["parts"][0]["path"] = {{{"t_s", 0}, {"x_mm", -388}, {"y_mm", -150}, {"type", "Q"}}};
  expect_error(j, "parts[0].path[0].type");
  // Standing in machine A's wall, or pushed through it on a straight path.
  j = good;
  j["parts"][0] = {{"id", 40}, {"type", "R"}, {"x_mm", -347.5}, {"y_mm", -100}};
  expect_error(j, "parts[0]: part 40 stands in wall 'machine_A_wall'");
  j = good;
  j["parts"][0] = {{"id", 40},
                   {"type", "R"},
                   {"path",
                    {{{"t_s", 0}, {"x_mm", -500}, {"y_mm", -100}},
                     {{"t_s", 4}, {"x_mm", -200}, {"y_mm", -100}}}}};
  expect_error(
      j, "parts[0].path[1]: part 40 passes through wall 'machine_A_wall' at t = 1.33 s (mark");
  // The same way carried by a robot, or lifted over the wall: accepted.
  auto carried = j;
  carried["parts"][0]["path"][1]["carried"] = true;
  EXPECT_TRUE(Scenario::from_json(carried, "s.json", kConfig).ok());
  auto lifted = j;
  for (auto& key : lifted["parts"][0]["path"]) key["z_mm"] = 200;
  EXPECT_TRUE(Scenario::from_json(lifted, "s.json", kConfig).ok());
  // A malformed file: the parser's message with the file's name.
  const fs::path bad = fs::temp_directory_path() / "raf_sim_bad_scenario.json";
  std::ofstream(bad) << "{\"schema\": \"raf.sim.scenario/1\", \"fps\": 10,";
  auto r = Scenario::load(bad, kConfig);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("not valid JSON"), std::string::npos) << r.error().message;
  EXPECT_NE(r.error().message.find(bad.string()), std::string::npos) << r.error().message;
  fs::remove(bad);
}

// A machine's work: a keyframe's "type" changes the part's colour and its
// ground-truth type from that time on.
TEST(SimField, PartTypeFollowsItsKeyframes) {
  auto j = base_scenario();
  j["camera"] = {
      {"profile", "pi-v2-binned"}, {"eye_mm", {0, -700, 1500}}, {"target_mm", {0, 0, 0}}};
  j["frames"] = 30;
  j["parts"][0]["path"] = {
      {{"t_s", 0}, {"x_mm", -388}, {"y_mm", -150}, {"yaw_deg", 90}},
      {{"t_s", 1}, {"x_mm", -388}, {"y_mm", -150}, {"yaw_deg", 90}, {"type", "G"}},
      {{"t_s", 2}, {"x_mm", -388}, {"y_mm", -150}, {"yaw_deg", 90}, {"type", "B"}}};
  const Scenario s = scenario_from(j);
  FieldRenderer r = make_renderer();
  auto parts = raf::load_parts(kConfig / "parts.json");
  ASSERT_TRUE(parts.ok());
  for (const auto& [frame, type] : {std::pair(5, "R"), std::pair(15, "G"), std::pair(25, "B")}) {
    const SimFrame f = r.render(s, frame, true);
    ASSERT_EQ(f.truth.parts[0].id, 40);
    EXPECT_EQ(f.truth.parts[0].type, type) << "frame " << frame;
    // The body beside the white label: the middle of the top face's long
    // side, between the marker's corner and the body's edge.
    const auto& c = f.truth.parts[0].corners_px;
    const cv::Point2d centre = (c[0] + c[1] + c[2] + c[3]) * 0.25;
    const cv::Point2d side = (c[1] + c[2]) * 0.5;
    const cv::Point2d probe = centre + (side - centre) * 1.9;
    const cv::Vec3b px = f.image.at<cv::Vec3b>(cv::Point(probe));
    const auto& want = parts->colors_bgr.at(type);
    // Shading scales the albedo; the dominant channel is the type's.
    int strongest = 0;
    for (int k = 1; k < 3; ++k)
      if (want[std::size_t(k)] > want[std::size_t(strongest)]) strongest = k;
    for (int k = 0; k < 3; ++k)
      if (k != strongest) {
        EXPECT_GT(px[strongest], px[k] + 30) << "frame " << frame << " " << px;
      }
  }
}

TEST(SimField, GroundTruthRoundTripsThroughJson) {
  auto s = Scenario::load(kConfig / "scenarios" / "paper-static-binned.json", kConfig);
  ASSERT_TRUE(s.ok()) << s.error().message;
  const auto truth = make_renderer().render(*s, 3, true).truth;
  const auto j = raf::sim::to_json(truth);
  auto back = raf::sim::frame_truth_from_json(nlohmann::json::parse(j.dump()));
  ASSERT_TRUE(back.ok()) << back.error().message;
  EXPECT_EQ(raf::sim::to_json(*back), j);
  EXPECT_EQ(back->frame, 3);
  EXPECT_EQ(back->t_capture_ns, 300000000);
  ASSERT_EQ(back->parts.size(), 4u);
  EXPECT_EQ(back->parts[0].id, 40);
  EXPECT_DOUBLE_EQ(back->parts[0].x_mm, -388);
  auto broken = j;
  broken["parts"][0].erase("corners_px");
  auto r = raf::sim::frame_truth_from_json(broken);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("parts[0].corners_px"), std::string::npos) << r.error().message;
}

TEST(SimField, CameraPoseAndProjectionAgree) {
  const auto pose = raf::sim::CameraPose::look_at({-850, 600, 900}, {0, 0, 0});
  const cv::Vec3d eye = pose.position_mm();
  EXPECT_NEAR(eye[0], -850, 1e-9);
  EXPECT_NEAR(eye[2], 900, 1e-9);
  raf::Intrinsics in{1640, 1232, 1357.1, 1357.1, 820, 616, {}, 0};
  const auto px = raf::sim::project_points(in, pose, {{0, 0, 0}, {0, 0, 100}});
  EXPECT_NEAR(px[0].x, in.cx, 1e-6);  // the target is at the principal point
  EXPECT_NEAR(px[0].y, in.cy, 1e-6);
  EXPECT_LT(px[1].y, px[0].y);  // up in the field is up in the image
}

TEST(SimField, CommandLineWritesFramesTruthAndTimestamps) {
  const fs::path out = fs::temp_directory_path() / "raf_sim_cli_test";
  fs::remove_all(out);
  auto j = base_scenario();
  j["camera"] = {{"width_px", 320},
                 {"height_px", 240},
                 {"fx", 300},
                 {"fy", 300},
                 {"cx", 160},
                 {"cy", 120},
                 {"eye_mm", {0, -900, 1200}},
                 {"target_mm", {0, 0, 0}}};
  j["frames"] = 3;
  j["photometry"] = "realistic";
  const fs::path scenario = fs::temp_directory_path() / "raf_sim_cli_scenario.json";
  std::ofstream(scenario) << j.dump();
  const std::string cmd = std::string(RAF_BINARY_DIR) + "/services/sim/raf-sim --config " +
                          kConfig.string() + " --scenario " + scenario.string() + " --out " +
                          out.string() + " 2>/dev/null";
  ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
  std::ifstream stamps(out / "timestamps.txt");
  std::string name;
  long long t = 0;
  std::vector<long long> times;
  while (stamps >> name >> t) {
    times.push_back(t);
    EXPECT_FALSE(cv::imread((out / name).string()).empty()) << name;
  }
  EXPECT_EQ(times, (std::vector<long long>{0, 100000000, 200000000}));
  auto truth = raf::load_json_file(out / "frame_000002.json");
  ASSERT_TRUE(truth.ok());
  auto parsed = raf::sim::frame_truth_from_json(*truth);
  ASSERT_TRUE(parsed.ok()) << parsed.error().message;
  EXPECT_EQ(parsed->frame, 2);
  // A refused scenario: exit code 1 and the key on stderr.
  j["parts"][0]["id"] = 99;
  std::ofstream(scenario) << j.dump();
  const std::string bad = std::string(RAF_BINARY_DIR) + "/services/sim/raf-sim --config " +
                          kConfig.string() + " --scenario " + scenario.string() + " --out " +
                          out.string() + " > " + (out / "err.txt").string() + " 2>&1";
  EXPECT_NE(std::system(bad.c_str()), 0);
  std::ifstream err(out / "err.txt");
  std::stringstream text;
  text << err.rdbuf();
  EXPECT_NE(text.str().find("parts[0].id"), std::string::npos) << text.str();
  fs::remove_all(out);
  fs::remove(scenario);
}

TEST(SimField, ShippedScenariosLoad) {
  int n = 0;
  for (const auto& e : fs::directory_iterator(kConfig / "scenarios")) {
    if (e.path().extension() != ".json") continue;
    auto s = Scenario::load(e.path(), kConfig);
    EXPECT_TRUE(s.ok()) << e.path() << ": " << (s.ok() ? "" : s.error().message);
    ++n;
  }
  EXPECT_GE(n, 5);
}

// A second camera's view of a run: "extends" takes the other scenario and
// merges this one's keys over it, so both cameras see the same parts, robot
// and times; a missing base is an error naming both files.
TEST(SimField, ASecondCameraViewExtendsTheRunItSees) {
  auto a = Scenario::load(kConfig / "scenarios" / "round3.json", kConfig);
  auto b = Scenario::load(kConfig / "scenarios" / "round3-corner-b.json", kConfig);
  ASSERT_TRUE(a.ok()) << a.error().message;
  ASSERT_TRUE(b.ok()) << b.error().message;
  EXPECT_EQ(a->json()["parts"], b->json()["parts"]);
  EXPECT_EQ(a->json()["clutter"], b->json()["clutter"]);  // the robot
  EXPECT_EQ(a->frame_count(), b->frame_count());
  EXPECT_NE(a->json()["camera"], b->json()["camera"]);
  EXPECT_FALSE(b->json().contains("extends"));
  const fs::path bad = fs::temp_directory_path() / "raf-sim-extends-missing.json";
  std::ofstream(bad) << R"({"extends": "no-such-scenario.json", "name": "x"})";
  auto missing = Scenario::load(bad, kConfig);
  ASSERT_FALSE(missing.ok());
  EXPECT_NE(missing.error().message.find("no-such-scenario.json"), std::string::npos)
      << missing.error().message;
  EXPECT_NE(missing.error().message.find("extends"), std::string::npos);
  fs::remove(bad);
}

// The round-3 run: every part ends in the outgoing warehouse, and each wait at
// a machine input lasts longer than the processing delay of config/rules.json.
TEST(SimField, Round3WaitsLongerThanTheDelayAndDeliversEverything) {
  auto s = Scenario::load(kConfig / "scenarios" / "round3.json", kConfig);
  ASSERT_TRUE(s.ok()) << s.error().message;
  auto rules = raf::load_json_file(kConfig / "rules.json");
  ASSERT_TRUE(rules.ok());
  const double delay = (*rules)["machine_processing_delay_s"].get<double>();
  const auto& timing = s->json()["timing"];
  EXPECT_GE(timing["machine_processing_delay_s"].get<double>(), delay);
  auto field = raf::load_field(kConfig / "field.json");
  ASSERT_TRUE(field.ok());
  // Placements per part, in time order: a machine input must be left no
  // sooner than `delay` after the part was put there.
  std::map<int, std::vector<std::pair<double, std::string>>> placed;
  for (const auto& p : timing["placements"])
    placed[p["part"].get<int>()].emplace_back(p["t_s"].get<double>(),
                                              p["placed"].get<std::string>());
  int machine_visits = 0;
  for (const auto& [id, list] : placed)
    for (std::size_t i = 0; i + 1 < list.size(); ++i) {
      const raf::Zone* z = field->zone(list[i].second);
      ASSERT_NE(z, nullptr) << list[i].second;
      if (z->kind != raf::ZoneKind::MachineInput) continue;
      ++machine_visits;
      // The part leaves when the next carry starts: its next placement minus the carry.
      EXPECT_GT(list[i + 1].first - list[i].first, delay) << "part " << id << " at " << z->name;
    }
  EXPECT_EQ(machine_visits, 4);  // greens at B twice, red at A then B
  // Ground truth of the last frame: every part in an outgoing slot, in view.
  const auto truth = make_renderer().render(*s, s->frame_count() - 1, true).truth;
  ASSERT_EQ(truth.parts.size(), 4u);
  for (const auto& p : truth.parts) {
    const raf::Zone* z = field->zone_at({p.x_mm, p.y_mm});
    ASSERT_NE(z, nullptr) << p.id;
    EXPECT_EQ(z->kind, raf::ZoneKind::Outgoing) << p.id;
    EXPECT_TRUE(p.visible) << p.id;
  }
}
