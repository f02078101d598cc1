#include "raf/camera/smoothing.hpp"

#include <cmath>

namespace raf::camera {

namespace {

double wrap_deg(double a) {
  a = std::fmod(a + 180.0, 360.0);
  return (a < 0 ? a + 360.0 : a) - 180.0;
}

// One axis of a constant-velocity Kalman filter: state (p, v), covariance P.
void kalman_axis(double& p, double& v, double (&cov)[2][2], double z, double dt, double q,
                 double r) {
  // Predict: p += v dt; P = F P F^T + Q (white acceleration of density q).
  p += v * dt;
  const double p00 = cov[0][0] + dt * (cov[1][0] + cov[0][1]) + dt * dt * cov[1][1];
  const double p01 = cov[0][1] + dt * cov[1][1];
  const double p11 = cov[1][1];
  cov[0][0] = p00 + q * dt * dt * dt / 3.0;
  cov[0][1] = cov[1][0] = p01 + q * dt * dt / 2.0;
  cov[1][1] = p11 + q * dt;
  // Update with the position measurement.
  const double s = cov[0][0] + r * r;
  const double k0 = cov[0][0] / s, k1 = cov[1][0] / s;
  const double innovation = z - p;
  p += k0 * innovation;
  v += k1 * innovation;
  const double c00 = cov[0][0], c01 = cov[0][1];
  cov[0][0] -= k0 * c00;
  cov[0][1] -= k0 * c01;
  cov[1][0] -= k1 * c00;
  cov[1][1] -= k1 * c01;
}

}  // namespace

SmoothingSettings read_smoothing(const JsonReader& r) {
  SmoothingSettings s;
  r.only_keys({"method", "low_bound_mm", "high_bound_mm", "alpha_stationary", "alpha_moving",
               "reacquire_after", "forget_after_s", "kalman"});
  s.method = r.string_or("method", s.method);
  if (s.method != "iir" && s.method != "kalman" && s.method != "none")
    r.at("method").fail("must be \"iir\", \"kalman\" or \"none\", not \"" + s.method + "\"");
  s.low_bound_mm = r.number_or("low_bound_mm", s.low_bound_mm);
  s.high_bound_mm = r.number_or("high_bound_mm", s.high_bound_mm);
  s.alpha_stationary = r.number_or("alpha_stationary", s.alpha_stationary);
  s.alpha_moving = r.number_or("alpha_moving", s.alpha_moving);
  s.reacquire_after = r.integer_or("reacquire_after", s.reacquire_after);
  s.forget_after_s = r.number_or("forget_after_s", s.forget_after_s);
  if (r.has("kalman")) {
    auto k = r.at("kalman");
    k.only_keys({"process_noise_mm_s2", "measurement_noise_mm"});
    s.process_noise_mm_s2 = k.number_or("process_noise_mm_s2", s.process_noise_mm_s2);
    s.measurement_noise_mm = k.number_or("measurement_noise_mm", s.measurement_noise_mm);
  }
  if (s.reacquire_after < 0 || s.reacquire_after > 1000)
    r.at("reacquire_after").fail("must be 0..1000 (frames)");
  if (!(s.forget_after_s > 0 && s.forget_after_s <= 3600))
    r.at("forget_after_s").fail("must be above 0 and at most 3600 (seconds)");
  if (!(s.process_noise_mm_s2 > 0 && s.process_noise_mm_s2 <= 1e9))
    r.at("kalman").fail("process_noise_mm_s2: must be above 0 and at most 1e9");
  if (!(s.measurement_noise_mm > 0 && s.measurement_noise_mm <= 1e6))
    r.at("kalman").fail("measurement_noise_mm: must be above 0 and at most 1e6");
  if (!(s.high_bound_mm <= 1e6)) r.fail("high_bound_mm: must be at most 1e6");
  if (!(s.low_bound_mm > 0 && s.high_bound_mm > s.low_bound_mm))
    r.fail("bounds: need 0 < low_bound_mm < high_bound_mm");
  if (!(s.alpha_stationary > 0 && s.alpha_stationary <= 1 && s.alpha_moving > 0 &&
        s.alpha_moving <= 1))
    r.fail("alpha_stationary and alpha_moving must be in (0, 1]");
  return s;
}

Result<SmoothingSettings> SmoothingSettings::from_json(const Json& j) {
  return parse_json<SmoothingSettings>(j, "", [](const JsonReader& root) {
    return read_smoothing(JsonReader(root.json(), "camera.smoothing"));
  });
}

Smoothed PartSmoother::update(int id, double x, double y, double yaw, std::int64_t t_ns) {
  if (settings_.method == "none") return {x, y, yaw, "raw"};
  auto [it, inserted] = tracks_.try_emplace(id);
  Track& t = it->second;
  const double dt = (t_ns - t.t_ns) * 1e-9;
  if (inserted || dt > settings_.forget_after_s || dt < 0) return start(t, x, y, yaw, t_ns);
  t.t_ns = t_ns;
  return settings_.method == "kalman" ? update_kalman(t, x, y, yaw, dt) : update_iir(t, x, y, yaw);
}

Smoothed PartSmoother::start(Track& t, double x, double y, double yaw, std::int64_t t_ns) const {
  t = Track{};
  t.x = x, t.y = y, t.yaw = yaw, t.t_ns = t_ns;
  const double var = settings_.measurement_noise_mm * settings_.measurement_noise_mm;
  t.pxx[0][0] = t.pyy[0][0] = var;
  t.pxx[1][1] = t.pyy[1][1] = 1e6;  // velocity unknown
  return {x, y, yaw, "new"};
}

// Beyond the high bound the measurement is discarded, unless the last few
// invalid ones agree: then the part was moved and the track restarts there.
bool PartSmoother::reject(Track& t, double x, double y, double distance, Smoothed& out) const {
  if (distance <= settings_.high_bound_mm) {
    t.invalid_run = 0;
    return false;
  }
  const bool agrees = t.invalid_run > 0 && std::hypot(x - t.last_invalid_x, y - t.last_invalid_y) <
                                               settings_.high_bound_mm;
  t.invalid_run = agrees ? t.invalid_run + 1 : 1;
  t.last_invalid_x = x, t.last_invalid_y = y;
  if (t.invalid_run >= settings_.reacquire_after) {
    out = start(t, x, y, t.yaw, t.t_ns);
    return true;
  }
  out = {t.x, t.y, t.yaw, "invalid"};
  return true;
}

Smoothed PartSmoother::update_iir(Track& t, double x, double y, double yaw) const {
  const double distance = std::hypot(x - t.x, y - t.y);
  Smoothed out;
  if (reject(t, x, y, distance, out)) return out;
  const bool stationary = distance < settings_.low_bound_mm;
  const double a = stationary ? settings_.alpha_stationary : settings_.alpha_moving;
  t.x += a * (x - t.x);
  t.y += a * (y - t.y);
  t.yaw = wrap_deg(t.yaw + a * wrap_deg(yaw - t.yaw));
  return {t.x, t.y, t.yaw, stationary ? "stationary" : "moving"};
}

Smoothed PartSmoother::update_kalman(Track& t, double x, double y, double yaw, double dt) const {
  const double distance = std::hypot(x - (t.x + t.vx * dt), y - (t.y + t.vy * dt));
  Smoothed out;
  if (reject(t, x, y, distance, out)) return out;
  const double q = settings_.process_noise_mm_s2, r = settings_.measurement_noise_mm;
  kalman_axis(t.x, t.vx, t.pxx, x, dt, q, r);
  kalman_axis(t.y, t.vy, t.pyy, y, dt, q, r);
  const double a = settings_.alpha_moving;
  t.yaw = wrap_deg(t.yaw + a * wrap_deg(yaw - t.yaw));
  // Stationary when the speed would move it less than the low bound in a second.
  const bool stationary = std::hypot(t.vx, t.vy) < settings_.low_bound_mm;
  return {t.x, t.y, t.yaw, stationary ? "stationary" : "moving"};
}

}  // namespace raf::camera
