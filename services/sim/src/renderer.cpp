// FieldRenderer: inverse-mapping ray tracer with adaptive supersampling, a
// cached static background per camera pose, photometry and ground truth.
#include <cmath>
#include <mutex>
#include <numbers>
#include <opencv2/calib3d.hpp>
#include <opencv2/core/utility.hpp>
#include <opencv2/imgproc.hpp>

#include "photometry.hpp"
#include "raf/sim/field_sim.hpp"
#include "raygrid.hpp"
#include "scenario_impl.hpp"
#include "scene.hpp"

namespace raf::sim {

namespace {

// Sub-samples per side where a pixel's corners disagree (an edge crosses it).
constexpr int kSuper = 4;
constexpr int kBandRows = 8;
constexpr int kTileCols = 128;

struct View {
  cv::Matx33d r_t;  // camera to field rotation (R^T)
  cv::Vec3d eye;    // camera centre, field frame
  Ray ray(const cv::Vec2f& xy) const { return {eye, r_t * cv::Vec3d(xy[0], xy[1], 1.0)}; }
};

View make_view(const CameraPose& pose) {
  cv::Matx33d r;
  cv::Rodrigues(pose.rvec, r);
  return {r.t(), pose.position_mm()};
}

bool same_pose(const CameraPose& a, const CameraPose& b) {
  return a.rvec == b.rvec && a.tvec_mm == b.tvec_mm;
}

cv::Vec2f bilerp(const cv::Vec2f& a, const cv::Vec2f& b, const cv::Vec2f& c, const cv::Vec2f& d,
                 float u, float v) {
  return (a * (1 - u) + b * u) * (1 - v) + (c * (1 - u) + d * u) * v;
}

// Image bounds of every box and floor marker for one frame (empty: not in view).
struct Bounds {
  std::vector<cv::Rect> boxes, floor_decals, shadows;
};

// The boxes and floor markers whose bounds overlap a region.
Cull cull_for(const Bounds& bounds, const cv::Rect& region) {
  Cull c;
  for (std::size_t i = 0; i < bounds.boxes.size(); ++i)
    if ((bounds.boxes[i] & region).area() > 0) c.boxes.push_back(int(i));
  for (std::size_t i = 0; i < bounds.floor_decals.size(); ++i)
    if ((bounds.floor_decals[i] & region).area() > 0) c.floor_decals.push_back(int(i));
  for (std::size_t i = 0; i < bounds.shadows.size(); ++i)
    if ((bounds.shadows[i] & region).area() > 0) c.shadows.push_back(int(i));
  return c;
}

// The static field for one camera pose: its pixels and, per pixel corner,
// how far its ray goes and whether it ends on the floor plane.
struct Background {
  cv::Mat image;                    // CV_8UC3
  std::vector<float> depth;         // ray parameter t of the first static hit (inf: none)
  std::vector<std::uint8_t> floor;  // 1: that hit is on the floor plane (field or table)
};

// The part of a cull whose image bounds hold pixel (x, y) (bounds are padded,
// so nothing else can be hit inside the pixel).
void narrow_cull(const Cull& cull, const Bounds& bounds, int x, int y, Cull& out) {
  auto keep = [&](const std::vector<int>& from, const std::vector<cv::Rect>& rects,
                  std::vector<int>& to) {
    to.clear();
    for (int i : from)
      if (rects[std::size_t(i)].contains(cv::Point(x, y))) to.push_back(i);
  };
  keep(cull.boxes, bounds.boxes, out.boxes);
  keep(cull.floor_decals, bounds.floor_decals, out.floor_decals);
  keep(cull.shadows, bounds.shadows, out.shadows);
}

// One pixel from its four corner samples: their average when they agree
// (same surface, same marker cell), else 4 x 4 samples inside it.
template <class CornerFn>
cv::Vec3b shade_pixel(const Scene& scene, bool dynamic, const RayGrid& grid, const View& view,
                      const Cull& band_cull, const Bounds& bounds, Cull& pixel_cull, int y, int x,
                      CornerFn&& corner) {
  const Sample &a = corner(0, 0), &b = corner(0, 1), &c = corner(1, 0), &d = corner(1, 1);
  cv::Vec3f sum;
  if (a.key == b.key && a.key == c.key && a.key == d.key) {
    sum = (a.bgr + b.bgr + c.bgr + d.bgr) * 0.25f;
  } else {
    narrow_cull(band_cull, bounds, x, y, pixel_cull);
    const Cull& cull = pixel_cull;
    const cv::Vec2f &pa = grid.at(y, x), &pb = grid.at(y, x + 1), &pc = grid.at(y + 1, x),
                    &pd = grid.at(y + 1, x + 1);
    for (int sy = 0; sy < kSuper; ++sy)
      for (int sx = 0; sx < kSuper; ++sx) {
        const cv::Vec2f xy = bilerp(pa, pb, pc, pd, (sx + 0.5f) / kSuper, (sy + 0.5f) / kSuper);
        sum += scene.trace(view.ray(xy), dynamic, &cull).bgr;
      }
    sum *= 1.0f / (kSuper * kSuper);
  }
  return {cv::saturate_cast<std::uint8_t>(sum[0]), cv::saturate_cast<std::uint8_t>(sum[1]),
          cv::saturate_cast<std::uint8_t>(sum[2])};
}

// Renders every pixel of the static field (no parts, robots or their
// shadows) into `bg`, keeping each corner's depth for the composition. Tiles
// of kBandRows x kTileCols pixels, each testing only what its bounds overlap.
void render_background(const Scene& scene, const RayGrid& grid, const View& view,
                       const Bounds& bounds, Background& bg) {
  const int width = grid.intrinsics.width, height = grid.intrinsics.height;
  bg.image.create(height, width, CV_8UC3);
  bg.depth.assign(std::size_t(grid.rows) * std::size_t(grid.cols), 0.0f);
  bg.floor.assign(bg.depth.size(), 0);
  const int tiles_x = (width + kTileCols - 1) / kTileCols;
  const int tiles = (height + kBandRows - 1) / kBandRows * tiles_x;
  cv::parallel_for_(cv::Range(0, tiles), [&](const cv::Range& range) {
    std::vector<Sample> corners;
    Cull pixel_cull;
    for (int tile = range.start; tile < range.end; ++tile) {
      const int y0 = tile / tiles_x * kBandRows, y1 = std::min(height, y0 + kBandRows);
      const int x0 = tile % tiles_x * kTileCols, x1 = std::min(width, x0 + kTileCols);
      const int w = x1 - x0 + 1;
      const Cull cull = cull_for(bounds, cv::Rect(x0 - 1, y0 - 1, x1 - x0 + 2, y1 - y0 + 2));
      corners.assign(std::size_t(y1 - y0 + 1) * std::size_t(w), Sample{});
      for (int i = y0; i <= y1; ++i)
        for (int j = x0; j <= x1; ++j) {
          const cv::Vec2f& xy = grid.at(i, j);
          Hit hit;
          if (std::isfinite(xy[0]))
            corners[std::size_t(i - y0) * std::size_t(w) + std::size_t(j - x0)] =
                scene.trace(view.ray(xy), false, &cull, &hit);
          // A tile's last corner row and column are the next tile's first:
          // only the tile at the image's edge stores them (no two threads
          // write the same element).
          if ((i == y1 && y1 < height) || (j == x1 && x1 < width)) continue;
          const std::size_t k = std::size_t(i) * std::size_t(grid.cols) + std::size_t(j);
          bg.depth[k] = float(hit.t);
          bg.floor[k] = std::isfinite(hit.t) && hit.box == -1;
        }
      for (int y = y0; y < y1; ++y) {
        auto* dst = bg.image.ptr<cv::Vec3b>(y);
        const Sample* top = &corners[std::size_t(y - y0) * std::size_t(w)];
        for (int x = x0; x < x1; ++x)
          dst[x] =
              shade_pixel(scene, false, grid, view, cull, bounds, pixel_cull, y, x,
                          [&](int di, int dj) -> const Sample& {
                            return top[std::size_t(di) * std::size_t(w) + std::size_t(x - x0 + dj)];
                          });
      }
    }
  });
}

// Overlapping regions (a part's body, feet and shadow) merged into their
// bounding box where that adds little area, so that the blur does not redo
// the same pixels.
std::vector<cv::Rect> coalesce(std::vector<cv::Rect> rects) {
  for (bool merged = true; merged;) {
    merged = false;
    for (std::size_t i = 0; i < rects.size() && !merged; ++i)
      for (std::size_t j = i + 1; j < rects.size() && !merged; ++j) {
        const cv::Rect both = rects[i] | rects[j];
        const double covered =
            double(rects[i].area()) + rects[j].area() - (rects[i] & rects[j]).area();
        if ((rects[i] & rects[j]).empty() || both.area() > 1.25 * covered) continue;
        rects[i] = both;
        rects.erase(rects.begin() + std::ptrdiff_t(j));
        merged = true;
      }
  }
  return rects;
}

// A run of pixels to compose: rows [y0, y1), columns [x0, x1).
struct Span {
  int y0, y1, x0, x1;
};

// The regions as spans of whole bands, each pixel in at most one span.
std::vector<Span> band_spans(const std::vector<cv::Rect>& rects, cv::Size size) {
  std::vector<Span> spans;
  const int bands = (size.height + kBandRows - 1) / kBandRows;
  std::vector<std::pair<int, int>> runs;
  for (int band = 0; band < bands; ++band) {
    const int y0 = band * kBandRows, y1 = std::min(size.height, y0 + kBandRows);
    runs.clear();
    for (const cv::Rect& r : rects)
      if (r.y < y1 && r.y + r.height > y0 && r.width > 0) runs.emplace_back(r.x, r.x + r.width);
    std::sort(runs.begin(), runs.end());
    for (std::size_t i = 0; i < runs.size();) {
      int x0 = runs[i].first, x1 = runs[i].second;
      for (++i; i < runs.size() && runs[i].first <= x1; ++i) x1 = std::max(x1, runs[i].second);
      spans.push_back({y0, y1, std::max(0, x0), std::min(size.width, x1)});
    }
  }
  return spans;
}

// Composes the moving things (parts, robots, their shadows) over the
// background in `rects` of `out`. A pixel none of whose corners meets a
// moving thing before the static field is the background's, darkened by the
// moving shadows at its centre for the part of it on the floor; any other
// pixel is traced in full. A pure function of the background and the scene,
// so redrawing a region gives the same bytes as drawing the whole frame.
void compose(const Scene& scene, const RayGrid& grid, const View& view, const Bounds& bounds,
             const Background& bg, const std::vector<cv::Rect>& rects, cv::Mat& out) {
  const std::vector<Span> spans = band_spans(rects, out.size());
  cv::parallel_for_(cv::Range(0, int(spans.size())), [&](const cv::Range& range) {
    std::vector<Sample> corners;
    Cull pixel_cull;
    std::vector<std::uint8_t> traced;
    std::vector<Hit> hits;
    for (int n = range.start; n < range.end; ++n) {
      const Span& sp = spans[std::size_t(n)];
      const int w = sp.x1 - sp.x0 + 1;
      const Cull cull =
          cull_for(bounds, cv::Rect(sp.x0 - 1, sp.y0 - 1, sp.x1 - sp.x0 + 2, sp.y1 - sp.y0 + 2));
      // The moving boxes that may cover the span, each tested only where its
      // image bounds are.
      std::vector<int> movers;
      for (int i : cull.boxes)
        if (std::size_t(i) >= scene.static_box_count()) movers.push_back(i);
      const bool any_box = !movers.empty();
      const bool shadows = scene.has_dynamic_shadows(cull);
      if (!any_box && !shadows) {
        for (int y = sp.y0; y < sp.y1; ++y)
          std::copy(bg.image.ptr<cv::Vec3b>(y) + sp.x0, bg.image.ptr<cv::Vec3b>(y) + sp.x1,
                    out.ptr<cv::Vec3b>(y) + sp.x0);
        continue;
      }
      // Per corner: the nearest moving box in front of the static field, if any.
      const std::size_t count = std::size_t(sp.y1 - sp.y0 + 1) * std::size_t(w);
      corners.assign(count, Sample{});
      traced.assign(count, 0);
      hits.assign(count, Hit{});
      for (int i = sp.y0; i <= sp.y1 && any_box; ++i)
        for (int j = sp.x0; j <= sp.x1; ++j) {
          const cv::Vec2f& xy = grid.at(i, j);
          if (!std::isfinite(xy[0])) continue;
          const std::size_t g = std::size_t(i) * std::size_t(grid.cols) + std::size_t(j);
          Hit& hit = hits[std::size_t(i - sp.y0) * std::size_t(w) + std::size_t(j - sp.x0)];
          hit.t = double(bg.depth[g]);
          for (int b : movers) {
            const cv::Rect& r = bounds.boxes[std::size_t(b)];
            if (j >= r.x && j <= r.x + r.width && i >= r.y && i <= r.y + r.height)
              scene.hit_if_nearer(view.ray(xy), b, hit);
          }
        }
      // A corner's sample: the moving box's, or the static field's under the
      // moving shadows.
      auto corner = [&](int i, int j) -> const Sample& {
        const std::size_t k = std::size_t(i - sp.y0) * std::size_t(w) + std::size_t(j - sp.x0);
        if (!traced[k]) {
          const cv::Vec2f& xy = grid.at(i, j);
          if (std::isfinite(xy[0])) {
            const Ray ray = view.ray(xy);
            corners[k] = hits[k].box >= 0
                             ? scene.shade(ray, hits[k], &cull, true)
                             : scene.shade(ray, scene.intersect(ray, false, &cull), &cull, true);
          }
          traced[k] = 1;
        }
        return corners[k];
      };
      for (int y = sp.y0; y < sp.y1; ++y) {
        const auto* src = bg.image.ptr<cv::Vec3b>(y);
        auto* dst = out.ptr<cv::Vec3b>(y);
        const Hit* h0 = &hits[std::size_t(y - sp.y0) * std::size_t(w)];
        const Hit* h1 = h0 + w;
        for (int x = sp.x0; x < sp.x1; ++x) {
          const int j = x - sp.x0;
          if (h0[j].box >= 0 || h0[j + 1].box >= 0 || h1[j].box >= 0 || h1[j + 1].box >= 0) {
            dst[x] = shade_pixel(
                scene, true, grid, view, cull, bounds, pixel_cull, y, x,
                [&](int di, int dj) -> const Sample& { return corner(y + di, x + dj); });
            continue;
          }
          dst[x] = src[x];
          if (!shadows) continue;
          const std::size_t g = std::size_t(y) * std::size_t(grid.cols) + std::size_t(x);
          const int on_floor = bg.floor[g] + bg.floor[g + 1] +
                               bg.floor[g + std::size_t(grid.cols)] +
                               bg.floor[g + std::size_t(grid.cols) + 1];
          if (!on_floor) continue;
          const cv::Vec2f xy =
              (grid.at(y, x) + grid.at(y, x + 1) + grid.at(y + 1, x) + grid.at(y + 1, x + 1)) *
              0.25f;
          const Ray ray = view.ray(xy);
          if (!(ray.d[2] < 0) || !std::isfinite(xy[0])) continue;
          const float lit =
              scene.dynamic_shadow_factor(ray.o - (ray.o[2] / ray.d[2]) * ray.d, cull);
          if (lit >= 1.0f) continue;
          const float gain = 1.0f - 0.25f * float(on_floor) * (1.0f - lit);
          dst[x] = cv::Vec3b(cv::saturate_cast<std::uint8_t>(src[x][0] * gain),
                             cv::saturate_cast<std::uint8_t>(src[x][1] * gain),
                             cv::saturate_cast<std::uint8_t>(src[x][2] * gain));
        }
      }
    }
  });
}

// Pixel bounding box of field points, or the whole image when any of them is
// behind the camera. Computed through the undistorted ray grid's bounds so
// that points far outside the view cannot fold back into it.
std::optional<cv::Rect> image_bounds(const std::vector<cv::Vec3d>& pts, const CameraPose& pose,
                                     const RayGrid& grid) {
  const cv::Rect full(0, 0, grid.intrinsics.width, grid.intrinsics.height);
  cv::Matx33d r;
  cv::Rodrigues(pose.rvec, r);
  cv::Vec2d lo(1e9, 1e9), hi(-1e9, -1e9);
  for (const auto& p : pts) {
    const cv::Vec3d c = r * p + pose.tvec_mm;
    if (c[2] < 1) return full;
    const cv::Vec2d n(c[0] / c[2], c[1] / c[2]);
    lo = {std::min(lo[0], n[0]), std::min(lo[1], n[1])};
    hi = {std::max(hi[0], n[0]), std::max(hi[1], n[1])};
  }
  lo = {std::max(lo[0], grid.min_xy[0]), std::max(lo[1], grid.min_xy[1])};
  hi = {std::min(hi[0], grid.max_xy[0]), std::min(hi[1], grid.max_xy[1])};
  if (lo[0] > hi[0] || lo[1] > hi[1]) return std::nullopt;
  const Intrinsics& in = grid.intrinsics;
  const auto lens = lens_of(in);
  double x0 = 1e9, y0 = 1e9, x1 = -1e9, y1 = -1e9;
  constexpr int kSteps = 24;
  for (int k = 0; k <= kSteps; ++k) {
    const double u = double(k) / kSteps;
    const cv::Vec2d edge[4] = {{lo[0] + u * (hi[0] - lo[0]), lo[1]},
                               {lo[0] + u * (hi[0] - lo[0]), hi[1]},
                               {lo[0], lo[1] + u * (hi[1] - lo[1])},
                               {hi[0], lo[1] + u * (hi[1] - lo[1])}};
    for (const auto& e : edge) {
      const cv::Vec2d d = distort_normalized(lens, e);
      const double px = in.fx * d[0] + in.cx, py = in.fy * d[1] + in.cy;
      x0 = std::min(x0, px), y0 = std::min(y0, py), x1 = std::max(x1, px), y1 = std::max(y1, py);
    }
  }
  constexpr int kPad = 3;
  cv::Rect rect(cv::Point(int(std::floor(x0)) - kPad, int(std::floor(y0)) - kPad),
                cv::Point(int(std::ceil(x1)) + kPad + 1, int(std::ceil(y1)) + kPad + 1));
  rect &= full;
  if (rect.empty()) return std::nullopt;
  return rect;
}

std::vector<cv::Vec3d> box_outline(const SceneBox& b) {
  std::vector<cv::Vec3d> pts;
  constexpr int kSteps = 4;  // points along each edge, for the lens's curved edges
  for (int axis = 0; axis < 3; ++axis)
    for (int s1 = -1; s1 <= 1; s1 += 2)
      for (int s2 = -1; s2 <= 1; s2 += 2)
        for (int k = 0; k <= kSteps; ++k) {
          cv::Vec3d l;
          l[axis] = b.half[axis] * (2.0 * k / kSteps - 1);
          l[(axis + 1) % 3] = s1 * b.half[(axis + 1) % 3];
          l[(axis + 2) % 3] = s2 * b.half[(axis + 2) % 3];
          pts.push_back(b.center + cv::Vec3d(b.cos_yaw * l[0] - b.sin_yaw * l[1],
                                             b.sin_yaw * l[0] + b.cos_yaw * l[1], l[2]));
        }
  return pts;
}

std::vector<cv::Vec3d> shadow_outline(const FloorShadow& s) {
  std::vector<cv::Vec3d> pts;
  const double hx = s.half[0] + s.blur_mm, hy = s.half[1] + s.blur_mm;
  constexpr int kSteps = 4;
  for (int k = 0; k <= kSteps; ++k) {
    const double u = 2.0 * k / kSteps - 1;
    for (const cv::Vec2d& l : {cv::Vec2d(u * hx, -hy), cv::Vec2d(u * hx, hy),
                               cv::Vec2d(-hx, u * hy), cv::Vec2d(hx, u * hy)})
      pts.push_back({s.center[0] + s.cos_yaw * l[0] - s.sin_yaw * l[1],
                     s.center[1] + s.sin_yaw * l[0] + s.cos_yaw * l[1], 0});
  }
  return pts;
}

std::vector<cv::Vec3d> decal_outline(const Decal& d) {
  std::vector<cv::Vec3d> pts;
  constexpr int kSteps = 4;
  for (int k = 0; k <= kSteps; ++k) {
    const double u = (2.0 * k / kSteps - 1) * d.half;
    for (const cv::Vec2d& l :
         {cv::Vec2d(u, -d.half), cv::Vec2d(u, d.half), cv::Vec2d(-d.half, u), cv::Vec2d(d.half, u)})
      pts.push_back(d.center + l[0] * d.u + l[1] * d.v);
  }
  return pts;
}

Bounds scene_bounds(const Scene& scene, const CameraPose& pose, const RayGrid& grid) {
  Bounds b;
  for (const SceneBox& box : scene.boxes())
    b.boxes.push_back(image_bounds(box_outline(box), pose, grid).value_or(cv::Rect()));
  for (int index : scene.floor_decals())
    b.floor_decals.push_back(
        image_bounds(decal_outline(scene.field_decals()[std::size_t(index)]), pose, grid)
            .value_or(cv::Rect()));
  for (const FloorShadow& sh : scene.shadows())
    b.shadows.push_back(image_bounds(shadow_outline(sh), pose, grid).value_or(cv::Rect()));
  return b;
}

std::array<cv::Vec3d, 4> part_corners(const PartTruth& p, double marker_size) {
  const double h = marker_size / 2, yaw = p.yaw_deg * std::numbers::pi / 180.0;
  const double c = std::cos(yaw), s = std::sin(yaw);
  const std::array<cv::Vec2d, 4> local = {cv::Vec2d(-h, h), cv::Vec2d(h, h), cv::Vec2d(h, -h),
                                          cv::Vec2d(-h, -h)};
  std::array<cv::Vec3d, 4> out;
  for (int i = 0; i < 4; ++i)
    out[std::size_t(i)] = {p.x_mm + c * local[std::size_t(i)][0] - s * local[std::size_t(i)][1],
                           p.y_mm + s * local[std::size_t(i)][0] + c * local[std::size_t(i)][1],
                           p.z_mm};
  return out;
}

}  // namespace

struct FieldRenderer::State {
  Field field;
  PartsConfig parts;
  Scene static_scene;
  std::mutex mutex;
  std::shared_ptr<const RayGrid> grid;
  // The background (no parts, no robots) for the last camera pose and lighting.
  bool have_background = false;
  CameraPose background_pose;
  std::vector<double> background_lighting;
  Background background;
  // The previous frame before photometry, to redraw only what moved.
  bool have_previous = false;
  std::vector<std::vector<double>> previous_objects;
  std::vector<cv::Rect> previous_rects;
  cv::Mat previous;
  PhotometryPipeline photometry;
  // Whether the photometry's last input was `previous` (its blurred copy can
  // then be updated in the redrawn regions only).
  bool photometry_follows = false;

