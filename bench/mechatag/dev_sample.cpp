#include "dev_sample.hpp"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <map>
#include <opencv2/calib3d.hpp>
#include <opencv2/core/persistence.hpp>
#include <opencv2/imgproc.hpp>

#include "raf/json_file.hpp"

namespace raf::mechatag::dev {

std::filesystem::path default_dir() {
  if (const char* env = std::getenv("RAF_MECHATAG_DEV"); env && *env) return env;
  const auto shared =
      std::filesystem::path(RAF_SOURCE_DIR) / ".." / "shared" / "data" / "mechatag-dev";
  if (std::filesystem::exists(shared / "truth.json")) return shared;
  // A checkout without ../shared beside it uses the copy committed with the tests.
  return std::filesystem::path(RAF_SOURCE_DIR) / "tests" / "mechatag" / "data" / "mechatag-dev";
}

namespace {

Result<Intrinsics> load_calibration(const std::filesystem::path& file) {
  try {
    cv::FileStorage fs(file.string(), cv::FileStorage::READ);
    if (!fs.isOpened()) return make_error(file.string() + ": cannot open");
    cv::Mat K, d;
    fs["camera_matrix"] >> K;
    fs["distortion_coefficients"] >> d;
    if (K.rows != 3 || K.cols != 3) return make_error(file.string() + ": no camera_matrix");
    return intrinsics_from(K, d, {});
  } catch (const cv::Exception& e) {
    return make_error(file.string() + ": " + e.what());
  }
}

// The first non-empty line of a folder's README.md, its Markdown "#" marks
// stripped; "" when there is none.
std::string readme_title(const std::filesystem::path& readme) {
  std::ifstream in(readme);
  std::string line;
  while (std::getline(in, line)) {
    const auto first = line.find_first_not_of("# \t");
    if (first == std::string::npos) continue;
    const auto last = line.find_last_not_of(" \t\r");
    return line.substr(first, last - first + 1);
  }
  return "";
}

}  // namespace

Result<DevSample> load(const std::filesystem::path& dir) {
  DevSample s;
  s.dir = dir;
  auto k = load_calibration(dir / "camera.yaml");
  if (!k) return k.error();
  s.calibration = *k;
  auto doc = load_json_file(dir / "truth.json");
  if (!doc) return doc.error();
  try {
    for (const auto& im : doc->at("images")) {
      TruthImage t;
      t.image = im.at("image").get<std::string>();
      t.case_name = im.at("case").get<std::string>();
      t.sweep = im.value("sweep", "");
      t.distance_mm = im.value("distance_mm", 0.0);
      t.axis = im.value("axis", "");
      t.angle_deg = im.value("angle_deg", 0.0);
      if (im.contains("rvec") && im.contains("tvec_mm")) {
        const auto &r = im.at("rvec"), &tv = im.at("tvec_mm");
        t.rvec = cv::Vec3d(r.at(0), r.at(1), r.at(2));
        t.tvec_mm = cv::Vec3d(tv.at(0), tv.at(1), tv.at(2));
      }
      for (const auto& h : im.at("holes")) {
        const auto& c = h.at("center_px");
        const auto& ec = h.at("ellipse_center_px");
        const auto& ea = h.at("ellipse_axes_px");
        t.holes.push_back({h.at("role").get<std::string>(),
                           {c.at(0), c.at(1)},
                           {ec.at(0), ec.at(1)},
                           {ea.at(0), ea.at(1)},
                           h.value("ellipse_angle_deg", 0.0)});
      }
      s.images.push_back(std::move(t));
    }
  } catch (const Json::exception& e) {
    return make_error((dir / "truth.json").string() + ": " + e.what());
  }
  if (s.images.empty()) return make_error((dir / "truth.json").string() + ": no images");
  s.title = readme_title(dir / "README.md");
  return s;
}

std::string DevSample::name() const {
  return (dir.has_filename() ? dir : dir.parent_path()).filename().string();
}

std::string DevSample::layout() const {
  std::map<std::string, int> per_case;
  for (const auto& im : images) ++per_case[im.case_name];
  int least = static_cast<int>(images.size()), most = 0;
  for (const auto& [name, n] : per_case) least = std::min(least, n), most = std::max(most, n);
  const std::string cases =
      std::to_string(per_case.size()) + (per_case.size() == 1 ? " case" : " cases");
  if (least == most) return cases + " x " + std::to_string(most) + (most == 1 ? " pose" : " poses");
  return cases + ", " + std::to_string(least) + " to " + std::to_string(most) + " images each";
}

cv::Mat add_sensor_noise(const cv::Mat& clean, std::uint64_t seed, double variance_scale) {
  CV_Assert(clean.type() == CV_8UC1);
  cv::RNG rng(seed);
  cv::Mat out(clean.size(), CV_8UC1);
  for (int y = 0; y < clean.rows; ++y) {
    const auto* in = clean.ptr<std::uint8_t>(y);
    auto* o = out.ptr<std::uint8_t>(y);
    for (int x = 0; x < clean.cols; ++x) {
      const double v =
          in[x] + rng.gaussian(std::sqrt(sensor_noise_variance(in[x], variance_scale)));
      o[x] = static_cast<std::uint8_t>(std::clamp(std::lround(v), 0L, 255L));
    }
  }
  return out;
}

double sensor_noise_variance(double grey, double variance_scale) {
  return variance_scale * (0.5 * grey + 3.0);
}

std::uint64_t noise_seed(std::size_t image_index) {
  return 0x6d65636861ULL + image_index;
}

std::uint64_t noise_draw_seed(std::size_t image_index, int draw) {
  return noise_seed(image_index) + kDrawSeedStride * static_cast<std::uint64_t>(std::max(0, draw));
}

namespace {

// The sample's plate frame has +z out of the top face and +y up; the
// detector's marker frame (pose.hpp) has +z into the part, so +y down. Both
// share the origin and +x: ours = diag(1, -1, -1) theirs.
void score_pose(ImageScore& s, const MarkerPoseEstimate& found, const TruthImage& truth) {
  if (!truth.rvec || !truth.tvec_mm) return;
  cv::Matx33d theirs;
  cv::Rodrigues(*truth.rvec, theirs);
  const cv::Matx33d true_R = theirs * cv::Matx33d(1, 0, 0, 0, -1, 0, 0, 0, -1);
  cv::Vec3d off;
  cv::Rodrigues(found.R().t() * true_R, off);
  s.pose_deg = cv::norm(off) * 180 / CV_PI;
  const cv::Vec3d true_normal(true_R(0, 2), true_R(1, 2), true_R(2, 2));
  s.pose_normal_deg =
      std::acos(std::clamp(found.normal().dot(true_normal), -1.0, 1.0)) * 180 / CV_PI;
  const cv::Vec3d d = found.tvec_mm - *truth.tvec_mm;
  s.pose_mm = cv::norm(d);
  s.pose_depth_mm = d.dot(cv::normalize(*truth.tvec_mm));
}

}  // namespace

ImageScore score(const DetectionResult& r, const TruthImage& truth) {
  ImageScore s;
  s.found = r.found;
  s.holes = static_cast<int>(truth.holes.size());
  s.confidence = r.confidence;
  s.ms = r.times.total_ms;
  s.failure = r.failure;
  if (!r.found) return s;
  if (r.pose) score_pose(s, *r.pose, truth);
  for (const auto& t : truth.holes) {
    const auto it = std::find_if(r.holes.begin(), r.holes.end(),
                                 [&](const HoleDetection& h) { return h.role == t.role; });
    if (it == r.holes.end()) {
      s.wrong = true;
      continue;
    }
    const double e = cv::norm(it->center_px - t.center_px);
    s.max_error_px = std::max(s.max_error_px, e);
    if (e <= kRecognisedPx) {
      ++s.recognised;
      s.errors_px.push_back(e);
    } else {
      s.wrong = true;
    }
  }
  return s;
}

void CaseScore::add(const ImageScore& s, const std::string& image) {
  ++images;
  found += s.found;
  wrong += s.wrong;
  holes += s.holes;
  recognised += s.recognised;
  errors_px.insert(errors_px.end(), s.errors_px.begin(), s.errors_px.end());
  ms.push_back(s.ms);
  if (s.pose_mm) {
    pose_mm.push_back(*s.pose_mm);
    pose_deg.push_back(*s.pose_deg);
    pose_normal_deg.push_back(*s.pose_normal_deg);
  }
  if (!s.found) failures.push_back(image + ": " + s.failure);
  if (s.wrong)
    failures.push_back(image + ": wrong answer, " + std::to_string(s.max_error_px) + " px off");
}

namespace {
double mean_of(const std::vector<double>& v) {
  if (v.empty()) return NAN;
  double sum = 0;
  for (double x : v) sum += x;
  return sum / static_cast<double>(v.size());
}
}  // namespace

double CaseScore::mean_error_px() const {
  return mean_of(errors_px);
}

double CaseScore::mean_pose_mm() const {
  return mean_of(pose_mm);
}
double CaseScore::mean_pose_deg() const {
  return mean_of(pose_deg);
}
double CaseScore::mean_pose_normal_deg() const {
  return mean_of(pose_normal_deg);
}

double CaseScore::max_error_px() const {
  return errors_px.empty() ? NAN : *std::max_element(errors_px.begin(), errors_px.end());
}

namespace {

double quantile(std::vector<double> v, double q) {
  if (v.empty()) return NAN;
  const auto k = static_cast<std::size_t>(q * static_cast<double>(v.size() - 1));
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k), v.end());
  return v[k];
}

