// bench_mechatag: the paper's 8 cases over its sweeps on simulator plates:
// recognition rate, centre error against ground truth, RMSE, circularity,
// eccentricity, pose error and time, for our detector, cv::HoughCircles and
// cv::SimpleBlobDetector on the same images. Writes a Markdown report.
#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/features2d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>
#include <thread>

#include "dev_sample.hpp"
#include "raf/mechatag/detector.hpp"
#include "raf/sim/plate.hpp"

namespace {

using namespace raf;
using Clock = std::chrono::steady_clock;

struct Found {
  bool ok = false;
  std::array<cv::Point2d, 2> center;
  std::array<std::vector<cv::Point2d>, 2> rim;  // sampled detected contour
  std::array<double, 2> circ{}, ecc{};
};

struct Stats {
  int images = 0, recognised = 0;
  std::vector<double> err, err_noisy, rmse, circ, ecc, ms, pose_t, pose_r;
};

double median(std::vector<double> v) {
  if (v.empty()) return NAN;
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}
double mean(const std::vector<double>& v) {
  double s = 0;
  for (double x : v) s += x;
  return v.empty() ? NAN : s / v.size();
}

std::vector<cv::Point2d> circle_points(cv::Point2d c, double a, double b, double angle_deg) {
  std::vector<cv::Point2d> out;
  const double t = angle_deg * CV_PI / 180;
  for (int k = 0; k < 64; ++k) {
    const double s = 2 * CV_PI * k / 64;
    out.push_back({c.x + a * std::cos(s) * std::cos(t) - b * std::sin(s) * std::sin(t),
                   c.y + a * std::cos(s) * std::sin(t) + b * std::sin(s) * std::cos(t)});
  }
  return out;
}

// Two circles (small, large) nearest to the truth, by radius order.
Found pair_from_circles(std::vector<std::pair<cv::Point2d, double>> c, const sim::PlateTruth& t) {
  Found f;
  if (c.size() < 2) return f;
  for (int h = 0; h < 2; ++h) {
    auto best = std::min_element(c.begin(), c.end(), [&](auto& a, auto& b) {
      return cv::norm(a.first - t.holes[h].center_px) < cv::norm(b.first - t.holes[h].center_px);
    });
    f.center[h] = best->first;
    f.rim[h] = circle_points(best->first, best->second, best->second, 0);
    f.circ[h] = 1;
    f.ecc[h] = 0;
    if (h == 1 && best->second <= cv::norm(f.rim[0][0] - f.center[0])) return f;  // wrong identity
  }
  f.ok = true;
  return f;
}

Found run_hough(const cv::Mat& img, const sim::PlateTruth& t) {
  cv::Mat blurred;
  cv::GaussianBlur(img, blurred, cv::Size(5, 5), 1.2);
  std::vector<cv::Vec3f> circles;
  cv::HoughCircles(blurred, circles, cv::HOUGH_GRADIENT, 1, 60, 100, 25, 25, 110);
  std::vector<std::pair<cv::Point2d, double>> c;
  for (const auto& v : circles) c.push_back({{v[0], v[1]}, v[2]});
  return pair_from_circles(c, t);
}

Found run_blob(const cv::Mat& img, const sim::PlateTruth& t) {
  cv::SimpleBlobDetector::Params p;
  p.filterByColor = true;
  p.blobColor = 0;
  p.filterByArea = true;
  p.minArea = 1000;
  p.maxArea = 60000;
  p.filterByCircularity = true;
  p.minCircularity = 0.8f;
  std::vector<cv::KeyPoint> kps;
  cv::SimpleBlobDetector::create(p)->detect(img, kps);
  std::vector<std::pair<cv::Point2d, double>> c;
  for (const auto& k : kps) c.push_back({k.pt, k.size / 2});
  return pair_from_circles(c, t);
}

Found run_ours(const mechatag::Detector& d, const cv::Mat& img, const raf::Intrinsics& k,
               std::optional<mechatag::MarkerPoseEstimate>* pose) {
  const auto r = d.detect(img, k);
  Found f;
  if (!r.found) return f;
  for (int h = 0; h < 2; ++h) {
    const auto& e = r.holes[h].ellipse;
    f.center[h] = r.holes[h].center_px;
    f.rim[h] = circle_points(e.center, e.a, e.b, e.angle_deg);
    f.circ[h] = r.holes[h].circularity;
    f.ecc[h] = r.holes[h].eccentricity;
  }
  f.ok = true;
  *pose = r.pose;
  return f;
}

void score(Stats& s, const Found& f, const sim::PlateTruth& t, bool noisy) {
  if (!noisy) ++s.images;
  if (!f.ok) return;
  double ss = 0;
  int n = 0;
  bool recognised = true;
  for (int h = 0; h < 2; ++h) {
    const double e = cv::norm(f.center[h] - t.holes[h].center_px);
    recognised = recognised && e < 2.0;
    (noisy ? s.err_noisy : s.err).push_back(e);
    ss += e * e, ++n;
    for (const auto& p : f.rim[h]) {
      const cv::Vec3d x(p.x, p.y, 1), g = t.holes[h].rim_conic * x;
      const double d = x.dot(g) / (2 * std::hypot(g[0], g[1]));
      ss += d * d, ++n;
    }
    if (!noisy) s.circ.push_back(f.circ[h]), s.ecc.push_back(f.ecc[h]);
  }
  if (!noisy) {
    s.recognised += recognised;
    s.rmse.push_back(std::sqrt(ss / n));
  }
}

std::string fmt(double v, int prec = 3) {
  if (std::isnan(v)) return "-";
  std::ostringstream o;
  o.setf(std::ios::fixed);
  o.precision(prec);
  o << v;
  return o.str();
}

std::string cpu_model() {
  std::ifstream in("/proc/cpuinfo");
  for (std::string line; std::getline(in, line);)
    if (line.rfind("model name", 0) == 0) return line.substr(line.find(':') + 2);
  return "unknown";
}

double percentile(std::vector<double> v, double q) {
  if (v.empty()) return NAN;
  std::sort(v.begin(), v.end());
  const auto i = static_cast<std::size_t>(std::ceil(q * static_cast<double>(v.size()))) - 1;
  return v[std::min(i, v.size() - 1)];
}

// The development sample (independent ray-traced plates), scored as its
// README says, clean and with its sensor noise model; HoughCircles timed on
// the same images for the speed ratio. Fills `md`; returns whether every case
// met the targets (all holes within 2 px, mean <= 0.2 px, no wrong answer).
// The realism check: per case, the rim statistics of the simulator's plates
// ([0], noiseless), of the development sample's ([1], clean) and of the
// simulator's hard plates ([2], noiseless: RenderOptions::hard).
using Realism = std::map<std::string, std::array<std::vector<mechatag::dev::RimStats>, 3>>;

// A simulator hole's truth as the development sample's.
mechatag::dev::TruthHole as_sample_truth(const sim::HoleTruth& h) {
  return mechatag::dev::TruthHole::from_rim(h.role, h.center_px, h.rim.center, h.rim.a, h.rim.b,
                                            h.rim.angle_deg);
}

// How the development block's noisy images are made (the sample's model).
struct NoiseOptions {
  double variance_scale = 1;  // the model's variance times this
  int realisations = 1;       // independent realisations added on top of one another
  int draws = 1;              // independent noisy images per clean image
};

struct DevBlock {
  std::map<std::string, std::array<mechatag::dev::CaseScore, 2>> cases;  // clean, noisy
  std::vector<double> ours_ms, hough_ms;
  // CPU time of the process per detection (every thread's): on a machine
  // shared with builds, wall time counts the waits for a core too.
  std::vector<double> ours_cpu_ms;
  std::vector<std::pair<double, double>> confidence_error;  // found replies: (confidence, max err)
  // The noisy images' replies as `raf-mechatag detect` lines, for raf-report.
  std::vector<nlohmann::json> detect_lines;
  // Per case and role: the clean image's own edge, the found replies' rim
  // points (clean, noise), each against the true rim.
  std::map<std::string, std::map<std::string, std::array<std::vector<mechatag::dev::RimOffset>, 3>>>
      offsets;
  // Per case: each hole's information limit (mean centre error px) under
  // the noise the noisy images get.
  std::map<std::string, std::vector<double>> bound_px, free_size_bound_px;
  NoiseOptions noise;  // how the noisy images were made
};

nlohmann::json detect_line(const std::string& image, const mechatag::DetectionResult& r,
                           double ms) {
  nlohmann::json holes = nlohmann::json::array();
  for (const auto& h : r.holes)
    holes.push_back({{"role", h.role},
                     {"center_px", {h.center_px.x, h.center_px.y}},
                     {"area_px", h.area_px},
                     {"circularity", h.circularity},
                     {"eccentricity", h.eccentricity}});
  nlohmann::json line = {{"image", image}, {"found", r.found}, {"elapsed_ms", ms}};
  if (r.found) line["holes"] = holes;
  if (!r.found) line["error"] = r.failure;
  return line;
}

// The MechaTag report (raf-report mechatag) of the development sample's noisy
// images, drawn from the bench's own replies: DIR/dev-detect.jsonl beside it.
bool write_dev_figures(const DevBlock& b, const mechatag::dev::DevSample& sample,
                       const std::string& dir) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  const std::string lines = dir + "/dev-detect.jsonl";
  {
    std::ofstream out(lines);
    for (const auto& l : b.detect_lines) out << l.dump() << "\n";
    if (!out) return std::cerr << "cannot write " << lines << "\n", false;
  }
  const char* env = std::getenv("RAF_REPORT");
  const std::string tool = env && *env ? env : RAF_REPORT_SOURCE;
  const std::string cmd = "'" + tool + "' mechatag --detect '" + lines + "' --truth '" +
                          (sample.dir / "truth.json").string() + "' --out '" + dir +
                          "' --title 'MechaTag on the independent development sample (with "
                          "its noise model)' 1>&2";
  if (std::system(cmd.c_str()) != 0) return std::cerr << "failed: " << cmd << "\n", false;
  std::cerr << "report: " << dir << "/index.html\n";
  return true;
}