  struct Drawn {
    std::vector<cv::Rect> rects;  // redrawn regions
    bool incremental = false;     // over the previous clean frame
  };
  Drawn draw(const Scenario::Impl& s, double time, bool with_shadows, const RayGrid& grid);

  State(Field f, PartsConfig p)
      : field(std::move(f)), parts(std::move(p)), static_scene(field, parts) {}

  std::shared_ptr<const RayGrid> grid_for(const Intrinsics& in) {
    std::lock_guard lock(mutex);
    if (!grid || !grid->same_camera(in)) {
      grid = std::make_shared<const RayGrid>(in);
      have_background = false;
    }
    return grid;
  }
};

FieldRenderer::FieldRenderer(Field field, PartsConfig parts)
    : state_(std::make_unique<State>(std::move(field), std::move(parts))) {}

FieldRenderer::~FieldRenderer() = default;

namespace {

// Whether a field point is seen directly: in front of the camera, inside the
// image's field of view, and the first thing along its ray.
bool point_seen(const Scene& scene, const cv::Vec3d& eye, const cv::Vec3d& p, const cv::Matx33d& r,
                const CameraPose& pose, const RayGrid& grid) {
  const cv::Vec3d c = r * p + pose.tvec_mm;
  if (c[2] < 1) return false;
  const double nx = c[0] / c[2], ny = c[1] / c[2];
  if (nx * nx + ny * ny > grid.max_r2) return false;
  const Ray ray{eye, p - eye};  // t = 1 at the point
  const Hit hit = scene.intersect(ray, true);
  const double tolerance = 0.05 / cv::norm(ray.d);  // 0.05 mm
  return hit.t > 1 - tolerance;
}

bool inside_image(const std::array<cv::Point2d, 4>& corners, const Intrinsics& in) {
  for (const auto& c : corners)
    if (!(c.x >= 0 && c.y >= 0 && c.x <= in.width - 1 && c.y <= in.height - 1)) return false;
  return true;
}

// A marker is visible when it faces the camera, its corners are in the image,
// and a 5 x 5 grid over it (slightly inside its edges) and a ring half a cell
// outside it (its quiet zone, which the detector needs) are unoccluded.
bool marker_seen(const Scene& scene, const std::array<cv::Vec3d, 4>& c3, const cv::Vec3d& normal,
                 const cv::Vec3d& eye, const CameraPose& pose, const RayGrid& grid,
                 const std::array<cv::Point2d, 4>& c2, int cells) {
  const cv::Vec3d centre = (c3[0] + c3[1] + c3[2] + c3[3]) * 0.25;
  if ((eye - centre).dot(normal) <= 0) return false;
  if (!inside_image(c2, grid.intrinsics)) return false;
  auto at = [&](double u, double v) {  // u along the top edge, v down the left one
    const cv::Vec3d top = c3[0] + u * (c3[1] - c3[0]);
    const cv::Vec3d bottom = c3[3] + u * (c3[2] - c3[3]);
    return cv::Vec3d(top + v * (bottom - top) + normal * 0.01);
  };
  cv::Matx33d r;
  cv::Rodrigues(pose.rvec, r);
  constexpr double kInset = 0.03;
  for (int i = 0; i <= 4; ++i)
    for (int j = 0; j <= 4; ++j) {
      const double u = kInset + (1 - 2 * kInset) * i / 4.0, v = kInset + (1 - 2 * kInset) * j / 4.0;
      if (!point_seen(scene, eye, at(u, v), r, pose, grid)) return false;
    }
  const double ring = 0.5 / cells;
  for (int i = 0; i <= 6; ++i) {
    const double u = -ring + (1 + 2 * ring) * i / 6.0;
    for (const auto& [a, b] :
         {std::pair(u, -ring), std::pair(u, 1 + ring), std::pair(-ring, u), std::pair(1 + ring, u)})
      if (!point_seen(scene, eye, at(a, b), r, pose, grid)) return false;
  }
  return true;
}

// What determines a moving object's pixels, to tell whether it moved.
std::vector<std::vector<double>> dynamic_signature(const Scene& scene) {
  std::vector<std::vector<double>> out;
  for (std::size_t i = scene.static_box_count(); i < scene.boxes().size(); ++i) {
    const SceneBox& b = scene.boxes()[i];
    out.push_back({double(b.kind), b.center[0], b.center[1], b.center[2], b.half[0], b.half[1],
                   b.half[2], b.cos_yaw, b.sin_yaw, b.color[0], b.color[1], b.color[2],
                   double(b.part >= 0 ? scene.part_id(b.part) : -1)});
  }
  for (std::size_t i = scene.static_shadow_count(); i < scene.shadows().size(); ++i) {
    const FloorShadow& sh = scene.shadows()[i];
    out.push_back({-1.0, sh.center[0], sh.center[1], sh.half[0], sh.half[1], sh.cos_yaw, sh.sin_yaw,
                   sh.strength, sh.blur_mm});
  }
  return out;
}

// The region of the image where a moving object (box or moving shadow) can
// appear; objects are numbered as dynamic_signature lists them.
std::optional<cv::Rect> object_bounds(const Scene& scene, std::size_t object,
                                      const CameraPose& pose, const RayGrid& grid) {
  const std::size_t boxes = scene.boxes().size() - scene.static_box_count();
  if (object < boxes)
    return image_bounds(box_outline(scene.boxes()[scene.static_box_count() + object]), pose, grid);
  return image_bounds(shadow_outline(scene.shadows()[scene.static_shadow_count() + object - boxes]),
                      pose, grid);
}

std::array<cv::Point2d, 4> project4(const Intrinsics& in, const CameraPose& pose,
                                    const std::array<cv::Vec3d, 4>& c3) {
  std::vector<cv::Point3d> pts;
  for (const auto& c : c3) pts.emplace_back(c[0], c[1], c[2]);
  const auto px = project_points(in, pose, pts);
  return {px[0], px[1], px[2], px[3]};
}

FrameTruth compute_truth(const Scene& scene, const Scenario::Impl& s, const Field& field,
                         const PartsConfig& parts, std::int64_t frame, const CameraPose& pose,
                         const RayGrid& grid) {
  FrameTruth t;
  t.frame = frame;
  t.t_capture_ns = std::llround(double(frame) * 1e9 / s.fps);
  t.intrinsics = s.intrinsics;
  t.camera = pose;
  const cv::Vec3d eye = pose.position_mm();
  const int cells = scene.field_decals().empty() ? 7 : scene.field_decals().front().cells;
  for (PartTruth p : s.part_places(frame)) {
    const auto c3 = part_corners(p, parts.marker_size_mm);
    p.corners_px = project4(s.intrinsics, pose, c3);
    p.visible = marker_seen(scene, c3, {0, 0, 1}, eye, pose, grid, p.corners_px, cells);
    t.parts.push_back(p);
  }
  for (const FieldMarker& m : field.markers) {
    MarkerTruth mt;
    mt.id = m.id;
    mt.kind = m.kind == MarkerKind::Floor ? "floor" : "wall";
    std::array<cv::Vec3d, 4> c3;
    const auto corners = m.corners_mm();
    for (int i = 0; i < 4; ++i)
      c3[std::size_t(i)] = {corners[std::size_t(i)].x(), corners[std::size_t(i)].y(),
                            corners[std::size_t(i)].z()};
    const Vec3 n = m.normal();
    mt.corners_px = project4(s.intrinsics, pose, c3);
    mt.visible =
        marker_seen(scene, c3, {n.x(), n.y(), n.z()}, eye, pose, grid, mt.corners_px, cells);
    t.markers.push_back(mt);
  }
  return t;
}

}  // namespace

namespace {

// The instants whose clean frames are averaged into one exposure: the frame's
// time alone, or, when the shutter is open for `exposure_time_s` and
// something moves across the image meanwhile, evenly spread instants over the
// exposure, at most 0.5 px of motion apart (64 at most).
std::vector<double> exposure_instants(const Scenario::Impl& s, const PartsConfig& parts,
                                      const Field& field, double time) {
  const double e = s.photometry.exposure_time_s;
  if (!(e > 0)) return {time};
  const double t0 = time - e / 2, t1 = time + e / 2;
  const CameraPose p0 = s.camera_pose(t0), p1 = s.camera_pose(t1);
  std::vector<cv::Point3d> moving, still;
  auto top_corners = [](std::vector<cv::Point3d>& out, double x, double y, double z, double yaw_deg,
                        double hx, double hy) {
    const double a = yaw_deg * std::numbers::pi / 180.0, c = std::cos(a), sn = std::sin(a);
    for (const auto& [u, v] :
         {std::pair(-hx, -hy), std::pair(hx, -hy), std::pair(hx, hy), std::pair(-hx, hy)})
      out.emplace_back(x + c * u - sn * v, y + sn * u + c * v, z);
  };
  double max_shift = 0;
  auto shift = [&](const std::vector<cv::Point3d>& a, const std::vector<cv::Point3d>& b) {
    if (a.empty()) return;
    const auto pa = project_points(s.intrinsics, p0, a), pb = project_points(s.intrinsics, p1, b);
    const double lim = 2.0 * std::max(s.intrinsics.width, s.intrinsics.height);
    for (std::size_t i = 0; i < pa.size(); ++i)
      if (std::abs(pa[i].x) < lim && std::abs(pa[i].y) < lim && std::abs(pb[i].x) < lim &&
          std::abs(pb[i].y) < lim)
        max_shift = std::max(max_shift, cv::norm(pa[i] - pb[i]));
  };
  const double h = parts.body_mm[0] / 2, w = parts.body_mm[1] / 2;
  std::vector<cv::Point3d> a, b;
  for (const PartTrack& t : s.parts) {
    const auto v0 = t.path.at(t0), v1 = t.path.at(t1);
    top_corners(a, v0[0], v0[1], v0[2], v0[3], h, w);
    top_corners(b, v1[0], v1[1], v1[2], v1[3], h, w);
  }
  for (const ClutterTrack& c : s.clutter) {
    const auto v0 = c.path.at(t0), v1 = c.path.at(t1);
    top_corners(a, v0[0], v0[1], c.size_mm[2], v0[2], c.size_mm[0] / 2, c.size_mm[1] / 2);
    top_corners(b, v1[0], v1[1], c.size_mm[2], v1[2], c.size_mm[0] / 2, c.size_mm[1] / 2);
  }
  if (!same_pose(p0, p1))
    for (const FieldMarker& m : field.markers)
      for (const auto& c : m.corners_mm()) {
        a.emplace_back(c.x(), c.y(), c.z());
        b.emplace_back(c.x(), c.y(), c.z());
      }
  shift(a, b);
  constexpr double kStepPx = 0.5;
  const int n = std::clamp(int(std::ceil(max_shift / kStepPx)), 1, 64);
  if (n == 1) return {time};
  std::vector<double> out;
  for (int k = 0; k < n; ++k) out.push_back(t0 + e * (k + 0.5) / n);
  return out;
}

}  // namespace

// Draws the clean frame (no photometry) at `time` into `previous`, redrawing
// only what moved since the last call when the camera stayed put. Returns
// the redrawn regions and whether the draw was incremental. The caller holds
// the mutex.
FieldRenderer::State::Drawn FieldRenderer::State::draw(const Scenario::Impl& s, double time,
                                                       bool with_shadows, const RayGrid& grid) {
  const CameraPose pose = s.camera_pose(time);
  const View view = make_view(pose);
  Scene scene = static_scene;
  scene.set_dynamic(s, time, with_shadows);
  const auto objects = dynamic_signature(scene);
  const Bounds bounds = scene_bounds(scene, pose, grid);
  // What the static field's look depends on besides the pose: the walls' shadows.
  std::vector<double> lighting;
  for (std::size_t i = 0; i < scene.static_shadow_count(); ++i) {
    const FloorShadow& sh = scene.shadows()[i];
    lighting.insert(lighting.end(),
                    {sh.center[0], sh.center[1], sh.half[0], sh.half[1], sh.strength, sh.blur_mm});
  }
  if (!have_background || !same_pose(background_pose, pose) || background_lighting != lighting) {
    render_background(scene, grid, view, bounds, background);
    background_pose = pose;
    background_lighting = lighting;
    have_background = true;
    have_previous = false;
  }
  // Redraw, in the previous clean frame, the regions of what moved since
  // then (where it was and where it is), or every moving thing on the
  // background.
  Drawn out;
  out.incremental = have_previous && previous_objects.size() == objects.size();
  if (out.incremental) {
    for (std::size_t i = 0; i < objects.size(); ++i) {
      if (objects[i] == previous_objects[i]) continue;
      cv::Rect r = object_bounds(scene, i, pose, grid).value_or(cv::Rect());
      if (i < previous_rects.size()) r |= previous_rects[i];
      if (!r.empty()) out.rects.push_back(r);
    }
  } else {
    background.image.copyTo(previous);
    for (std::size_t i = 0; i < objects.size(); ++i)
      if (auto r = object_bounds(scene, i, pose, grid)) out.rects.push_back(*r);
  }
  compose(scene, grid, view, bounds, background, out.rects, previous);
  previous_objects = objects;
  previous_rects.clear();
  for (std::size_t i = 0; i < objects.size(); ++i)
    previous_rects.push_back(object_bounds(scene, i, pose, grid).value_or(cv::Rect()));
  have_previous = true;
  return out;
}

SimFrame FieldRenderer::render(const Scenario& scenario, std::int64_t frame_index,
                               bool noiseless) const {
  const Scenario::Impl& s = *scenario.impl();
  const double time = s.time_s(frame_index);
  const auto grid = state_->grid_for(s.intrinsics);
  const Photometry& ph = s.photometry;
  const bool photometry = !noiseless && ph.any();
  const std::vector<double> instants =
      noiseless ? std::vector<double>{time}
                : exposure_instants(s, state_->parts, state_->field, time);

  cv::Mat image;
  {
    // One frame at a time: the background, the previous frame and the
    // photometry's blurred copy are shared state.
    std::lock_guard lock(state_->mutex);
    State& st = *state_;
    cv::Mat clean;
    std::vector<cv::Rect> changed;
    bool incremental = true;
    if (instants.size() == 1) {
      const State::Drawn d = st.draw(s, instants.front(), !noiseless, *grid);
      clean = st.previous;
      changed = coalesce(d.rects);
      incremental = d.incremental;
    } else {
      // The exposure: the mean of the clean frames at its instants (16-bit
      // sums, rounded), the same bytes whichever frames came before.
      cv::Mat sum = cv::Mat::zeros(s.intrinsics.height, s.intrinsics.width, CV_16UC3);
      for (double t : instants) {
        st.draw(s, t, !noiseless, *grid);
        cv::add(sum, st.previous, sum, cv::noArray(), CV_16UC3);
      }
      const double n = double(instants.size());
      sum.convertTo(clean, CV_8UC3, 1.0 / n);
      incremental = false;
    }
    // The photometry keeps the blurred clean frame and updates the redrawn
    // regions only (an averaged exposure is a new frame everywhere).
    image = photometry
                ? st.photometry.apply(clean, ph, s.seed, frame_index,
                                      incremental && st.photometry_follows ? &changed : nullptr)
                : clean.clone();
    st.photometry_follows = photometry && instants.size() == 1;
  }
  if (s.mono) cv::cvtColor(image, image, cv::COLOR_BGR2GRAY);

  // The truth is the scene at the middle of the exposure.
  Scene scene = state_->static_scene;
  scene.set_dynamic(s, time, !noiseless);
  SimFrame out;
  out.image = image;
  out.truth = compute_truth(scene, s, state_->field, state_->parts, frame_index,
                            s.camera_pose(time), *grid);
  return out;
}

}  // namespace raf::sim
