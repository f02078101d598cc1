#include "raf/sim/plate.hpp"

#include <algorithm>
#include <cmath>
#include <opencv2/calib3d.hpp>
#include <opencv2/core/utility.hpp>
#include <opencv2/imgproc.hpp>
#include <random>

namespace raf::sim {

namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kRingReferenceMm = 150;  // the ring light's irradiance is 1 at this range

double deg2rad(double d) {
  return d * kPi / 180.0;
}

// Photometric constants of one case. The figures are ours (the paper gives
// none); they are chosen so that the images look like the paper's: PMMA is
// white and its drilled (frosted) surfaces are nearly as bright as its face
// under diffuse room light, steel is dark grey, brushed and strongly specular,
// and the ring light makes the polished top faces glint.
struct Photometry {
  double albedo_top = 0.9;
  double albedo_interior = 0.85;
  double interior_fill = 0.6;  // share of room light that reaches inside a hole regardless of depth
  double occlusion = 0.5;      // how much the rim hides the room light at depth
  double spec_strength = 0.55;
  double spec_exp = 12;
  double sheen = 0;  // room light reflected by the face without the ring light
  double texture = 0.01;
  double bounce = 0.8;  // ring light the bright cone throws back onto the hole's wall
  double ambient = 1.0;
  double ring = 0;
  double gain = 210;         // grey levels per unit radiance
  double background = 0.05;  // the table around the plate
  double behind = 0.04;      // what is seen through a through hole
  // Hard plates: a directional part of the room light (toward the light,
  // plate frame: -z is up out of the face), shadowed by the rim inside a hole.
  double key = 0;
  cv::Vec3d key_dir{0, 0, -1};
};

Photometry photometry_for(const PlateCase& c, bool hard) {
  Photometry p;
  if (c.material == PlateMaterial::Steel) {
    p.albedo_top = 0.30;
    p.albedo_interior = 0.22;
    p.interior_fill = 0.25;
    p.occlusion = 0.7;
    p.spec_strength = 1.6;
    p.spec_exp = 40;
    p.sheen = 0.25;
    p.texture = 0.12;
    p.bounce = 0.1;
    p.gain = 300;
  }
  // Light that enters a through hole leaves through its bottom: far less of
  // it is scattered back onto the wall than in a blind hole.
  if (c.kind == HoleKind::Through) p.interior_fill *= 0.5;
  if (c.ring_light) {
    p.ambient = 0.3;
    p.ring = 0.7;
    p.sheen = 0;
    p.gain = c.material == PlateMaterial::Steel ? 150 : 200;
  }
  if (hard) {
    if (c.ring_light) {
      // The coaxial light is bright enough to clip a white face: what is left
      // of a hole is how much darker than clipped white its frosted inside is.
      if (c.material == PlateMaterial::Pmma) p.gain = 350;
    } else {
      // Room light from above and to the side: half of it diffuse, the other
      // half from one direction, so that inside a hole one wall is lit and the
      // other is in the rim's shadow.
      p.key = 0.5 * p.ambient;
      p.ambient *= 0.5;
      p.interior_fill *= 0.5;
      p.key_dir = cv::normalize(cv::Vec3d(0.55, -0.3, -1.0));
    }
  }
  return p;
}

std::uint32_t hash32(std::int64_t a, std::int64_t b) {
  std::uint64_t h = static_cast<std::uint64_t>(a) * 0x9E3779B97F4A7C15ULL ^
                    (static_cast<std::uint64_t>(b) + 0x632BE59BD9B4E019ULL);
  h ^= h >> 31;
  h *= 0xBF58476D1CE4E5B9ULL;
  h ^= h >> 29;
  return static_cast<std::uint32_t>(h >> 32);
}

double lattice(std::int64_t i, std::int64_t j) {
  return hash32(i, j) / 4294967295.0;
}

// Brushed metal: fine streaks along +x (value noise, smooth in y at 0.1 mm,
// slowly varying along x at 3 mm). In [0, 1].
double brushed(double x_mm, double y_mm) {
  const double fy = y_mm / 0.1;
  const double fx = x_mm / 3.0;
  const auto iy = static_cast<std::int64_t>(std::floor(fy));
  const auto ix = static_cast<std::int64_t>(std::floor(fx));
  const double ty = fy - std::floor(fy), tx = fx - std::floor(fx);
  const double sy = ty * ty * (3 - 2 * ty), sx = tx * tx * (3 - 2 * tx);
  auto row = [&](std::int64_t i) { return lattice(i, iy) * (1 - sy) + lattice(i, iy + 1) * sy; };
  return row(ix) * (1 - sx) + row(ix + 1) * sx;
}

struct HoleGeom {
  cv::Vec2d c;
  double r = 0;
  double cyl_len = 0;  // blind: depth of the cylindrical part above the cone
};

// The scene in the plate frame: one ray per sample.
class Scene {
 public:
  Scene(const PlateGeometry& g, const PlateCase& c, const PlateCamera& cam, const PlatePose& pose,
        bool hard)
      : geo_(g), case_(c), cam_(cam), ph_(photometry_for(c, hard)) {
    Rt_ = pose.R.t();
    origin_ = -(Rt_ * pose.t_mm);
    cone_k_ = std::tan(deg2rad(g.drill_point_deg / 2));
    for (const auto& h : g.holes) {
      HoleGeom hg;
      hg.c = h.center_mm;
      hg.r = h.diameter_mm / 2;
      hg.cyl_len = std::max(0.0, g.depth_mm - hg.r / cone_k_);
      holes_.push_back(hg);
    }
  }

