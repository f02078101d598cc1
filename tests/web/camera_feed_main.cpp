// raf-web-test-camera: plays the camera's part in the web view's end-to-end
// test. Publishes real raf.detections/2 messages (a valid camera pose with its
// reprojection error, and four parts of which one drives across the field) on
// a PUB socket at a fixed rate until SIGTERM.
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <Eigen/Geometry>
#include <cmath>
#include <thread>

#include "raf/proto/detections.hpp"
#include "raf/runtime.hpp"
#include "raf/zmq_util.hpp"

namespace {

struct Waypoint {
  double x, y;
};

// Part 41 leaves incoming slot 2 for machine B1's input and back, for ever,
// so that the page always has a moving part to see.
Waypoint moving_part(double t_s, double period_s) {
  const Waypoint a{-545, 515}, b{303, 150};
  double phase = std::fmod(t_s, period_s) / period_s;  // 0..1
  double u = phase < 0.5 ? phase * 2 : (1 - phase) * 2;
  return {a.x + (b.x - a.x) * u, a.y + (b.y - a.y) * u};
}

// Field -> camera rotation of a camera at `eye` looking at `target` (OpenCV
// camera axes: z forward, x right, y down in the image).
Eigen::Matrix3d look_at(const Eigen::Vector3d& eye, const Eigen::Vector3d& target) {
  Eigen::Vector3d z = (target - eye).normalized();
  Eigen::Vector3d x = z.cross(Eigen::Vector3d::UnitZ()).normalized();
  Eigen::Vector3d y = z.cross(x);
  Eigen::Matrix3d R;
  R.row(0) = x.transpose();
  R.row(1) = y.transpose();
  R.row(2) = z.transpose();
  return R;
}

raf::proto::Detections frame(std::uint64_t seq, double t_s, double period_s) {
  raf::proto::Detections d;
  d.seq = seq;
  d.stamp_ns = raf::wall_ns();
  d.t_capture_ns = d.stamp_ns;
  d.camera_id = "cam0";
  d.frame = static_cast<std::int64_t>(seq);
  d.pose_valid = true;
  raf::proto::CameraPose pose;
  // The paper's hardest view: from (-850, 600, 900) towards the field centre.
  const Eigen::Vector3d centre(-850, 600, 900);
  Eigen::Matrix3d R = look_at(centre, Eigen::Vector3d::Zero());
  Eigen::AngleAxisd aa(R);
  Eigen::Vector3d rvec = aa.angle() * aa.axis();
  Eigen::Vector3d tvec = -R * centre;
  pose.rvec = {rvec.x(), rvec.y(), rvec.z()};
  pose.tvec_mm = {tvec.x(), tvec.y(), tvec.z()};
  pose.position_mm = {centre.x(), centre.y(), centre.z()};
  pose.reprojection_error_px = 0.40 + 0.05 * std::sin(t_s);
  pose.markers_used = 14;
  d.camera_pose = pose;
  auto part = [&](int id, double x, double y, const char* state) {
    raf::proto::PartObservation p;
    p.id = id;
    p.x_mm = x;
    p.y_mm = y;
    p.z_mm = 65;
    p.smoothing = state;
    d.parts.push_back(p);
  };
  Waypoint m = moving_part(t_s, period_s);
  part(40, -695, 515, "stationary");
  part(41, m.x, m.y, "moving");
  part(42, -395, 515, "stationary");
  part(43, -245, 515, "stationary");
  return d;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"raf-web-test-camera: scripted detections for the web view's end-to-end test"};
  raf::CommonOptions common;
  raf::add_common_options(app, common);
  std::string bind = "tcp://127.0.0.1:5551";
  double rate_hz = 20, period_s = 8;
  app.add_option("--bind", bind, "PUB endpoint to bind")->capture_default_str();
  app.add_option("--rate", rate_hz, "Frames per second")->capture_default_str();
  app.add_option("--period", period_s, "Seconds for part 41's round trip")->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  if (!raf::setup_logging(common.log_level)) return 2;
  raf::install_shutdown_handlers();
  zmq::context_t ctx(1);
  auto pub = raf::make_socket(ctx, zmq::socket_type::pub, raf::ZmqSettings{});
  try {
    pub.bind(bind);
  } catch (const zmq::error_t& e) {
    spdlog::error("bind {}: {}", bind, e.what());
    return 1;
  }
  const auto start = raf::mono_ns();
  const auto period = std::chrono::duration<double>(1.0 / rate_hz);
  for (std::uint64_t seq = 1; !raf::shutdown_requested(); ++seq) {
    double t_s = static_cast<double>(raf::mono_ns() - start) / 1e9;
    raf::send_topic_message(pub, raf::proto::Detections::kTopic,
                            raf::proto::encode(frame(seq, t_s, period_s)));
    std::this_thread::sleep_for(period);
  }
  return 0;
}
