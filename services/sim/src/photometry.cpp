#include "photometry.hpp"

#include <cmath>
#include <numbers>
#include <opencv2/core/hal/intrin.hpp>
#include <opencv2/core/utility.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <random>

namespace raf::sim {

namespace {

// Standard normal values drawn once per seed; each image row reads them from
// its own pseudo-random offset, which is much cheaper than drawing per pixel.
// Stored as 16-bit fixed point (1/kNoiseScale of a sigma): half the memory
// traffic of floats and far finer than the 8-bit output.
constexpr std::size_t kPoolSize = std::size_t(1) << 21;
constexpr float kNoiseScale = 2048.0f;

cv::Mat motion_kernel(double length_px, double angle_deg) {
  const int n = std::max(3, int(std::ceil(length_px)) | 1);
  cv::Mat k = cv::Mat::zeros(n, n, CV_32F);
  const double a = angle_deg * std::numbers::pi / 180.0;
  const cv::Point2d c((n - 1) / 2.0, (n - 1) / 2.0);
  const cv::Point2d d(std::cos(a) * length_px / 2, std::sin(a) * length_px / 2);
  cv::line(k, c - d, c + d, cv::Scalar(1.0), 1, cv::LINE_AA);
  return k / cv::sum(k)[0];
}

// A Gaussian kernel of radius ceil(3 sigma) in 8-bit fixed point (weights sum
// to 256). Integer arithmetic makes a region's blur the same bytes as the
// whole frame's (OpenCV's GaussianBlur of a region differs by a level).
// Each tap is the difference of the rounded tail sums beyond it, so the
// kernel's cumulative profile is within half a unit of the Gaussian's
// everywhere and the rounding is spread over the taps (rounding each tap and
// putting what is lost on the centre piles several units there once sigma
// reaches a few pixels). Symmetric by construction.
std::vector<std::uint16_t> gaussian_kernel(double sigma) {
  const int radius = std::max(1, int(std::ceil(3 * sigma)));
  std::vector<double> w(std::size_t(radius + 1));  // w[i]: weight of tap +-i
  double sum = 0;
  for (int i = 0; i <= radius; ++i) {
    w[std::size_t(i)] = std::exp(-0.5 * i * i / (sigma * sigma));
    sum += (i == 0 ? 1 : 2) * w[std::size_t(i)];
  }
  std::vector<std::uint16_t> k(std::size_t(2 * radius + 1));
  double tail = 0;  // weight of the taps beyond i, one side
  int rounded_tail = 0;
  for (int i = radius; i >= 1; --i) {
    tail += w[std::size_t(i)] / sum;
    const int next = int(std::lround(256 * tail));
    k[std::size_t(radius + i)] = k[std::size_t(radius - i)] = std::uint16_t(next - rounded_tail);
    rounded_tail = next;
  }
  k[std::size_t(radius)] = std::uint16_t(256 - 2 * rounded_tail);
  return k;
}

// Adds the glare spots' light to `img` (8-bit, any channels), each within
// 4 sigma of its centre, saturating like a sensor.
void add_glare(cv::Mat& img, const std::vector<GlareSpot>& spots) {
  const int channels = img.channels();
  const cv::Rect full(0, 0, img.cols, img.rows);
  for (const GlareSpot& g : spots) {
    const int r = int(std::ceil(4 * g.sigma_px));
    const cv::Rect box =
        cv::Rect(int(std::floor(g.x_px)) - r, int(std::floor(g.y_px)) - r, 2 * r + 2, 2 * r + 2) &
        full;
    const double k = -0.5 / (g.sigma_px * g.sigma_px), peak = 255.0 * g.gain;
    for (int y = box.y; y < box.y + box.height; ++y) {
      std::uint8_t* row = img.ptr<std::uint8_t>(y);
      const double dy2 = (y - g.y_px) * (y - g.y_px);
      for (int x = box.x; x < box.x + box.width; ++x) {
        const double add = peak * std::exp(k * ((x - g.x_px) * (x - g.x_px) + dy2));
        for (int c = 0; c < channels; ++c) {
          std::uint8_t& v = row[x * channels + c];
          v = cv::saturate_cast<std::uint8_t>(v + add);
        }
      }
    }
  }
}

int reflect101(int p, int n) {
  if (n == 1) return 0;
  while (p < 0 || p >= n) p = p < 0 ? -p : 2 * n - 2 - p;
  return p;
}

// Horizontal pass over samples [x0, x1) * channels of one row: 16-bit sums
// (at most 255 * 256).
void blur_row(const std::uint8_t* src, std::uint16_t* out, int x0, int x1, int width, int channels,
              const std::vector<std::uint16_t>& k) {
  const int radius = int(k.size()) / 2;
  const int j1 = x1 * channels;
  int j = x0 * channels;
  auto scalar = [&](int sample) {
    const int x = sample / channels, c = sample % channels;
    unsigned sum = 0;
    for (int i = -radius; i <= radius; ++i)
      sum += k[std::size_t(i + radius)] * src[reflect101(x + i, width) * channels + c];
    out[sample - x0 * channels] = std::uint16_t(sum);
  };
  const int inner0 = radius * channels, inner1 = (width - radius) * channels;
  for (; j < j1 && j < inner0; ++j) scalar(j);
#if CV_SIMD128
  for (; j + 8 <= j1 && j + 8 <= inner1; j += 8) {
    cv::v_uint16x8 sum = cv::v_setzero_u16();
    for (int i = -radius; i <= radius; ++i)
      sum +=
          cv::v_load_expand(src + j + i * channels) * cv::v_setall_u16(k[std::size_t(i + radius)]);
    cv::v_store(out + (j - x0 * channels), sum);
  }
#endif
  for (; j < j1; ++j) scalar(j);
}

// Blurs `region` of `src` into the same region of `dst` (same size and type),
// reading src around it as a whole-frame blur does (reflected at the border).
void blur_region(const cv::Mat& src, cv::Mat& dst, const cv::Rect& region,
                 const std::vector<std::uint16_t>& k) {
  const int radius = int(k.size()) / 2, channels = src.channels();
  const int n = region.width * channels, rows = region.height + 2 * radius;
  std::vector<std::uint16_t> h(std::size_t(n) * std::size_t(rows));
  for (int r = 0; r < rows; ++r)
    blur_row(src.ptr<std::uint8_t>(reflect101(region.y - radius + r, src.rows)),
             &h[std::size_t(r) * std::size_t(n)], region.x, region.x + region.width, src.cols,
             channels, k);
  for (int y = 0; y < region.height; ++y) {
    std::uint8_t* out = dst.ptr<std::uint8_t>(region.y + y) + region.x * channels;
    const std::uint16_t* h0 = &h[std::size_t(y) * std::size_t(n)];
    int j = 0;
#if CV_SIMD128
    for (; j + 8 <= n; j += 8) {
      cv::v_uint32x4 lo = cv::v_setall_u32(1 << 15), hi = lo;
      for (std::size_t i = 0; i < k.size(); ++i) {
        cv::v_uint32x4 a, b;
        cv::v_mul_expand(cv::v_load(h0 + i * std::size_t(n) + std::size_t(j)),
                         cv::v_setall_u16(k[i]), a, b);
        lo += a;
        hi += b;
      }
      cv::v_pack_store(out + j, cv::v_pack(lo >> 16, hi >> 16));
    }
#endif
    for (; j < n; ++j) {
      unsigned sum = 1 << 15;
      for (std::size_t i = 0; i < k.size(); ++i)
        sum += k[i] * unsigned(h0[i * std::size_t(n) + std::size_t(j)]);
      out[j] = std::uint8_t(std::min(255u, sum >> 16));
    }
  }
}

// Exposure times vignetting times the light's gradient across the image,
// evaluated per pixel from a few per-row constants (cheaper than reading a
// stored gain map).
struct LightModel {
  float exposure, vignetting;
  float cx, inv_r2, ux_k, row_r2, row_grad;