double bilinear(const cv::Mat& g, double x, double y) {
  const int x0 = static_cast<int>(std::floor(x)), y0 = static_cast<int>(std::floor(y));
  if (x0 < 0 || y0 < 0 || x0 + 1 >= g.cols || y0 + 1 >= g.rows) return NAN;
  const double fx = x - x0, fy = y - y0;
  auto at = [&](int yy, int xx) { return static_cast<double>(g.at<std::uint8_t>(yy, xx)); };
  return (1 - fy) * ((1 - fx) * at(y0, x0) + fx * at(y0, x0 + 1)) +
         fy * ((1 - fx) * at(y0 + 1, x0) + fx * at(y0 + 1, x0 + 1));
}

}  // namespace

RimStats rim_stats(const cv::Mat& gray, cv::Point2d c, double r) {
  std::vector<double> face, inside, grad;
  const int rays = 360;
  for (int i = 0; i < rays; ++i) {
    const double t = 2 * CV_PI * i / rays, cx = std::cos(t), sy = std::sin(t);
    for (double f = 0.55; f <= 0.8; f += 0.05)
      inside.push_back(bilinear(gray, c.x + f * r * cx, c.y + f * r * sy));
    for (double f = 1.15; f <= 1.4; f += 0.05)
      face.push_back(bilinear(gray, c.x + f * r * cx, c.y + f * r * sy));
    double best = 0;
    for (double s = 0.9 * r; s <= 1.1 * r; s += 0.5) {
      const double a = bilinear(gray, c.x + (s - 0.5) * cx, c.y + (s - 0.5) * sy);
      const double b = bilinear(gray, c.x + (s + 0.5) * cx, c.y + (s + 0.5) * sy);
      if (!std::isnan(a) && !std::isnan(b)) best = std::max(best, std::abs(b - a));
    }
    grad.push_back(best);
  }
  auto finite = [](std::vector<double> v) {
    v.erase(std::remove_if(v.begin(), v.end(), [](double x) { return std::isnan(x); }), v.end());
    return v;
  };
  RimStats st;
  st.face = quantile(finite(face), 0.5);
  st.inside = quantile(finite(inside), 0.5);
  st.contrast = (st.face - st.inside) / std::max(st.face, 1.0);
  st.gradient = quantile(grad, 0.5);
  st.gradient_spread = (quantile(grad, 0.75) - quantile(grad, 0.25)) / std::max(st.gradient, 1e-9);
  return st;
}