// The process's CPU time so far (all threads), ms.
double process_cpu_ms() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return 1e3 * static_cast<double>(ts.tv_sec) + 1e-6 * static_cast<double>(ts.tv_nsec);
}

DevBlock run_dev_block(const mechatag::MechaTagConfig& config,
                       const mechatag::dev::DevSample& sample, bool verbose, Realism& realism,
                       const NoiseOptions& noise) {
  DevBlock b;
  b.noise = noise;
  // A detector per case and noise setting, as one camera per plate: the
  // loop's threshold hint is carried between a case's poses, not across cases.
  std::map<std::string, std::array<std::unique_ptr<mechatag::Detector>, 2>> detectors;
  for (std::size_t i = 0; i < sample.images.size(); ++i) {
    const auto& t = sample.images[i];
    const cv::Mat clean = cv::imread((sample.dir / t.image).string(), cv::IMREAD_GRAYSCALE);
    if (clean.empty()) {
      std::cerr << "dev sample: cannot read " << t.image << "\n";
      continue;
    }
    for (const auto& h : t.holes) {
      const auto stats = mechatag::dev::rim_stats(clean, h);
      realism[t.case_name][1].push_back(stats);
      b.offsets[t.case_name][h.role][0].push_back(mechatag::dev::image_edge_offset(clean, h));
      // The limit under the noisy images' noise: the model's variance times
      // the scale, realisations on top of one another adding theirs; the
      // limit goes as the noise's sigma.
      const double noise_sigma_scale = std::sqrt(noise.variance_scale * noise.realisations);
      if (stats.limit_px > 0) {
        b.bound_px[t.case_name].push_back(stats.limit_px * noise_sigma_scale);
        b.free_size_bound_px[t.case_name].push_back(stats.limit_free_size_px * noise_sigma_scale);
      }
    }
    // The clean image, then each noisy draw.
    for (int pass = 0; pass <= noise.draws; ++pass) {
      const int noisy = pass > 0 ? 1 : 0;
      const std::uint64_t seed = mechatag::dev::noise_draw_seed(i, pass - noisy);
      cv::Mat img =
          noisy ? mechatag::dev::add_sensor_noise(clean, seed, noise.variance_scale) : clean;
      // Each further realisation on top of the last (its own seed per image):
      // about k times the model's variance, from independent draws.
      for (int k = 1; noisy && k < noise.realisations; ++k)
        img = mechatag::dev::add_sensor_noise(img, seed + 100 * k, noise.variance_scale);
      auto& detector = detectors[t.case_name][noisy];
      if (!detector) detector = std::make_unique<mechatag::Detector>(config);
      const double cpu0 = process_cpu_ms();
      auto t0 = Clock::now();
      const auto r = detector->detect(img, sample.calibration);
      b.ours_ms.push_back(std::chrono::duration<double, std::milli>(Clock::now() - t0).count());
      b.ours_cpu_ms.push_back(process_cpu_ms() - cpu0);
      t0 = Clock::now();
      cv::Mat blurred;
      cv::GaussianBlur(img, blurred, cv::Size(5, 5), 1.2);
      std::vector<cv::Vec3f> circles;
      cv::HoughCircles(blurred, circles, cv::HOUGH_GRADIENT, 1, 60, 100, 25, 25, 110);
      b.hough_ms.push_back(std::chrono::duration<double, std::milli>(Clock::now() - t0).count());
      const auto s = mechatag::dev::score(r, t);
      b.cases[t.case_name][noisy].add(s, t.image + (noisy ? " (noise)" : ""));
      if (noisy)
        b.detect_lines.push_back(detect_line((sample.dir / t.image).string(), r, b.ours_ms.back()));
      if (r.found) b.confidence_error.push_back({r.confidence, s.max_error_px});
      if (r.found)
        for (const auto& d : r.holes)
          for (const auto& h : t.holes)
            if (h.role == d.role)
              b.offsets[t.case_name][h.role][1 + noisy].push_back(
                  mechatag::dev::rim_offset(d.rim_points, h));
      if (verbose)
        std::cerr << t.image
                  << (noisy ? (noise.draws > 1 ? " noise draw " + std::to_string(pass - 1)
                                               : std::string(" noise"))
                            : std::string(" clean"))
                  << " found=" << r.found << " rec=" << s.recognised << " wrong=" << s.wrong
                  << " err=" << s.max_error_px << " conf=" << r.confidence << " seed=" << r.seed
                  << " " << r.failure << " " << r.times.total_ms << " ms (cpu "
                  << b.ours_cpu_ms.back() << ", pre " << r.times.preprocess_ms << ", loop "
                  << r.times.loop_ms << ", rims " << r.times.subpixel_ms << ", pose "
                  << r.times.pose_ms << ")"
                  << (r.pose ? " pose rms " + fmt(r.pose->rms_px) + " px" : std::string())
                  << (s.pose_mm ? " pose off " + fmt(*s.pose_mm) + " mm (depth " +
                                      fmt(*s.pose_depth_mm) + "), " + fmt(*s.pose_deg, 2) +
                                      " deg (normal " + fmt(*s.pose_normal_deg, 2) + ")"
                                : std::string())
                  << "\n";
      if (verbose && r.found)
        for (int h = 0; h < 2; ++h) {
          const auto& d = r.holes[h];
          const auto& th = t.holes[h];
          std::cerr << "   " << d.role << " centre " << d.center_px - th.center_px << " ellipse "
                    << d.ellipse_center_px - th.ellipse_center_px << " axes " << 2 * d.ellipse.a
                    << "," << 2 * d.ellipse.b << " vs " << th.ellipse_axes_px << " rms "
                    << d.fit_rms_px << " cov " << d.coverage << " csig " << d.centre_sigma_px
                    << "\n";
        }
    }
  }
  return b;
}