  LightModel(const Photometry& p, cv::Size size, int y) {
    const double cxd = (size.width - 1) / 2.0, cyd = (size.height - 1) / 2.0;
    const double a = p.light_angle_deg * std::numbers::pi / 180.0;
    const double ux = std::cos(a), uy = std::sin(a);
    const double extent = std::abs(ux) * cxd + std::abs(uy) * cyd;
    const double dy = y - cyd;
    exposure = float(p.exposure);
    vignetting = float(p.vignetting);
    cx = float(cxd);
    inv_r2 = float(1.0 / (cxd * cxd + cyd * cyd));
    ux_k = float(p.light_gradient * ux / extent);
    row_r2 = float(dy * dy / (cxd * cxd + cyd * cyd));
    row_grad = float(1 + p.light_gradient * dy * uy / extent);
  }
  // Smooth and flat at the centre: 1 - v r2 (2 - r2), r2 = 1 at the corners.
  float at(float x) const {
    const float dx = x - cx;
    const float r2 = dx * dx * inv_r2 + row_r2;
    return exposure * (1 - vignetting * r2 * (2 - r2)) * (row_grad + ux_k * dx);
  }
#if CV_SIMD128
  cv::v_float32x4 at(const cv::v_float32x4& x) const {
    using namespace cv;
    const v_float32x4 dx = x - v_setall_f32(cx);
    const v_float32x4 r2 = v_muladd(dx * dx, v_setall_f32(inv_r2), v_setall_f32(row_r2));
    const v_float32x4 vig =
        v_setall_f32(1) - v_setall_f32(vignetting) * r2 * (v_setall_f32(2) - r2);
    const v_float32x4 grad = v_muladd(v_setall_f32(ux_k), dx, v_setall_f32(row_grad));
    return v_setall_f32(exposure) * vig * grad;
  }
#endif
};

// Light, noise and rounding for one row of samples; `noise` holds a window
// of the pool, channel c of pixel x reading noise[c * width + x].
struct RowPass {
  float read2, shot;  // variance = read2 + shot * level
  bool noisy;

