// raf-camera: frames in, raf.detections/2 out. Offline (--jsonl) it runs the
// pipeline over a finite source and writes JSON lines; live it publishes on
// ZeroMQ and reports the source's health on "camera.status".
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <thread>

#include "raf/camera/intrinsics_io.hpp"
#include "raf/camera/pipeline.hpp"
#include "raf/camera/service.hpp"
#include "raf/camera/settings.hpp"
#include "raf/camera/sources.hpp"
#include "raf/camera_profiles.hpp"
#include "raf/notify.hpp"
#include "raf/proto/detections.hpp"
#include "raf/runtime.hpp"
#include "raf/time_source.hpp"
#include "raf/zmq_util.hpp"

namespace {

using namespace raf::camera;

struct Options {
  std::string source;
  std::string intrinsics;
  std::string jsonl;
  std::string pub;
  std::string camera_profile;
  bool no_smoothing = false;
  bool realtime = false;
  double speed = 0;
  std::int64_t epoch_ns = 0;
  bool loop = false;
  double fps = 30;
  std::int64_t max_frames = -1;
  double test_stamp_offset_s = 0, test_stamp_step_s = 0;
  std::int64_t test_stamp_step_at_frame = -1;
};

// The service's messages on the PUB socket; each status also goes to systemd.
class Publisher final : public Output {
 public:
  explicit Publisher(zmq::socket_t& pub) : pub_(pub) {}
  void detections(const raf::proto::Detections& d) override {
    raf::send_topic_message(pub_, raf::proto::Detections::kTopic, raf::proto::encode(d));
  }
  void status(const raf::proto::CameraStatus& st) override {
    raf::send_topic_message(pub_, raf::proto::CameraStatus::kTopic, raf::proto::encode(st));
    raf::notify::status(st.source + ": " + st.message + ", " + std::to_string(st.frames) +
                        " frames");
  }

 private:
  zmq::socket_t& pub_;
};

// Offline: one JSON line per frame.
class JsonLines final : public Output {
 public:
  explicit JsonLines(std::ostream& out) : out_(out) {}
  void detections(const raf::proto::Detections& d) override {
    out_ << raf::proto::to_json_doc(d).dump() << "\n";
    out_.flush();
  }
  void status(const raf::proto::CameraStatus&) override {}