// How close the noisy images' centres come to what the pictures allow: the
// Cramer-Rao floor of each hole's centre under the noise model, against the
// mean error of the found replies.
void information_limit_report(const DevBlock& b, std::ostream& md) {
  md << "\nThe information limit (Cramer-Rao) of each hole's centre with the noise model, from "
        "the clean picture's grey profile within 3 px of the true rim (the least mean error any "
        "unbiased estimator could reach, even knowing the rim's picture exactly; it leaves out "
        "the clipping at 255, which only raises it), against the found replies' mean "
        "centre error with noise. The limit is given twice: with the rim's size known, and "
        "with it unknown (fitted with the centre, as a detector must when the rim's edge "
        "lies off the true rim by an amount it cannot know); a rim strong on one side only "
        "fixes its centre and its size together there, and its faint far side must tell "
        "them apart:\n\n"
     << "| case | limit px, size known (mean / max over holes) | limit px, size unknown (mean / "
        "max) | ours clean px (mean) | ours noise px (mean) | ours noise / limit (size "
        "unknown) |\n|---|---|---|---|---|---|\n";
  auto mean_and_max = [](const std::vector<double>& v) {
    double mean = 0, most = 0;
    for (double x : v) mean += x / static_cast<double>(v.size()), most = std::max(most, x);
    return std::pair{mean, most};
  };
  for (const auto& [name, bounds] : b.bound_px) {
    const auto [known_mean, known_max] = mean_and_max(bounds);
    const auto [mean, most] = mean_and_max(b.free_size_bound_px.at(name));
    const auto it = b.cases.find(name);
    auto ours = [&](int noisy) {
      return it == b.cases.end() || it->second[noisy].errors_px.empty()
                 ? std::optional<double>()
                 : std::optional<double>(it->second[noisy].mean_error_px());
    };
    const auto clean = ours(0), noisy = ours(1);
    md << "| " << name << " | " << fmt(known_mean) << " / " << fmt(known_max) << " | " << fmt(mean)
       << " / " << fmt(most) << " | " << (clean ? fmt(*clean) : "-") << " | "
       << (noisy ? fmt(*noisy) : "-") << " | " << (noisy ? fmt(*noisy / mean, 1) : "-") << " |\n";
  }
}