  struct Hit {
    double radiance = 0;
    int id = 0;  // 0 background, 1 top face, 2 + 3 * hole + {0 wall, 1 cone, 2 through}
  };

  Hit trace(double u, double v) const {
    const cv::Vec3d d = Rt_ * cv::Vec3d((u - cam_.cx) / cam_.fx, (v - cam_.cy) / cam_.fy, 1.0);
    if (d[2] <= 1e-9) return {ph_.background, 0};
    const double s = -origin_[2] / d[2];
    if (s <= 0) return {ph_.background, 0};
    const cv::Vec3d p = origin_ + s * d;
    const cv::Vec2d half = geo_.plate_size_mm * 0.5;
    if (std::abs(p[0]) > half[0] || std::abs(p[1]) > half[1]) return {ph_.background, 0};
    for (std::size_t i = 0; i < holes_.size(); ++i) {
      const cv::Vec2d q(p[0] - holes_[i].c[0], p[1] - holes_[i].c[1]);
      if (q.dot(q) < holes_[i].r * holes_[i].r) return interior(static_cast<int>(i), q, d, p);
    }
    return {top_face(p), 1};
  }

 private:
  double room_light(const cv::Vec3d& p) const {
    // Room light is a little uneven across the plate (a window on one side).
    return ph_.ambient * (1.0 + 0.08 * p[0] / 35.0 - 0.05 * p[1] / 22.0);
  }

  double ring_irradiance(const cv::Vec3d& p, const cv::Vec3d& n, double* n_dot_l) const {
    cv::Vec3d to_cam = origin_ - p;
    const double dist = cv::norm(to_cam);
    to_cam /= dist;
    *n_dot_l = std::max(0.0, n.dot(to_cam));
    const double falloff = (kRingReferenceMm / dist) * (kRingReferenceMm / dist);
    return ph_.ring * falloff;
  }

  double top_face(const cv::Vec3d& p) const {
    const cv::Vec3d n(0, 0, -1);
    const double tex = 1.0 + ph_.texture * (2.0 * brushed(p[0], p[1]) - 1.0);
    double nl = 0;
    const double ring = ring_irradiance(p, n, &nl);
    const double diffuse =
        ph_.albedo_top * tex *
        (room_light(p) + ring * nl + ph_.key * std::max(0.0, n.dot(ph_.key_dir)));
    const double specular = ring * ph_.spec_strength * tex * std::pow(nl, ph_.spec_exp);
    return diffuse + specular + ph_.sheen * tex;
  }