 private:
  std::ostream& out_;
};

// Waits, feeding the watchdog (a retry waits up to 5 s), until a stop.
void sleep_ms(std::int64_t ms) {
  const auto until = std::chrono::steady_clock::now() + std::chrono::milliseconds(ms);
  while (!raf::shutdown_requested() && std::chrono::steady_clock::now() < until) {
    raf::notify::watchdog();
    std::this_thread::sleep_for(std::chrono::milliseconds(std::min<std::int64_t>(ms, 50)));
  }
}

int run_live(CameraService& service, zmq::socket_t& pub, std::int64_t max_frames) {
  Publisher out(pub);
  while (!raf::shutdown_requested() && service.frames() != max_frames) {
    raf::notify::watchdog();
    auto step = service.step(out);
    if (!step) {
      spdlog::error("{}", step.error().message);
      return 1;
    }
    if (step->kind == Step::Kind::Retry) {
      spdlog::warn("{} (retry in {} ms)", step->warning, step->retry_in_ms);
      sleep_ms(step->retry_in_ms);
      continue;
    }
    if (!step->warning.empty()) spdlog::warn("{}", step->warning);
    if (step->kind == Step::Kind::Ended) {
      spdlog::info("source {} ended after {} frames", service.source().describe(),
                   service.frames());
      break;
    }
  }
  raf::notify::stopping(fmt::format("stopping after {} frames", service.frames()));
  return 0;
}

int run_offline(CameraService& service, const std::string& jsonl, std::int64_t max_frames) {
  std::ofstream file;
  if (jsonl != "-") {
    file.open(jsonl);
    if (!file) {
      std::cerr << jsonl << ": cannot write\n";
      return 1;
    }
  }
  JsonLines out(jsonl == "-" ? std::cout : file);
  while (!raf::shutdown_requested() && service.frames() != max_frames) {
    auto step = service.step_offline(out);
    if (!step) {
      std::cerr << "error: " << step.error().message << "\n";
      return 1;
    }
    if (!step->warning.empty()) std::cerr << "error: " << step->warning << "\n";
    if (step->kind == Step::Kind::Ended) break;
  }
  return 0;
}

// A frame may take longer than a second (an 8 MP simulator render, a
// blocking device read): once a stop is requested the process gets 800 ms
// to finish cleanly, then exits anyway (sockets have linger 0). This thread
// touches nothing that exit() destroys: main may be running the static
// destructors when it wakes (it once wrote into the notifier's destroyed
// status string, and the heap broke at exit).
void stop_within_a_second() {
  std::thread([] {
    while (!raf::shutdown_requested()) std::this_thread::sleep_for(std::chrono::milliseconds(50));
    std::this_thread::sleep_for(std::chrono::milliseconds(800));
    std::_Exit(0);
  }).detach();
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"RaF camera: ArUco markers, camera pose on the field, parts in field mm"};
  raf::CommonOptions common;
  raf::add_common_options(app, common);
  Options o;
  app.add_option("--source", o.source,
                 "images:DIR, video:FILE, sim:SCENARIO, v4l2:/dev/videoN, gst:PIPELINE, "
                 "aravis:NAME or libcamera:[ID][,WxH] (default: sim on the shipped "
                 "paper-static-binned scenario)");
  app.add_option("--intrinsics", o.intrinsics, "OpenCV YAML from raf-calibrate (not for sim:)");
  app.add_option("--jsonl", o.jsonl, "Offline: one JSON line per frame to FILE or - (stdout)");
  app.add_option("--pub", o.pub, "ZeroMQ PUB endpoint (default: services.json camera.pub_bind)");
  app.add_flag("--no-smoothing", o.no_smoothing, "Report each frame's raw measurement");
  app.add_flag("--realtime", o.realtime, "sim: pace frames at the scenario's frame rate");
  app.add_option("--speed", o.speed,
                 "sim: pace at N times the scenario's rate, stamping frames with wall-clock "
                 "capture times and skipping those the renderer cannot make in time")
      ->check(CLI::PositiveNumber);
  auto* epoch_opt = app.add_option(
      "--epoch-ns", o.epoch_ns,
      "sim with --speed or --realtime: the wall-clock instant (ns since the Unix epoch) of the "
      "scenario's time 0; the cameras of one run given the same one stamp each simulated "
      "instant alike (default: the instant this camera opens its source)");
  app.add_flag("--loop", o.loop, "images, video, sim: start again at the end");
  auto* fps_opt =
      app.add_option("--fps", o.fps,
                     "images: frame rate for capture times without timestamps.txt (default: "
                     "the --camera profile's, else 30)")
          ->check(CLI::PositiveNumber);
  app.add_option("--camera", o.camera_profile,
                 "A camera profile of config/cameras.json: its nominal intrinsics when there is "
                 "no --intrinsics (a data sheet, not a calibration), its frame rate for --fps");
  app.add_option("--test-stamp-offset-s", o.test_stamp_offset_s,
                 "Tests only: add S seconds to every stamp, as a host whose clock is off");
  app.add_option("--test-stamp-step-s", o.test_stamp_step_s,
                 "Tests only: S seconds more from --test-stamp-step-at-frame on (an NTP step)");
  app.add_option("--test-stamp-step-at-frame", o.test_stamp_step_at_frame,
                 "Tests only: the frame number at which the stamps step");
  auto* max_frames_opt = app.add_option("--max-frames", o.max_frames,
                                        "Stop after this many frames (default: no limit)");
  CLI11_PARSE(app, argc, argv);
  if (!raf::setup_logging(common.log_level)) {
    std::cerr << "unknown log level '" << common.log_level << "'\n";
    return 2;
  }
  if (max_frames_opt->count() > 0 && o.max_frames < 1) {
    std::cerr << "--max-frames: expected a number of frames >= 1 (leave it out for no limit), got "
              << o.max_frames << "\n";
    return 2;
  }
  const bool sim = o.source.empty() || o.source.rfind("sim:", 0) == 0;  // sim by default
  if (epoch_opt->count() > 0 && (o.epoch_ns <= 0 || !sim || (!o.realtime && o.speed <= 0))) {
    std::cerr << "--epoch-ns: expected a positive wall-clock instant in ns, for a sim: source "
                 "paced with --speed or --realtime (got "
              << o.epoch_ns << (sim ? "" : ", source " + o.source)
              << (o.realtime || o.speed > 0 ? "" : ", not paced") << ")\n";
    return 2;
  }
  raf::install_shutdown_handlers();
  stop_within_a_second();
  const auto config = raf::find_config_dir(common.config_dir);
  auto field = raf::load_field(config / "field.json");
  auto parts = raf::load_parts(config / "parts.json");
  auto services = raf::load_json_file(config / "services.json");
  if (!field || !parts || !services) {
    std::cerr << (!field   ? field.error()
                  : !parts ? parts.error()
                           : services.error())
                     .message
              << "\n";
    return 1;
  }
  auto settings = load_camera_settings(*services, (config / "services.json").string());
  if (!settings) {
    std::cerr << settings.error().message << "\n";
    return 2;  // a configuration error, like the other services
  }
  if (o.source.empty())
    o.source = "sim:" + (config / "scenarios" / "paper-static-binned.json").string();
  settings->pipeline.smoothing_enabled = !o.no_smoothing;