  float sample(float v, const std::int16_t* noise, int i) const {
    if (noisy) v += std::sqrt(read2 + shot * v) * (float(noise[i]) * (1 / kNoiseScale));
    return std::nearbyint(v);  // the vector path's rounding (to even)
  }

  void run(const std::uint8_t* src, std::uint8_t* dst, int width, int channels,
           const LightModel& light, const std::int16_t* noise) const {
    int x = 0;
#if CV_SIMD128
    if (channels == 3) x = run_bgr_simd(src, dst, width, light, noise);
#endif
    for (; x < width; ++x) {
      const float g = light.at(float(x));
      for (int c = 0; c < channels; ++c) {
        const int i = x * channels + c;
        dst[i] = cv::saturate_cast<std::uint8_t>(sample(src[i] * g, noise, c * width + x));
      }
    }
  }

#if CV_SIMD128
  // Four floats of one channel: light, noise, round.
  cv::v_int32x4 simd4(const cv::v_float32x4& level, const cv::v_float32x4& gain,
                      const std::int16_t* noise) const {
    using namespace cv;
    v_float32x4 v = level * gain;
    if (noisy) {
      const v_int32x4 n = v_load_expand(noise);
      const v_float32x4 sigma = v_sqrt(v_muladd(v_setall_f32(shot), v, v_setall_f32(read2)));
      v = v_muladd(sigma, v_cvt_f32(n) * v_setall_f32(1 / kNoiseScale), v);
    }
    return v_round(v);
  }

  cv::v_uint8x16 simd16(const cv::v_uint8x16& in, const cv::v_float32x4 (&gain)[4],
                        const std::int16_t* noise) const {
    using namespace cv;
    v_uint16x8 lo16, hi16;
    v_expand(in, lo16, hi16);
    v_uint32x4 q[4];
    v_expand(lo16, q[0], q[1]);
    v_expand(hi16, q[2], q[3]);
    v_int32x4 r[4];
    for (int k = 0; k < 4; ++k)
      r[k] = simd4(v_cvt_f32(v_reinterpret_as_s32(q[k])), gain[k], noise + 4 * k);
    return v_pack_u(v_pack(r[0], r[1]), v_pack(r[2], r[3]));
  }