// Where the rims lie against the truth, per case and hole: the picture's own
// edge and the detector's rim points. A shift that the clean image's edge
// already has is in the picture, not in the edge detector.
void rim_offset_report(const DevBlock& b, std::ostream& md) {
  md << "\nRims against the true rim (radial offsets of points round the hole, px, positive "
        "outside, fitted as mean + shift . (cos, sin) of their direction; `mean` is a size error, "
        "`shift` moves a fitted centre; means over the images, the shift's length): the clean "
        "image's own edge (steepest grey change within 2 px of the true rim on 360 rays) and the "
        "found replies' rim points.\n\n"
     << "| case | hole | image edge mean / shift | rim points clean mean / shift | rim points "
        "noise mean / shift |\n|---|---|---|---|---|\n";
  char buf[64];
  for (const auto& [name, roles] : b.offsets)
    for (const auto& [role, sets] : roles) {
      md << "| " << name << " | " << role;
      for (const auto& set : sets) {
        if (set.empty()) {
          md << " | -";
          continue;
        }
        double mean = 0, shift = 0;
        for (const auto& o : set) mean += o.mean_px, shift += cv::norm(o.shift_px);
        std::snprintf(buf, sizeof buf, " | %+.2f / %.2f", mean / set.size(), shift / set.size());
        md << buf;
      }
      md << " |\n";
    }
}