  double interior_surface(const cv::Vec3d& p, const cv::Vec3d& n, double r, bool wall,
                          int hole) const {
    const double z = std::max(0.0, p[2]);
    const double up = (1.0 - n[2]) / 2.0;  // share of the hemisphere above the face's normal
    const double sky = r * r / (r * r + z * z);
    const double fill =
        ph_.interior_fill + (1 - ph_.interior_fill) * up * (1 - ph_.occlusion * (1 - sky));
    double nl = 0;
    const double ring = ring_irradiance(p, n, &nl);
    // In a blind hole the bright cone lights the wall too (interreflection).
    const double bounce = wall && case_.kind == HoleKind::Blind ? ph_.bounce : 0.0;
    const double key = ph_.key > 0 ? ph_.key * key_light(p, n, hole) : 0.0;
    return ph_.albedo_interior *
           (room_light(p) * (fill + 0.2 * bounce) + ring * (nl + bounce) + key);
  }

  // The directional room light on a point inside hole `hole` with normal n:
  // lit when it faces the light and the way to the light leaves the hole
  // through its opening rather than through the wall (the rim's shadow).
  double key_light(const cv::Vec3d& p, const cv::Vec3d& n, int hole) const {
    const double facing = n.dot(ph_.key_dir);
    if (facing <= 0 || ph_.key_dir[2] >= 0) return 0;
    const HoleGeom& h = holes_[hole];
    const cv::Vec2d q(p[0] - h.c[0], p[1] - h.c[1]), l(ph_.key_dir[0], ph_.key_dir[1]);
    const double a = l.dot(l);
    if (a < 1e-12) return facing;
    // The farther root of |q + s l| = r: where the way to the light meets the wall.
    const double b = 2 * q.dot(l), c = q.dot(q) - h.r * h.r;
    const double s = (-b + std::sqrt(std::max(0.0, b * b - 4 * a * c))) / (2 * a);
    return p[2] + s * ph_.key_dir[2] <= 0 ? facing : 0.0;
  }

  Hit interior(int hole, const cv::Vec2d& q, const cv::Vec3d& d, const cv::Vec3d& p) const {
    const HoleGeom& h = holes_[hole];
    const int base = 2 + 3 * hole;
    const cv::Vec2d dxy(d[0], d[1]);
    const double a = dxy.dot(dxy);
    const double depth = geo_.depth_mm;
    const double wall_len = case_.kind == HoleKind::Through ? depth : h.cyl_len;
    double s_wall = 1e30;
    if (a > 1e-18) {
      const double b = 2 * q.dot(dxy), c = q.dot(q) - h.r * h.r;
      s_wall = (-b + std::sqrt(std::max(0.0, b * b - 4 * a * c))) / (2 * a);
    }
    const double z_wall = s_wall * d[2];
    if (z_wall <= wall_len) {
      const cv::Vec3d hit = p + s_wall * d;
      cv::Vec2d radial(hit[0] - h.c[0], hit[1] - h.c[1]);
      radial /= std::max(1e-12, cv::norm(radial));
      return {interior_surface(hit, cv::Vec3d(-radial[0], -radial[1], 0), h.r, true, hole), base};
    }
    if (case_.kind == HoleKind::Through) return {ph_.behind, base + 2};
    return cone(hole, q, d, p);
  }

