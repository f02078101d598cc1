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

// Renders the pixels of `rect` into `out` (CV_8UC3).
void render_rect(const Scene& scene, bool dynamic, const RayGrid& grid, const View& view,
                 const Bounds& bounds, const cv::Rect& rect, cv::Mat& out) {
  const int bands = (rect.height + kBandRows - 1) / kBandRows;
  cv::parallel_for_(cv::Range(0, bands), [&](const cv::Range& range) {
    std::vector<Sample> corners;
    for (int band = range.start; band < range.end; ++band) {
      const int y0 = rect.y + band * kBandRows;
      const int y1 = std::min(rect.y + rect.height, y0 + kBandRows);
      const int w = rect.width + 1;
      const Cull cull = cull_for(bounds, cv::Rect(rect.x - 1, y0 - 1, rect.width + 2, y1 - y0 + 2));
      corners.assign(std::size_t(y1 - y0 + 1) * std::size_t(w), Sample{});
      for (int i = y0; i <= y1; ++i)
        for (int j = 0; j < w; ++j) {
          const cv::Vec2f& xy = grid.at(i, rect.x + j);
          Sample& s = corners[std::size_t(i - y0) * std::size_t(w) + std::size_t(j)];
          s = std::isfinite(xy[0]) ? scene.trace(view.ray(xy), dynamic, &cull) : Sample{};
        }
      for (int y = y0; y < y1; ++y) {
        auto* dst = out.ptr<cv::Vec3b>(y);
        const Sample* top = &corners[std::size_t(y - y0) * std::size_t(w)];
        const Sample* bottom = top + w;
        for (int x = rect.x; x < rect.x + rect.width; ++x) {
          const int j = x - rect.x;
          const Sample &a = top[j], &b = top[j + 1], &c = bottom[j], &d = bottom[j + 1];
          cv::Vec3f sum;
          if (a.key == b.key && a.key == c.key && a.key == d.key) {
            sum = (a.bgr + b.bgr + c.bgr + d.bgr) * 0.25f;
          } else {
            const cv::Vec2f &pa = grid.at(y, x), &pb = grid.at(y, x + 1), &pc = grid.at(y + 1, x),
                            &pd = grid.at(y + 1, x + 1);
            for (int sy = 0; sy < kSuper; ++sy)
              for (int sx = 0; sx < kSuper; ++sx) {
                const cv::Vec2f xy =
                    bilerp(pa, pb, pc, pd, (sx + 0.5f) / kSuper, (sy + 0.5f) / kSuper);
                sum += scene.trace(view.ray(xy), dynamic, &cull).bgr;
              }
            sum *= 1.0f / (kSuper * kSuper);
          }
          dst[x] = cv::Vec3b(cv::saturate_cast<std::uint8_t>(sum[0]),
                             cv::saturate_cast<std::uint8_t>(sum[1]),
                             cv::saturate_cast<std::uint8_t>(sum[2]));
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
  const CameraIntrinsics& in = grid.intrinsics;
  double x0 = 1e9, y0 = 1e9, x1 = -1e9, y1 = -1e9;
  constexpr int kSteps = 24;
  for (int k = 0; k <= kSteps; ++k) {
    const double u = double(k) / kSteps;
    const cv::Vec2d edge[4] = {{lo[0] + u * (hi[0] - lo[0]), lo[1]},
                               {lo[0] + u * (hi[0] - lo[0]), hi[1]},
                               {lo[0], lo[1] + u * (hi[1] - lo[1])},
                               {hi[0], lo[1] + u * (hi[1] - lo[1])}};
    for (const auto& e : edge) {
      const cv::Vec2d d = distort_normalized(in.dist, e);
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
  // The background (no parts, no robots) for the last camera pose seen twice in a row.
  bool have_background = false;
  CameraPose background_pose;
  cv::Mat background;
  bool have_last_pose = false;
  CameraPose last_pose;
  // The previous frame before photometry, to redraw only what moved.
  bool have_previous = false;
  CameraPose previous_pose;
  std::vector<std::vector<double>> previous_objects;
  std::vector<cv::Rect> previous_rects;
  cv::Mat previous;
  PhotometryPipeline photometry;

  State(Field f, PartsConfig p)
      : field(std::move(f)), parts(std::move(p)), static_scene(field, parts) {}

  std::shared_ptr<const RayGrid> grid_for(const CameraIntrinsics& in) {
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
bool point_seen(const Scene& scene, const cv::Vec3d& eye, const cv::Vec3d& p,
                const CameraPose& pose, const RayGrid& grid) {
  cv::Matx33d r;
  cv::Rodrigues(pose.rvec, r);
  const cv::Vec3d c = r * p + pose.tvec_mm;
  if (c[2] < 1) return false;
  const double nx = c[0] / c[2], ny = c[1] / c[2];
  if (nx * nx + ny * ny > grid.max_r2) return false;
  const Ray ray{eye, p - eye};  // t = 1 at the point
  const Hit hit = scene.intersect(ray, true);
  const double tolerance = 0.05 / cv::norm(ray.d);  // 0.05 mm
  return hit.t > 1 - tolerance;
}

bool inside_image(const std::array<cv::Point2d, 4>& corners, const CameraIntrinsics& in) {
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
  constexpr double kInset = 0.03;
  for (int i = 0; i <= 4; ++i)
    for (int j = 0; j <= 4; ++j) {
      const double u = kInset + (1 - 2 * kInset) * i / 4.0, v = kInset + (1 - 2 * kInset) * j / 4.0;
      if (!point_seen(scene, eye, at(u, v), pose, grid)) return false;
    }
  const double ring = 0.5 / cells;
  for (int i = 0; i <= 6; ++i) {
    const double u = -ring + (1 + 2 * ring) * i / 6.0;
    for (const auto& [a, b] :
         {std::pair(u, -ring), std::pair(u, 1 + ring), std::pair(-ring, u), std::pair(1 + ring, u)})
      if (!point_seen(scene, eye, at(a, b), pose, grid)) return false;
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
  for (const FloorShadow& sh : scene.shadows())
    out.push_back({-1.0, sh.center[0], sh.center[1], sh.half[0], sh.half[1], sh.cos_yaw, sh.sin_yaw,
                   sh.strength, sh.blur_mm});
  return out;
}

// The region of the image where a moving object (box or shadow) can appear.
std::optional<cv::Rect> object_bounds(const Scene& scene, std::size_t object,
                                      const CameraPose& pose, const RayGrid& grid) {
  const std::size_t boxes = scene.boxes().size() - scene.static_box_count();
  if (object < boxes)
    return image_bounds(box_outline(scene.boxes()[scene.static_box_count() + object]), pose, grid);
  return image_bounds(shadow_outline(scene.shadows()[object - boxes]), pose, grid);
}

std::array<cv::Point2d, 4> project4(const CameraIntrinsics& in, const CameraPose& pose,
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
  const double time = s.time_s(frame);
  const int cells = scene.field_decals().empty() ? 7 : scene.field_decals().front().cells;
  for (const PartTrack& track : s.parts) {
    const auto v = track.path.at(time);
    PartTruth p;
    p.id = track.id;
    p.type = track.type;
    p.x_mm = v[0];
    p.y_mm = v[1];
    p.z_mm = v[2];
    p.yaw_deg = v[3];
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

SimFrame FieldRenderer::render(const Scenario& scenario, std::int64_t frame_index,
                               bool noiseless) const {
  const Scenario::Impl& s = *scenario.impl();
  const double time = s.time_s(frame_index);
  const CameraPose pose = s.camera_pose(time);
  const auto grid = state_->grid_for(s.intrinsics);
  const View view = make_view(pose);
  const Photometry& ph = s.photometry;

  Scene scene = state_->static_scene;
  scene.set_dynamic(s, time, !noiseless);

  cv::Mat image;
  const auto objects = dynamic_signature(scene);
  const Bounds bounds = scene_bounds(scene, pose, *grid);
  {
    std::lock_guard lock(state_->mutex);
    State& st = *state_;
    // A camera that stays put: render the static scene once and keep it.
    if (!(st.have_background && same_pose(st.background_pose, pose)) && st.have_last_pose &&
        same_pose(st.last_pose, pose)) {
      cv::Mat bg(s.intrinsics.height, s.intrinsics.width, CV_8UC3);
      render_rect(st.static_scene, false, *grid, view, bounds, cv::Rect(0, 0, bg.cols, bg.rows),
                  bg);
      st.background = bg;
      st.background_pose = pose;
      st.have_background = true;
      st.have_previous = false;
    }
    st.last_pose = pose;
    st.have_last_pose = true;
    if (st.have_background && same_pose(st.background_pose, pose)) {
      // Redraw the regions of what moved since the previous frame (where it
      // was and where it is), or of every moving thing on the background.
      std::vector<cv::Rect> rects;
      if (st.have_previous && same_pose(st.previous_pose, pose) &&
          st.previous_objects.size() == objects.size()) {
        image = st.previous.clone();
        for (std::size_t i = 0; i < objects.size(); ++i) {
          if (objects[i] == st.previous_objects[i]) continue;
          cv::Rect r = object_bounds(scene, i, pose, *grid).value_or(cv::Rect());
          if (i < st.previous_rects.size()) r |= st.previous_rects[i];
          if (!r.empty()) rects.push_back(r);
        }
      } else {
        image = st.background.clone();
        for (std::size_t i = 0; i < objects.size(); ++i)
          if (auto r = object_bounds(scene, i, pose, *grid)) rects.push_back(*r);
      }
      for (const cv::Rect& r : rects) render_rect(scene, true, *grid, view, bounds, r, image);
      st.previous = image.clone();
      st.previous_pose = pose;
      st.previous_objects = objects;
      st.previous_rects.clear();
      for (std::size_t i = 0; i < objects.size(); ++i)
        st.previous_rects.push_back(object_bounds(scene, i, pose, *grid).value_or(cv::Rect()));
      st.have_previous = true;
    }
  }
  if (image.empty()) {
    image.create(s.intrinsics.height, s.intrinsics.width, CV_8UC3);
    render_rect(scene, true, *grid, view, bounds, cv::Rect(0, 0, image.cols, image.rows), image);
  }

  if (!noiseless && ph.any()) state_->photometry.apply(image, ph, s.seed, frame_index);
  if (s.mono) cv::cvtColor(image, image, cv::COLOR_BGR2GRAY);

  SimFrame out;
  out.image = image;
  out.truth = compute_truth(scene, s, state_->field, state_->parts, frame_index, pose, *grid);
  return out;
}

}  // namespace raf::sim