void realism_report(const Realism& realism, std::ostream& md) {
  md << "\n## Realism check: simulator plates against the development sample\n\n"
     << "Per case, mean over the holes of noiseless simulator plates (all sweep poses) and of "
        "the clean development images: the face's and the hole's inside median grey (annuli "
        "1.15-1.4 r and 0.55-0.8 r round the true rim), their contrast (face - inside) / face, "
        "the rim's gradient (median over 360 rays of the strongest |dI/dr| within 0.1 r of the "
        "rim, grey/px) and its spread round the hole (quartile range / median; the median over the "
        "holes), and the centre's information limit under the development sample's noise model "
        "(the Cramer-Rao floor of its mean error, as in the sample's table; the mean over the "
        "holes): what the picture allows, whatever detects it.\n\n"
     << "Three figures per cell: default sim / hard sim (`RenderOptions::hard`: directional "
        "room light shadowed by the rim, PMMA face saturated by the ring light, optical blur "
        "before clipping) / development sample.\n\n"
     << "| case | face | inside | contrast | rim gradient | gradient spread | information limit "
        "px |\n|---|---|---|---|---|---|---|\n";
  for (const auto& [name, both] : realism) {
    std::array<mechatag::dev::RimStats, 3> m{};
    for (int k = 0; k < 3; ++k) {
      for (const auto& s : both[k]) {
        m[k].face += s.face, m[k].inside += s.inside, m[k].contrast += s.contrast;
        m[k].gradient += s.gradient, m[k].gradient_spread += s.gradient_spread;
        m[k].limit_px += s.limit_px;
      }
      const double n = std::max<std::size_t>(1, both[k].size());
      m[k].face /= n, m[k].inside /= n, m[k].contrast /= n, m[k].gradient /= n;
      m[k].limit_px /= n;
      // The spread is a ratio to the median gradient, ~0 round a hole whose
      // face and inside both clip: its median over the holes.
      std::vector<double> spreads;
      for (const auto& s : both[k]) spreads.push_back(s.gradient_spread);
      m[k].gradient_spread = median(spreads);
    }
    auto cell = [&](double mechatag::dev::RimStats::*f, int prec) {
      return fmt(m[0].*f, prec) + " / " + fmt(m[2].*f, prec) + " / " + fmt(m[1].*f, prec);
    };
    md << "| " << name << " | " << cell(&mechatag::dev::RimStats::face, 0) << " | "
       << cell(&mechatag::dev::RimStats::inside, 0) << " | "
       << cell(&mechatag::dev::RimStats::contrast, 2) << " | "
       << cell(&mechatag::dev::RimStats::gradient, 1) << " | "
       << cell(&mechatag::dev::RimStats::gradient_spread, 2) << " | "
       << cell(&mechatag::dev::RimStats::limit_px, 3) << " |\n";
  }
}