namespace {

// The true rim ellipse's radius in direction t (image angle) from its centre.
double truth_radius(const TruthHole& truth, double t) {
  const double phi = t - truth.ellipse_angle_deg * CV_PI / 180;
  const double c = std::cos(phi) / (truth.ellipse_axes_px.x / 2);
  const double s = std::sin(phi) / (truth.ellipse_axes_px.y / 2);
  return 1 / std::sqrt(c * c + s * s);
}

// Offsets o_i in directions t_i fitted as m + sx cos t + sy sin t.
RimOffset fit_offsets(const std::vector<double>& t, const std::vector<double>& o) {
  RimOffset out;
  out.points = static_cast<int>(o.size());
  if (o.size() < 3) return out;
  cv::Matx33d a = cv::Matx33d::zeros();
  cv::Vec3d b(0, 0, 0);
  for (std::size_t i = 0; i < o.size(); ++i) {
    const cv::Vec3d row(1, std::cos(t[i]), std::sin(t[i]));
    a += row * row.t();
    b += o[i] * row;
  }
  cv::Vec3d x;
  if (!cv::solve(a, b, x, cv::DECOMP_SVD)) return out;
  out.mean_px = x[0];
  out.shift_px = {x[1], x[2]};
  return out;
}

}  // namespace

RimOffset rim_offset(const std::vector<cv::Point2d>& rim, const TruthHole& truth) {
  std::vector<double> t, o;
  for (const auto& p : rim) {
    const cv::Point2d v = p - truth.ellipse_center_px;
    t.push_back(std::atan2(v.y, v.x));
    o.push_back(cv::norm(v) - truth_radius(truth, t.back()));
  }
  return fit_offsets(t, o);
}