  Hit cone(int hole, const cv::Vec2d& q, const cv::Vec3d& d, const cv::Vec3d& p) const {
    const HoleGeom& h = holes_[hole];
    const double k2 = cone_k_ * cone_k_, depth = geo_.depth_mm;
    const cv::Vec2d dxy(d[0], d[1]);
    // |q + s dxy|^2 = k^2 (depth - s dz)^2
    const double A = dxy.dot(dxy) - k2 * d[2] * d[2];
    const double B = 2 * (q.dot(dxy) + k2 * depth * d[2]);
    const double C = q.dot(q) - k2 * depth * depth;
    double best = -1;
    auto consider = [&](double s) {
      const double z = s * d[2];
      if (s > 0 && z >= h.cyl_len - 1e-9 && z <= depth + 1e-9 && (best < 0 || s < best)) best = s;
    };
    if (std::abs(A) < 1e-15) {
      consider(-C / B);
    } else {
      const double disc = B * B - 4 * A * C;
      if (disc >= 0) {
        const double sq = std::sqrt(disc);
        consider((-B - sq) / (2 * A));
        consider((-B + sq) / (2 * A));
      }
    }
    if (best < 0) best = depth / d[2];  // numerically at the vertex
    const cv::Vec3d hit = p + best * d;
    cv::Vec2d radial(hit[0] - h.c[0], hit[1] - h.c[1]);
    const double rho = cv::norm(radial);
    radial = rho > 1e-12 ? radial / rho : cv::Vec2d(0, 0);
    cv::Vec3d n(-radial[0], -radial[1], -cone_k_);
    n /= cv::norm(n);
    return {interior_surface(hit, n, h.r, false, hole), 2 + 3 * hole + 1};
  }

  const PlateGeometry& geo_;
  PlateCase case_;
  PlateCamera cam_;
  Photometry ph_;
  cv::Matx33d Rt_;
  cv::Vec3d origin_;
  double cone_k_ = 1;
  std::vector<HoleGeom> holes_;
};

cv::Rect2d rim_bounds(const Ellipse& e) {
  const double t = deg2rad(e.angle_deg);
  const double hx = std::hypot(e.a * std::cos(t), e.b * std::sin(t));
  const double hy = std::hypot(e.a * std::sin(t), e.b * std::cos(t));
  return {e.center.x - hx, e.center.y - hy, 2 * hx, 2 * hy};
}

// Pixels that need supersampling: inside a hole's image (plus a margin) or
// next to a pixel that sees another surface.
cv::Mat edge_mask(const cv::Mat& ids, const std::vector<HoleTruth>& holes) {
  cv::Mat mask(ids.size(), CV_8U, cv::Scalar(0));
  for (int y = 0; y < ids.rows; ++y) {
    for (int x = 0; x < ids.cols; ++x) {
      const int id = ids.at<int>(y, x);
      bool differs = false;
      for (int dy = -1; dy <= 1 && !differs; ++dy) {
        for (int dx = -1; dx <= 1; ++dx) {
          const int yy = y + dy, xx = x + dx;
          if (yy < 0 || xx < 0 || yy >= ids.rows || xx >= ids.cols) continue;
          if (ids.at<int>(yy, xx) != id) {
            differs = true;
            break;
          }
        }
      }
      if (differs) mask.at<uchar>(y, x) = 1;
    }
  }
  const cv::Rect image_rect(0, 0, ids.cols, ids.rows);
  for (const auto& h : holes) {
    const cv::Rect2d b = rim_bounds(h.rim);
    const cv::Rect r(
        cv::Point(static_cast<int>(std::floor(b.x)) - 3, static_cast<int>(std::floor(b.y)) - 3),
        cv::Point(static_cast<int>(std::ceil(b.x + b.width)) + 4,
                  static_cast<int>(std::ceil(b.y + b.height)) + 4));
    mask(r & image_rect).setTo(1);
  }
  return mask;
}

void add_noise(cv::Mat& radiance_levels, const RenderOptions& o) {
  if (o.read_noise <= 0 && o.shot_noise <= 0) return;
  std::mt19937_64 rng(o.seed);
  std::normal_distribution<double> normal(0.0, 1.0);
  for (int y = 0; y < radiance_levels.rows; ++y) {
    auto* row = radiance_levels.ptr<float>(y);
    for (int x = 0; x < radiance_levels.cols; ++x) {
      const double v = std::max(0.0f, row[x]);
      const double sigma = std::sqrt(o.read_noise * o.read_noise + o.shot_noise * v);
      row[x] = static_cast<float>(v + sigma * normal(rng));
    }
  }
}

}  // namespace