  std::optional<raf::CameraProfile> profile;
  if (!o.camera_profile.empty()) {
    auto cameras = raf::load_json_file(config / "cameras.json");
    auto p = cameras ? raf::camera_profile(*cameras, o.camera_profile)
                     : raf::Result<raf::CameraProfile>(cameras.error());
    if (!p) {
      std::cerr << (config / "cameras.json").string() << ": " << p.error().message << "\n";
      return 2;
    }
    const std::string kind = o.source.substr(0, o.source.find(':'));
    if (kind != p->source_kind) {
      std::cerr << "--camera " << p->name << ": a camera for " << p->source_kind
                << ": sources, but --source is " << kind << ":\n";
      return 2;
    }
    profile = *p;
    if (fps_opt->count() == 0) o.fps = profile->fps;
  }

  raf::Intrinsics intrinsics;
  if (o.intrinsics.empty() && profile && profile->intrinsics) {
    intrinsics = *profile->intrinsics;
    spdlog::warn(
        "intrinsics: the nominal ones of camera profile {} (a data sheet, not a "
        "calibration: positions may be off by centimetres; calibrate with raf-calibrate "
        "and give --intrinsics)",
        profile->name);
  } else if (!o.intrinsics.empty()) {
    auto k = load_intrinsics(o.intrinsics);
    if (!k) {
      std::cerr << k.error().message << "\n";
      return 1;
    }
    intrinsics = *k;
  } else if (o.source.rfind("sim:", 0) != 0) {
    std::cerr << "--intrinsics FILE (or --camera PROFILE) is required for source " << o.source
              << "\n";
    return 2;
  }
  SourceOptions so{o.fps, o.realtime, o.speed, o.loop, common.config_dir, o.epoch_ns};
  auto source = make_source(o.source, so);
  if (!source) {
    std::cerr << source.error().message << "\n";
    return 2;
  }
  const std::string camera_id = settings->pipeline.camera_id;
  auto pipeline = CameraPipeline::create(*field, *parts, intrinsics, settings->pipeline);
  if (!pipeline) {
    std::cerr << pipeline.error().message << "\n";
    return 1;
  }
  CameraService service(std::move(*source), std::move(*pipeline), camera_id, raf::system_time(),
                        {o.test_stamp_offset_s, o.test_stamp_step_s, o.test_stamp_step_at_frame});
  if (!o.jsonl.empty()) return run_offline(service, o.jsonl, o.max_frames);

  zmq::context_t ctx;
  auto zs = raf::ZmqSettings::parse(services->is_object() ? services->value("zmq", raf::Json())
                                                          : raf::Json());
  if (!zs) {
    std::cerr << (config / "services.json").string() << ": " << zs.error().message << "\n";
    return 2;
  }
  auto pub = raf::make_socket(ctx, zmq::socket_type::pub, *zs);
  const std::string endpoint = o.pub.empty() ? settings->pub_bind : o.pub;
  try {
    pub.bind(endpoint);
  } catch (const zmq::error_t& e) {
    std::cerr << "cannot bind " << endpoint << ": " << e.what() << "\n";
    return 1;
  }
  spdlog::info("publishing detections on {}", endpoint);
  raf::notify::ready("detections on " + endpoint + ", source " + o.source);
  return run_live(service, pub, o.max_frames);
}