// Fills `md`; false when any reply was a wrong answer.
bool dev_report(const DevBlock& b, const mechatag::dev::DevSample& sample, std::ostream& md) {
  md << "\n## Ray-traced plates (`" << sample.name() << "`)\n\n"
     << "Images: " << sample.images.size() << " in `" << sample.name() << "` ("
     << (sample.title.empty() ? "" : "\"" + sample.title + "\", ") << sample.layout()
     << ", with the folder's calibration, `camera.yaml`), each clean and with the development "
        "sample's noise model (Gaussian, variance 0.5 I + 3 grey levels^2, seeded per image"
     << (b.noise.variance_scale != 1
             ? "; here " + std::to_string(b.noise.variance_scale) + " times that variance"
             : std::string())
     << (b.noise.realisations > 1
             ? "; " + std::to_string(b.noise.realisations) + " realisations added on top of another"
             : std::string())
     << (b.noise.draws > 1 ? "; " + std::to_string(b.noise.draws) +
                                 " independent noisy images of each, scored together (the "
                                 "noise columns are over all of them)"
                           : std::string())
     << "). "
        "Scored as that sample's README says: a hole is "
        "recognised when reported with its role within 2 px of the truth; a found reply with a "
        "hole further off is a wrong answer. The pose error is the found pose's origin "
        "against the true one and the angle of the rotation between them and of the two plate "
        "normals, with the calibration "
        "handed over (slightly off the true camera, as a real one is).\n\n"
     << "| case | RR % clean | RR % noise | wrong clean / noise | centre err px clean (mean / "
        "max) | centre err px noise (mean / max) | pose err, noise (mean): origin mm / rotation "
        "deg / "
        "normal deg "
        "|\n|---|---|---|---|---|---|---|\n";
  bool ok = true;
  for (const auto& [name, cs] : b.cases) {
    md << "| " << name << " | " << fmt(100 * cs[0].rr(), 1) << " | " << fmt(100 * cs[1].rr(), 1)
       << " | " << cs[0].wrong << " / " << cs[1].wrong << " | " << fmt(cs[0].mean_error_px())
       << " / " << fmt(cs[0].max_error_px()) << " | " << fmt(cs[1].mean_error_px()) << " / "
       << fmt(cs[1].max_error_px()) << " | " << fmt(cs[1].mean_pose_mm()) << " / "
       << fmt(cs[1].mean_pose_deg(), 2) << " / " << fmt(cs[1].mean_pose_normal_deg(), 2) << " |\n";
    // The exit status: no wrong answer (the targets are in the table).
    ok = ok && cs[1].wrong == 0 && cs[0].wrong == 0;
  }
  const double med = median(b.ours_ms), p99 = percentile(b.ours_ms, 0.99);
  const double hough = median(b.hough_ms);
  md << "\nTime per 1920x1200 image on the sample (same run; one detector per case and noise "
        "setting, as one camera per plate, so the loop's threshold hint only helps from a case's "
        "second pose on): median "
     << fmt(med, 2) << " ms, p99 " << fmt(p99, 2) << " ms; HoughCircles median " << fmt(hough, 2)
     << " ms: ours is " << fmt(hough / med, 1)
     << "x faster. CPU time per image (the process's, "
        "every thread; what a core of its own would take): median "
     << fmt(median(b.ours_cpu_ms), 2) << " ms, p99 " << fmt(percentile(b.ours_cpu_ms, 0.99), 2)
     << " ms.\n";
  // Confidence against error: the found replies binned by confidence.
  md << "\nConfidence against error (found replies, clean and noise):\n\n"
     << "| confidence | replies | max centre err px | wrong |\n|---|---|---|---|\n";
  const double edges[] = {0, 0.25, 0.5, 0.75, 0.9, 1.0001};
  for (int i = 0; i + 1 < 6; ++i) {
    int n = 0, wrong = 0;
    double worst = 0;
    for (const auto& [c, e] : b.confidence_error)
      if (c >= edges[i] && c < edges[i + 1]) {
        ++n;
        worst = std::max(worst, e);
        wrong += e > mechatag::dev::kRecognisedPx;
      }
    md << "| " << fmt(edges[i], 2) << "-" << fmt(std::min(1.0, edges[i + 1]), 2) << " | " << n
       << " | " << (n ? fmt(worst) : "-") << " | " << wrong << " |\n";
  }
  information_limit_report(b, md);
  rim_offset_report(b, md);
  std::vector<std::string> failures;
  for (const auto& [name, cs] : b.cases)
    for (const auto& c : cs) failures.insert(failures.end(), c.failures.begin(), c.failures.end());
  if (!failures.empty()) {
    md << "\nNot found or wrong:\n\n";
    for (const auto& f : failures) md << "- " << f << "\n";
  }
  return ok;
}

// The simulator's hard plates (RenderOptions::hard) with the development
// sample's noise model (variance 0.5 I + 3): recognition, wrong answers and
// centre error as the sample is scored.
struct HardStats {
  int images = 0, holes = 0, recognised = 0, wrong = 0;
  std::vector<double> err;
};

void run_hard_plate(const mechatag::Detector& detector, const sim::PlateGeometry& geometry,
                    const sim::PlateCase& c, const sim::PlateCamera& camera,
                    const sim::SweepPoint& p, const raf::Intrinsics& k, std::uint64_t seed,
                    HardStats& st, Realism& realism) {
  sim::RenderOptions o{4, 0, 0, seed};
  o.hard = true;
  const auto clean = sim::render_plate(geometry, c, camera, p.pose, o);
  for (const auto& h : clean.truth.holes)
    realism[c.name()][2].push_back(mechatag::dev::rim_stats(clean.image, as_sample_truth(h)));
  o.read_noise = std::sqrt(3.0);
  o.shot_noise = 0.5;
  const auto img = sim::render_plate(geometry, c, camera, p.pose, o);
  const auto r = detector.detect(img.image, k);
  ++st.images;
  st.holes += 2;
  if (!r.found) return;
  bool wrong = false;
  for (int h = 0; h < 2; ++h) {
    const double e = cv::norm(r.holes[h].center_px - img.truth.holes[h].center_px);
    if (r.holes[h].role != img.truth.holes[h].role || e > mechatag::dev::kRecognisedPx) {
      wrong = true;
      continue;
    }
    ++st.recognised;
    st.err.push_back(e);
  }
  st.wrong += wrong;
}