Result<PlateGeometry> PlateGeometry::from_config(const nlohmann::json& mechatag) {
  try {
    const auto& m = mechatag.at("marker");
    PlateGeometry g;
    g.depth_mm = m.at("depth_mm").get<double>();
    g.drill_point_deg = m.value("drill_point_deg", 118.0);
    const double spacing = m.at("spacing_mm").get<double>();
    const auto& holes = m.at("holes");
    if (!holes.is_array() || holes.size() != 2)
      return make_error("marker.holes: expected two holes");
    for (std::size_t i = 0; i < holes.size(); ++i) {
      PlateHole h;
      h.role = holes[i].at("role").get<std::string>();
      h.diameter_mm = holes[i].at("diameter_mm").get<double>();
      if (h.diameter_mm <= 0) return make_error("marker.holes: diameter_mm must be > 0");
      h.center_mm = cv::Vec2d(i == 0 ? -spacing / 2 : spacing / 2, 0);
      g.holes.push_back(h);
    }
    if (spacing < (g.holes[0].diameter_mm + g.holes[1].diameter_mm) / 2)
      return make_error("marker.spacing_mm: the holes overlap");
    g.plate_size_mm = cv::Vec2d(spacing + 55, 45);
    return g;
  } catch (const nlohmann::json::exception& e) {
    return make_error(std::string("marker: ") + e.what());
  }
}

std::string PlateCase::name() const {
  std::string n = material == PlateMaterial::Pmma ? "P" : "S";
  n += kind == HoleKind::Through ? "T" : "B";
  n += ring_light ? "I" : "NI";
  return n;
}

Result<PlateCase> PlateCase::parse(const std::string& name) {
  for (const auto& c : all())
    if (c.name() == name) return c;
  return make_error("unknown plate case '" + name +
                    "' (PTNI, PTI, PBNI, PBI, STNI, STI, SBNI, SBI)");
}

std::vector<PlateCase> PlateCase::all() {
  std::vector<PlateCase> out;
  for (auto m : {PlateMaterial::Pmma, PlateMaterial::Steel})
    for (auto k : {HoleKind::Through, HoleKind::Blind})
      for (bool ring : {false, true}) out.push_back({m, k, ring});
  return out;
}

PlateCamera PlateCamera::from_config(const nlohmann::json& mechatag) {
  PlateCamera c;
  const auto cam = mechatag.value("camera", nlohmann::json::object());
  c.width = cam.value("width_px", c.width);
  c.height = cam.value("height_px", c.height);
  c.fx = c.fy = cam.value("focal_px", c.fx);
  c.cx = (c.width - 1) / 2.0;
  c.cy = (c.height - 1) / 2.0;
  return c;
}

cv::Vec3d PlatePose::rvec() const {
  cv::Vec3d r;
  cv::Rodrigues(cv::Mat(R), r);
  return r;
}

PlatePose PlatePose::from_angles(const cv::Vec3d& center_mm, double rx_deg, double ry_deg,
                                 double rz_deg) {
  const double a = deg2rad(rx_deg), b = deg2rad(ry_deg), c = deg2rad(rz_deg);
  const cv::Matx33d Rx(1, 0, 0, 0, std::cos(a), -std::sin(a), 0, std::sin(a), std::cos(a));
  const cv::Matx33d Ry(std::cos(b), 0, std::sin(b), 0, 1, 0, -std::sin(b), 0, std::cos(b));
  const cv::Matx33d Rz(std::cos(c), -std::sin(c), 0, std::sin(c), std::cos(c), 0, 0, 0, 1);
  PlatePose p;
  p.R = Rx * Ry * Rz;
  p.t_mm = center_mm;
  return p;
}

