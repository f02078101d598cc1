#include "photometry.hpp"

#include <cmath>
#include <numbers>
#include <opencv2/core/utility.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <random>

namespace raf::sim {

namespace {

// Standard normal values drawn once per seed; each image row reads them from
// its own pseudo-random offset, which is much cheaper than drawing per pixel.
constexpr std::size_t kPoolSize = std::size_t(1) << 21;

cv::Mat motion_kernel(double length_px, double angle_deg) {
  const int n = std::max(3, int(std::ceil(length_px)) | 1);
  cv::Mat k = cv::Mat::zeros(n, n, CV_32F);
  const double a = angle_deg * std::numbers::pi / 180.0;
  const cv::Point2d c((n - 1) / 2.0, (n - 1) / 2.0);
  const cv::Point2d d(std::cos(a) * length_px / 2, std::sin(a) * length_px / 2);
  cv::line(k, c - d, c + d, cv::Scalar(1.0), 1, cv::LINE_AA);
  return k / cv::sum(k)[0];
}

}  // namespace

std::uint64_t mix64(std::uint64_t x) {
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}

const cv::Mat& PhotometryPipeline::light_map(cv::Size size, const Photometry& p) {
  const double params[4] = {p.vignetting, p.light_gradient, p.light_angle_deg, p.exposure};
  if (size == light_size_ && std::equal(params, params + 4, light_params_)) return light_;
  cv::Mat map(size, CV_32F);
  const double cx = (size.width - 1) / 2.0, cy = (size.height - 1) / 2.0;
  const double r2_corner = cx * cx + cy * cy;
  const double a = p.light_angle_deg * std::numbers::pi / 180.0;
  const double ux = std::cos(a), uy = std::sin(a);
  const double extent = std::abs(ux) * cx + std::abs(uy) * cy;
  for (int y = 0; y < size.height; ++y) {
    float* row = map.ptr<float>(y);
    for (int x = 0; x < size.width; ++x) {
      const double dx = x - cx, dy = y - cy;
      const double r2 = (dx * dx + dy * dy) / r2_corner;
      const double vignette = 1 - p.vignetting * r2 * (2 - r2);  // smooth, flat at the centre
      const double gradient = 1 + p.light_gradient * (dx * ux + dy * uy) / extent;
      row[x] = float(p.exposure * vignette * gradient);
    }
  }
  light_ = map;
  light_size_ = size;
  std::copy(params, params + 4, light_params_);
  return light_;
}

const std::vector<float>& PhotometryPipeline::noise_pool(std::uint64_t seed) {
  if (pool_ready_ && pool_seed_ == seed) return pool_;
  std::mt19937_64 gen(mix64(seed ^ 0x6e6f697365ULL));
  std::normal_distribution<float> normal(0.0f, 1.0f);
  pool_.resize(kPoolSize);
  for (float& v : pool_) v = normal(gen);
  pool_seed_ = seed;
  pool_ready_ = true;
  return pool_;
}

void PhotometryPipeline::apply(cv::Mat& bgr8, const Photometry& p, std::uint64_t seed,
                               std::int64_t frame) {
  std::lock_guard lock(mutex_);
  // Blur in 8 bits (fast fixed-point filters); the light map is smooth, so
  // applying it after the blur instead of before changes nothing visible.
  cv::Mat img = bgr8;
  if (p.defocus_sigma_px > 0) cv::GaussianBlur(img, img, cv::Size(), p.defocus_sigma_px);
  if (p.motion_blur_px > 0)
    cv::filter2D(img, img, -1, motion_kernel(p.motion_blur_px, p.motion_blur_angle_deg));
  const bool lit = p.exposure != 1.0 || p.vignetting > 0 || p.light_gradient > 0;
  const cv::Mat* light = lit ? &light_map(img.size(), p) : nullptr;
  const bool noisy = p.read_noise_dn > 0 || p.shot_noise_gain > 0;
  float sigma[256];
  for (int i = 0; i < 256; ++i)
    sigma[i] = float(std::sqrt(p.read_noise_dn * p.read_noise_dn + p.shot_noise_gain * i));
  std::uint8_t gamma[256];
  for (int i = 0; i < 256; ++i)
    gamma[i] = p.gamma == 1.0
                   ? std::uint8_t(i)
                   : cv::saturate_cast<std::uint8_t>(255.0 * std::pow(i / 255.0, 1.0 / p.gamma));
  const std::vector<float>* pool = noisy ? &noise_pool(seed) : nullptr;
  const int channels = img.channels();
  const int n = img.cols * channels;
  const std::uint64_t frame_key = mix64(seed) ^ mix64(std::uint64_t(frame) * 0x9e37ULL + 17);
  cv::Mat out(img.size(), img.type());
  // One pass per row: light, noise (from the pool at a per-row offset), gamma.
  cv::parallel_for_(cv::Range(0, img.rows), [&](const cv::Range& range) {
    for (int y = range.start; y < range.end; ++y) {
      const std::uint8_t* src = img.ptr<std::uint8_t>(y);
      const float* gain = light ? light->ptr<float>(y) : nullptr;
      std::uint8_t* dst = out.ptr<std::uint8_t>(y);
      const float* noise = nullptr;
      if (pool) {
        const std::uint64_t off =
            mix64(frame_key + std::uint64_t(y)) % (kPoolSize - std::size_t(n));
        noise = pool->data() + off;
      }
      for (int x = 0, i = 0; x < img.cols; ++x) {
        const float g = gain ? gain[x] : 1.0f;
        for (int c = 0; c < channels; ++c, ++i) {
          float v = src[i] * g;
          if (noise) v += sigma[std::min(255, std::max(0, int(v)))] * noise[i];
          dst[i] = gamma[cv::saturate_cast<std::uint8_t>(v)];
        }
      }
    }
  });
  if (p.jpeg_quality > 0) {
    std::vector<std::uint8_t> bytes;
    cv::imencode(".jpg", out, bytes, {cv::IMWRITE_JPEG_QUALITY, p.jpeg_quality});
    out = cv::imdecode(bytes, cv::IMREAD_UNCHANGED);
  }
  bgr8 = out;
}

}  // namespace raf::sim