RimOffset image_edge_offset(const cv::Mat& gray, const TruthHole& truth) {
  const cv::Point2d c = truth.ellipse_center_px;
  auto at = [&](double t, double r) {
    return bilinear(gray, c.x + r * std::cos(t), c.y + r * std::sin(t));
  };
  // The face's polarity: brighter or darker than the inside, over the hole.
  double face = 0, inside = 0;
  for (int i = 0; i < 360; ++i) {
    const double t = 2 * CV_PI * i / 360, r = truth_radius(truth, t);
    const double f = at(t, r + 4), n = at(t, r - 4);
    if (!std::isnan(f) && !std::isnan(n)) face += f, inside += n;
  }
  const double sign = face >= inside ? 1.0 : -1.0;
  std::vector<double> ts, os;
  for (int i = 0; i < 360; ++i) {
    const double t = 2 * CV_PI * i / 360, r = truth_radius(truth, t);
    double best = 0, where = 0;
    for (double d = -2; d <= 2 + 1e-9; d += 0.05) {
      const double step = sign * (at(t, r + d + 0.5) - at(t, r + d - 0.5));
      if (step > best) best = step, where = d;
    }
    if (best > 0) ts.push_back(t), os.push_back(where);
  }
  return fit_offsets(ts, os);
}

CentreBound centre_information_bound(const cv::Mat& clean, const TruthHole& truth,
                                     double variance_scale) {
  constexpr double kBand = 3, kStep = 0.25, kAlongSigma = 3;  // px; rays are 1 px of arc apart
  const cv::Point2d c = truth.ellipse_center_px;
  const double major = std::max(truth.ellipse_axes_px.x, truth.ellipse_axes_px.y) / 2;
  const int rays = std::max(64, static_cast<int>(2 * CV_PI * major));
  const int samples = static_cast<int>(2 * kBand / kStep) + 1;
  cv::Mat polar(rays, samples, CV_64F);
  std::vector<double> t(rays), rho(rays);
  for (int i = 0; i < rays; ++i) {
    t[i] = 2 * CV_PI * i / rays, rho[i] = truth_radius(truth, t[i]);
    for (int j = 0; j < samples; ++j) {
      const double r = rho[i] - kBand + j * kStep;
      const double grey = bilinear(clean, c.x + r * std::cos(t[i]), c.y + r * std::sin(t[i]));
      if (std::isnan(grey)) return {};  // the band leaves the image
      polar.at<double>(i, j) = grey;
    }
  }
  // Along the rim only (the rays wrap round): the grain between rays is not the rim.
  const int pad = static_cast<int>(3 * kAlongSigma) + 1;
  cv::Mat padded;
  cv::copyMakeBorder(polar, padded, pad, pad, 0, 0, cv::BORDER_WRAP);
  cv::GaussianBlur(padded, padded, cv::Size(1, 2 * pad + 1), 0, kAlongSigma);
  polar = padded.rowRange(pad, pad + rays);
  // The picture moved (x, y) and scaled about its centre (the rim's size,
  // each sample's radial move rho times the scale's change).
  cv::Matx33d info = cv::Matx33d::zeros();
  for (int i = 0; i < rays; ++i) {
    const double area = 2 * CV_PI * rho[i] / rays * kStep;  // of one sample
    const cv::Vec3d u(std::cos(t[i]), std::sin(t[i]), rho[i]);
    for (int j = 1; j + 1 < samples; ++j) {
      const double level = polar.at<double>(i, j);
      const double d = (polar.at<double>(i, j + 1) - polar.at<double>(i, j - 1)) / (2 * kStep);
      info += (d * d / sensor_noise_variance(level, variance_scale) * area) * (u * u.t());
    }
  }
  const cv::Matx22d known_size(info(0, 0), info(0, 1), info(1, 0), info(1, 1));
  if (cv::determinant(known_size) <= 0 || cv::determinant(info) <= 0) return {};
  const cv::Matx22d cov = known_size.inv();
  const cv::Matx33d cov_free = info.inv();
  CentreBound b;
  b.sigma_x_px = std::sqrt(cov(0, 0)), b.sigma_y_px = std::sqrt(cov(1, 1));
  b.mean_error_px = std::sqrt(CV_PI / 2) * std::sqrt((cov(0, 0) + cov(1, 1)) / 2);
  b.free_size_mean_error_px =
      std::sqrt(CV_PI / 2) * std::sqrt((cov_free(0, 0) + cov_free(1, 1)) / 2);
  return b;
}

RimStats rim_stats(const cv::Mat& clean, const TruthHole& truth) {
  RimStats st = rim_stats(clean, truth.ellipse_center_px,
                          (truth.ellipse_axes_px.x + truth.ellipse_axes_px.y) / 4);
  const CentreBound b = centre_information_bound(clean, truth);
  st.limit_px = b.mean_error_px;
  st.limit_free_size_px = b.free_size_mean_error_px;
  return st;
}

}  // namespace raf::mechatag::dev