Ellipse ellipse_from_conic(const cv::Matx33d& m) {
  const double A = m(0, 0), B = 2 * m(0, 1), C = m(1, 1), D = 2 * m(0, 2), E = 2 * m(1, 2),
               F = m(2, 2);
  const double det = 4 * A * C - B * B;
  Ellipse e;
  if (std::abs(det) < 1e-300) return e;
  const double x0 = (B * E - 2 * C * D) / det;
  const double y0 = (B * D - 2 * A * E) / det;
  const double f0 = A * x0 * x0 + B * x0 * y0 + C * y0 * y0 + D * x0 + E * y0 + F;
  // Eigenvalues of [[A, B/2], [B/2, C]].
  const double mean = (A + C) / 2, diff = std::hypot((A - C) / 2, B / 2);
  const double l_small = mean - diff, l_large = mean + diff;
  e.center = {x0, y0};
  e.a = std::sqrt(std::max(0.0, -f0 / (std::abs(l_small) < std::abs(l_large) ? l_small : l_large)));
  e.b = std::sqrt(std::max(0.0, -f0 / (std::abs(l_small) < std::abs(l_large) ? l_large : l_small)));
  if (e.a < e.b) std::swap(e.a, e.b);
  // The major axis is along the eigenvector of the eigenvalue of smaller magnitude.
  const double l_major = std::abs(l_small) < std::abs(l_large) ? l_small : l_large;
  double angle = std::atan2(l_major - A, B / 2);
  if (std::abs(B) < 1e-300) angle = std::abs(A) <= std::abs(C) ? 0.0 : kPi / 2;
  e.angle_deg = angle * 180.0 / kPi;
  return e;
}

PlateTruth plate_truth(const PlateGeometry& geometry, const PlateCase& which,
                       const PlateCamera& camera, const PlatePose& pose) {
  PlateTruth t;
  t.case_name = which.name();
  t.camera = camera;
  t.pose = pose;
  const cv::Matx33d K = camera.K();
  const cv::Matx33d H =
      K * cv::Matx33d(pose.R(0, 0), pose.R(0, 1), pose.t_mm[0], pose.R(1, 0), pose.R(1, 1),
                      pose.t_mm[1], pose.R(2, 0), pose.R(2, 1), pose.t_mm[2]);
  const cv::Matx33d Hinv = H.inv();
  for (const auto& h : geometry.holes) {
    HoleTruth ht;
    ht.role = h.role;
    ht.diameter_mm = h.diameter_mm;
    const double cx = h.center_mm[0], cy = h.center_mm[1], r = h.diameter_mm / 2;
    const cv::Matx33d circle(1, 0, -cx, 0, 1, -cy, -cx, -cy, cx * cx + cy * cy - r * r);
    cv::Matx33d conic = Hinv.t() * circle * Hinv;
    conic *= 1.0 / cv::norm(conic);
    ht.rim_conic = conic;
    ht.rim = ellipse_from_conic(conic);
    ht.center_cam_mm = pose.R * cv::Vec3d(cx, cy, 0) + pose.t_mm;
    const cv::Vec3d img = K * ht.center_cam_mm;
    ht.center_px = {img[0] / img[2], img[1] / img[2]};
    t.holes.push_back(ht);
  }
  return t;
}

