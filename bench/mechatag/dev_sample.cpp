#include "dev_sample.hpp"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <opencv2/core/persistence.hpp>

#include "raf/json_file.hpp"

namespace raf::mechatag::dev {

std::filesystem::path default_dir() {
  if (const char* env = std::getenv("RAF_MECHATAG_DEV"); env && *env) return env;
  return std::filesystem::path(RAF_SOURCE_DIR) / ".." / "shared" / "data" / "mechatag-dev";
}

namespace {

Result<CameraIntrinsics> load_calibration(const std::filesystem::path& file) {
  try {
    cv::FileStorage fs(file.string(), cv::FileStorage::READ);
    if (!fs.isOpened()) return make_error(file.string() + ": cannot open");
    cv::Mat K, d;
    fs["camera_matrix"] >> K;
    fs["distortion_coefficients"] >> d;
    if (K.rows != 3 || K.cols != 3) return make_error(file.string() + ": no camera_matrix");
    CameraIntrinsics k;
    K.convertTo(K, CV_64F);
    k.K = cv::Matx33d(K);
    d.convertTo(d, CV_64F);
    k.dist.assign(d.begin<double>(), d.end<double>());
    return k;
  } catch (const cv::Exception& e) {
    return make_error(file.string() + ": " + e.what());
  }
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
      for (const auto& h : im.at("holes")) {
        const auto& c = h.at("center_px");
        const auto& ec = h.at("ellipse_center_px");
        const auto& ea = h.at("ellipse_axes_px");
        t.holes.push_back({h.at("role").get<std::string>(),
                           {c.at(0), c.at(1)},
                           {ec.at(0), ec.at(1)},
                           {ea.at(0), ea.at(1)}});
      }
      s.images.push_back(std::move(t));
    }
  } catch (const Json::exception& e) {
    return make_error((dir / "truth.json").string() + ": " + e.what());
  }
  if (s.images.empty()) return make_error((dir / "truth.json").string() + ": no images");
  return s;
}

cv::Mat add_sensor_noise(const cv::Mat& clean, std::uint64_t seed) {
  CV_Assert(clean.type() == CV_8UC1);
  cv::RNG rng(seed);
  cv::Mat out(clean.size(), CV_8UC1);
  for (int y = 0; y < clean.rows; ++y) {
    const auto* in = clean.ptr<std::uint8_t>(y);
    auto* o = out.ptr<std::uint8_t>(y);
    for (int x = 0; x < clean.cols; ++x) {
      const double v = in[x] + rng.gaussian(std::sqrt(0.5 * in[x] + 3.0));
      o[x] = static_cast<std::uint8_t>(std::clamp(std::lround(v), 0L, 255L));
    }
  }
  return out;
}

std::uint64_t noise_seed(std::size_t image_index) {
  return 0x6d65636861ULL + image_index;
}

ImageScore score(const DetectionResult& r, const TruthImage& truth) {
  ImageScore s;
  s.found = r.found;
  s.holes = static_cast<int>(truth.holes.size());
  s.confidence = r.confidence;
  s.ms = r.times.total_ms;
  s.failure = r.failure;
  if (!r.found) return s;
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
  if (!s.found) failures.push_back(image + ": " + s.failure);
  if (s.wrong)
    failures.push_back(image + ": wrong answer, " + std::to_string(s.max_error_px) + " px off");
}

double CaseScore::mean_error_px() const {
  if (errors_px.empty()) return NAN;
  double sum = 0;
  for (double e : errors_px) sum += e;
  return sum / static_cast<double>(errors_px.size());
}

double CaseScore::max_error_px() const {
  return errors_px.empty() ? NAN : *std::max_element(errors_px.begin(), errors_px.end());
}

}  // namespace raf::mechatag::dev