// Fills `md`; false when any hard plate was answered wrongly.
bool hard_report(const std::map<std::string, HardStats>& hard, std::ostream& md) {
  md << "\n## Hard simulator plates (the effects the development sample shows)\n\n"
     << "The same poses rendered with `RenderOptions::hard` and the development sample's noise "
        "model (variance 0.5 I + 3 grey levels^2), scored as the sample is.\n\n"
     << "| case | images | RR % | wrong | centre err px (mean / max) |\n|---|---|---|---|---|\n";
  bool ok = true;
  for (const auto& [name, st] : hard) {
    const double worst = st.err.empty() ? NAN : *std::max_element(st.err.begin(), st.err.end());
    md << "| " << name << " | " << st.images << " | "
       << fmt(100.0 * st.recognised / std::max(1, st.holes), 1) << " | " << st.wrong << " | "
       << fmt(mean(st.err)) << " / " << fmt(worst) << " |\n";
    ok = ok && st.wrong == 0;
  }
  return ok;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app("bench_mechatag: the paper's Table 3 on simulator plates, ours vs OpenCV");
  bool quick = false;
  std::string report, config_file = std::string(RAF_SOURCE_DIR) + "/config/mechatag.json";
  app.add_flag("--quick", quick, "A few poses per case (for the test suite)");
  app.add_option("--report", report, "Write the Markdown report here");
  app.add_option("--mechatag-config", config_file, "config/mechatag.json")->capture_default_str();
  std::string dev_dir = mechatag::dev::default_dir().string();
  bool dev_only = false, verbose = false;
  app.add_option("--dev", dev_dir, "The development sample's folder (\"\": skip it)")
      ->capture_default_str();
  app.add_flag("--dev-only", dev_only, "Only the development sample");
  app.add_flag("--verbose", verbose, "One line per development image on stderr");
  NoiseOptions noise;
  app.add_option("--noise-variance-scale", noise.variance_scale,
                 "The development sample's noise model with its variance times this (2: a camera "
                 "twice as noisy; the same draws, each sqrt(2) times as large)")
      ->check(CLI::Range(0.0, 100.0))
      ->capture_default_str();
  app.add_option("--noise-realisations", noise.realisations,
                 "Independent realisations of the noise model added on top of one another (2: "
                 "about twice its variance, from other draws; seeds noise_seed(i) + 100 k)")
      ->check(CLI::Range(1, 10))
      ->capture_default_str();
  app.add_option("--noise-draws", noise.draws,
                 "Independent noisy images of each development image, scored together (10: the "
                 "noise columns are an expectation over draws, not one draw's luck; draw d is "
                 "seeded noise_seed(i) + " +
                     std::to_string(mechatag::dev::kDrawSeedStride) +
                     " d, so draw 0 is the default's image)")
      ->check(CLI::Range(1, 100))
      ->capture_default_str();
  std::string figures;
  app.add_option("--figures", figures,
                 "Write the development sample's MechaTag report (HTML, figures) in this folder");
  CLI11_PARSE(app, argc, argv);
  auto doc = load_json_file(config_file);
  if (!doc) return std::cerr << doc.error().message << "\n", 2;
  const auto config = mechatag::parse_mechatag_config(*doc, config_file);
  if (!config) return std::cerr << config.error().message << "\n", 2;
  const mechatag::Detector detector(*config);
  const auto geometry = *sim::PlateGeometry::from_config(*doc);
  const auto camera = sim::PlateCamera::from_config(*doc);
  const raf::Intrinsics k = raf::intrinsics_from(camera.K());
  std::optional<mechatag::dev::DevSample> sample;
  if (!dev_dir.empty()) {
    auto loaded = mechatag::dev::load(dev_dir);
    if (!loaded) return std::cerr << loaded.error().message << "\n", 2;
    sample = *loaded;
  }
  if (dev_only) {
    if (!sample) return std::cerr << "--dev-only needs --dev\n", 2;
    Realism realism;
    const auto block = run_dev_block(*config, *sample, verbose, realism, noise);
    std::ostringstream md;
    const bool ok = dev_report(block, *sample, md);
    const bool drawn = figures.empty() || write_dev_figures(block, *sample, figures);
    std::cout << md.str();
    if (!report.empty()) std::ofstream(report) << md.str();
    return ok && drawn ? 0 : 1;
  }
  auto sweep = sim::paper_sweep(config->camera.working_distance_mm);
  if (quick) {
    std::vector<sim::SweepPoint> few;
    for (const auto& p : sweep)
      if ((p.sweep == "distance" && (p.value == 100 || p.value == 150)) ||
          (p.sweep == "x" && p.value == 10) || (p.sweep == "z" && p.value == -15))
        few.push_back(p);
    sweep = few;
  }
  std::vector<std::string> names;
  std::map<std::string, std::array<Stats, 3>> stats;  // ours, hough, blob
  Realism realism;
  std::map<std::string, HardStats> hard;
  std::vector<double> ours_ms, hough_ms;
  std::uint64_t seed = 1;
  for (const auto& c : sim::PlateCase::all()) {
    names.push_back(c.name());
    auto& st = stats[c.name()];
    for (const auto& p : sweep) {
      for (bool noisy : {false, true}) {
        const sim::RenderOptions o{quick ? 4 : 8, noisy ? 1.5 : 0.0, noisy ? 0.02 : 0.0, seed++};
        const auto img = sim::render_plate(geometry, c, camera, p.pose, o);
        if (!noisy)
          for (const auto& h : img.truth.holes)
            realism[c.name()][0].push_back(mechatag::dev::rim_stats(img.image, as_sample_truth(h)));
        if (noisy)
          run_hard_plate(detector, geometry, c, camera, p, k, seed++, hard[c.name()], realism);
        std::optional<mechatag::MarkerPoseEstimate> pose;
        auto t0 = Clock::now();
        const Found ours = run_ours(detector, img.image, k, &pose);
        const double ms_ours = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
        t0 = Clock::now();
        const Found hough = run_hough(img.image, img.truth);
        const double ms_hough =
            std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
        const Found blob = run_blob(img.image, img.truth);
        score(st[0], ours, img.truth, noisy);
        score(st[1], hough, img.truth, noisy);
        score(st[2], blob, img.truth, noisy);
        ours_ms.push_back(ms_ours);
        hough_ms.push_back(ms_hough);
        if (!noisy && pose && (p.sweep != "distance" || p.value == 100)) {
          st[0].pose_t.push_back(cv::norm(pose->tvec_mm - p.pose.t_mm));
          cv::Vec3d r;
          cv::Rodrigues(pose->R().t() * p.pose.R, r);
          st[0].pose_r.push_back(cv::norm(r) * 180 / CV_PI);
        }
      }
    }
    std::cerr << c.name() << " done\n";
  }
  std::ostringstream md;
  std::time_t now = std::time(nullptr);
  char date[64];
  std::strftime(date, sizeof date, "%Y-%m-%d %H:%M UTC", std::gmtime(&now));
  md << "# MechaTag benchmark (simulator plates)\n\n"
     << "Command: `bench_mechatag" << (quick ? " --quick" : "")
     << (report.empty() ? "" : " --report " + report)
     << "`  \nMachine: " << std::thread::hardware_concurrency() << " cores (nproc), " << cpu_model()
     << "  \nDate: " << date << "  \nImages: " << sweep.size()
     << " poses per case (the paper's sweeps), 1920x1200, f = 2048 px, each noiseless and with "
        "noise "
        "(read 1.5 + shot 0.02 grey levels^2 per level).\n\n"
     << "Recognised: both holes found, identified (small/large) and within 2 px of the truth. "
        "Centre error: against the image of each circle's centre (not the ellipse centre). RMSE: "
        "over both centres and 64 points of each detected rim against the true rim ellipse (the "
        "paper's features: contours and centres), px.\n\n"
     << "| case | method | RR % | centre err px (noiseless) | centre err px (noise) | RMSE px | "
        "f_circ | e | pose mm / deg (150 mm) |\n"
     << "|---|---|---|---|---|---|---|---|---|\n";
  const char* method[] = {"ours", "HoughCircles", "SimpleBlobDetector"};
  for (const auto& n : names)
    for (int m = 0; m < 3; ++m) {
      const Stats& s = stats[n][m];
      md << "| " << n << " | " << method[m] << " | "
         << fmt(100.0 * s.recognised / std::max(1, s.images), 1) << " | " << fmt(mean(s.err))
         << " | " << fmt(mean(s.err_noisy)) << " | " << fmt(mean(s.rmse)) << " | "
         << fmt(mean(s.circ)) << " | " << fmt(mean(s.ecc)) << " | "
         << (m == 0 ? fmt(mean(s.pose_t)) + " / " + fmt(mean(s.pose_r), 2) : "-") << " |\n";
    }
  const double ours_med = median(ours_ms), hough_med = median(hough_ms);
  md << "\nTime per 1920x1200 image (median over all images, same run): ours " << fmt(ours_med, 2)
     << " ms, HoughCircles " << fmt(hough_med, 2) << " ms: ours is " << fmt(hough_med / ours_med, 1)
     << "x faster.\n";
  const bool hard_ok = hard_report(hard, md);
  bool dev_ok = true;
  if (sample) {
    const auto block = run_dev_block(*config, *sample, verbose, realism, noise);
    dev_ok = dev_report(block, *sample, md);
    if (!figures.empty()) dev_ok = write_dev_figures(block, *sample, figures) && dev_ok;
    realism_report(realism, md);
  }
  std::cout << md.str();
  if (!report.empty()) std::ofstream(report) << md.str();
  if (!dev_ok || !hard_ok) return 1;
  // Exit status for the --quick test: every case recognised in every image.
  for (const auto& n : names)
    if (stats[n][0].recognised < stats[n][0].images) return 1;
  return hough_med / ours_med >= 1.0 ? 0 : 1;
}