  int run_bgr_simd(const std::uint8_t* src, std::uint8_t* dst, int width, const LightModel& light,
                   const std::int16_t* noise) const {
    using namespace cv;
    static const std::int16_t kZeros[16] = {};
    const v_float32x4 lane(0, 1, 2, 3);
    int x = 0;
    for (; x + 16 <= width; x += 16) {
      v_uint8x16 b, g, r;
      v_load_deinterleave(src + 3 * x, b, g, r);
      v_float32x4 gain[4];
      for (int k = 0; k < 4; ++k) gain[k] = light.at(v_setall_f32(float(x + 4 * k)) + lane);
      const std::int16_t* n0 = noisy ? noise + x : kZeros;
      const std::int16_t* n1 = noisy ? noise + width + x : kZeros;
      const std::int16_t* n2 = noisy ? noise + 2 * width + x : kZeros;
      v_store_interleave(dst + 3 * x, simd16(b, gain, n0), simd16(g, gain, n1),
                         simd16(r, gain, n2));
    }
    return x;
  }
#endif
};

}  // namespace

std::uint64_t mix64(std::uint64_t x) {
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}

const std::vector<std::int16_t>& PhotometryPipeline::noise_pool(std::uint64_t seed) {
  if (pool_ready_ && pool_seed_ == seed) return pool_;
  std::mt19937_64 gen(mix64(seed ^ 0x6e6f697365ULL));
  std::normal_distribution<float> normal(0.0f, 1.0f);
  pool_.resize(kPoolSize);
  for (std::int16_t& v : pool_)
    v = std::int16_t(std::lround(std::clamp(normal(gen), -15.0f, 15.0f) * kNoiseScale));
  pool_seed_ = seed;
  pool_ready_ = true;
  return pool_;
}

// The clean frame after defocus. A static camera changes only a few regions
// from frame to frame; those (grown by the kernel's radius) are blurred again
// from the clean frame, with the same integer arithmetic as the whole frame,
// reading its pixels around them as a full-frame blur does. `changed` is
// relative to the previous call's frame, so a call without defocus leaves
// the blurred copy behind: it is dropped.
const cv::Mat& PhotometryPipeline::blurred(const cv::Mat& clean, const Photometry& p,
                                           const std::vector<cv::Rect>* changed) {
  const double sigma = p.defocus_sigma_px;
  if (sigma <= 0) {
    blurred_sigma_ = -1;
    return clean;
  }
  const bool valid =
      blurred_sigma_ == sigma && blurred_.size() == clean.size() && blurred_.type() == clean.type();
  const auto kernel = gaussian_kernel(sigma);
  if (!valid || !changed) {
    blurred_.create(clean.size(), clean.type());
    cv::parallel_for_(cv::Range(0, (clean.rows + 63) / 64), [&](const cv::Range& range) {
      for (int band = range.start; band < range.end; ++band)
        blur_region(clean, blurred_,
                    cv::Rect(0, band * 64, clean.cols, std::min(64, clean.rows - band * 64)),
                    kernel);
    });
    blurred_sigma_ = sigma;
    return blurred_;
  }
  const int pad = int(kernel.size()) / 2;
  const cv::Rect full(0, 0, clean.cols, clean.rows);
  for (const cv::Rect& r : *changed) {
    const cv::Rect grown =
        cv::Rect(r.x - pad, r.y - pad, r.width + 2 * pad, r.height + 2 * pad) & full;
    if (!grown.empty()) blur_region(clean, blurred_, grown, kernel);
  }
  return blurred_;
}

cv::Mat PhotometryPipeline::apply(const cv::Mat& clean, const Photometry& p, std::uint64_t seed,
                                  std::int64_t frame, const std::vector<cv::Rect>* changed) {
  std::lock_guard lock(mutex_);
  cv::Mat img = blurred(clean, p, changed);
  if (p.motion_blur_px > 0) {
    cv::Mat moved;
    cv::filter2D(img, moved, -1, motion_kernel(p.motion_blur_px, p.motion_blur_angle_deg));
    img = moved;
  }
  if (!p.glare.empty()) {
    cv::Mat lit = img.clone();  // img may be the cached blurred frame
    add_glare(lit, p.glare);
    img = lit;
  }
  const bool noisy = p.read_noise_dn > 0 || p.shot_noise_gain > 0;
  const std::int16_t* pool = noisy ? noise_pool(seed).data() : nullptr;
  std::uint8_t gamma[256];
  for (int i = 0; i < 256; ++i)
    gamma[i] = cv::saturate_cast<std::uint8_t>(255.0 * std::pow(i / 255.0, 1.0 / p.gamma));
  const RowPass pass{float(p.read_noise_dn * p.read_noise_dn), float(p.shot_noise_gain), noisy};
  const int channels = img.channels();
  const std::size_t window = std::size_t(img.cols) * std::size_t(channels);
  const std::uint64_t frame_key = mix64(seed) ^ mix64(std::uint64_t(frame) * 0x9e37ULL + 17);
  cv::Mat out(img.size(), img.type());
  // One pass per row: light, noise (from the pool at a per-row offset), gamma.
  cv::parallel_for_(cv::Range(0, img.rows), [&](const cv::Range& range) {
    for (int y = range.start; y < range.end; ++y) {
      const std::int16_t* noise =
          pool ? pool + mix64(frame_key + std::uint64_t(y)) % (kPoolSize - window) : nullptr;
      std::uint8_t* dst = out.ptr<std::uint8_t>(y);
      pass.run(img.ptr<std::uint8_t>(y), dst, img.cols, channels, LightModel(p, img.size(), y),
               noise);
      if (p.gamma != 1.0)
        for (std::size_t i = 0; i < window; ++i) dst[i] = gamma[dst[i]];
    }
  });
  if (p.jpeg_quality > 0) {
    std::vector<std::uint8_t> bytes;
    cv::imencode(".jpg", out, bytes, {cv::IMWRITE_JPEG_QUALITY, p.jpeg_quality});
    out = cv::imdecode(bytes, cv::IMREAD_UNCHANGED);
  }
  return out;
}

}  // namespace raf::sim