PlateImage render_plate(const PlateGeometry& geometry, const PlateCase& which,
                        const PlateCamera& camera, const PlatePose& pose,
                        const RenderOptions& options, const std::atomic<bool>* cancel) {
  auto cancelled = [cancel] { return cancel && cancel->load(std::memory_order_relaxed); };
  PlateImage out;
  out.truth = plate_truth(geometry, which, camera, pose);
  const Scene scene(geometry, which, camera, pose, options.hard);
  const double gain = photometry_for(which, options.hard).gain;
  cv::Mat levels(camera.height, camera.width, CV_32F);
  cv::Mat ids(camera.height, camera.width, CV_32S);
  cv::parallel_for_(cv::Range(0, camera.height), [&](const cv::Range& rows) {
    for (int y = rows.start; y < rows.end && !cancelled(); ++y)
      for (int x = 0; x < camera.width; ++x) {
        const auto hit = scene.trace(x, y);
        levels.at<float>(y, x) = static_cast<float>(gain * hit.radiance);
        ids.at<int>(y, x) = hit.id;
      }
  });
  if (cancelled()) return out;
  const cv::Mat mask = edge_mask(ids, out.truth.holes);
  const int n = std::max(1, options.supersample);
  cv::parallel_for_(cv::Range(0, camera.height), [&](const cv::Range& rows) {
    for (int y = rows.start; y < rows.end && !cancelled(); ++y)
      for (int x = 0; x < camera.width; ++x) {
        if (!mask.at<uchar>(y, x)) continue;
        double sum = 0;
        for (int j = 0; j < n; ++j)
          for (int i = 0; i < n; ++i)
            sum += scene.trace(x - 0.5 + (i + 0.5) / n, y - 0.5 + (j + 0.5) / n).radiance;
        levels.at<float>(y, x) = static_cast<float>(gain * sum / (n * n));
      }
  });
  // The lens blurs radiance; the sensor clips afterwards (a saturated face's
  // edge is then not where its clipped grey crosses half way).
  if (options.hard && options.optical_blur_px > 0)
    cv::GaussianBlur(levels, levels, cv::Size(0, 0), options.optical_blur_px);
  add_noise(levels, options);
  levels.convertTo(out.image, CV_8U);  // rounds and saturates
  return out;
}

std::vector<SweepPoint> paper_sweep(double working_distance_mm, cv::Vec2d offset_mm) {
  std::vector<SweepPoint> out;
  const cv::Vec3d nominal(offset_mm[0], offset_mm[1], working_distance_mm);
  for (int pct = 100; pct <= 150; pct += 10) {
    const cv::Vec3d c(offset_mm[0], offset_mm[1], working_distance_mm * pct / 100.0);
    out.push_back({"distance", static_cast<double>(pct), PlatePose::from_angles(c, 0, 0, 0)});
  }
  for (int a = -10; a <= 10; a += 5)
    out.push_back({"x", static_cast<double>(a), PlatePose::from_angles(nominal, a, 0, 0)});
  for (int a = -10; a <= 10; a += 5)
    out.push_back({"y", static_cast<double>(a), PlatePose::from_angles(nominal, 0, a, 0)});
  for (int a = -15; a <= 15; a += 5)
    out.push_back({"z", static_cast<double>(a), PlatePose::from_angles(nominal, 0, 0, a)});
  return out;
}

nlohmann::json to_json(const PlateTruth& t) {
  nlohmann::json holes = nlohmann::json::array();
  for (const auto& h : t.holes) {
    std::vector<double> conic;
    for (int i = 0; i < 9; ++i) conic.push_back(h.rim_conic.val[i]);
    holes.push_back(
        {{"role", h.role},
         {"diameter_mm", h.diameter_mm},
         {"center_px", {h.center_px.x, h.center_px.y}},
         {"rim",
          {{"center_px", {h.rim.center.x, h.rim.center.y}},
           {"semi_axes_px", {h.rim.a, h.rim.b}},
           {"angle_deg", h.rim.angle_deg}}},
         {"rim_conic", conic},
         {"center_cam_mm", {h.center_cam_mm[0], h.center_cam_mm[1], h.center_cam_mm[2]}}});
  }
  const cv::Vec3d r = t.pose.rvec();
  return {{"schema", "raf.sim.plate_truth/1"},
          {"case", t.case_name},
          {"camera",
           {{"width", t.camera.width},
            {"height", t.camera.height},
            {"fx", t.camera.fx},
            {"fy", t.camera.fy},
            {"cx", t.camera.cx},
            {"cy", t.camera.cy}}},
          {"pose",
           {{"rvec", {r[0], r[1], r[2]}},
            {"tvec_mm", {t.pose.t_mm[0], t.pose.t_mm[1], t.pose.t_mm[2]}},
            {"frame",
             "origin between the hole centres on the top face, x small->large, z into the plate"}}},
          {"holes", holes},
          {"sweep", t.sweep},
          {"sweep_value", t.sweep_value}};
}

}  // namespace raf::sim
