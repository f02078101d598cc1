// raf-camera: frames in, raf.detections/1 out. Offline (--jsonl) it runs the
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
#include "raf/camera/settings.hpp"
#include "raf/camera/sources.hpp"
#include "raf/notify.hpp"
#include "raf/proto/detections.hpp"
#include "raf/runtime.hpp"
#include "raf/zmq_util.hpp"

namespace {

using namespace raf::camera;

struct Options {
  std::string source;
  std::string intrinsics;
  std::string jsonl;
  std::string pub;
  bool no_smoothing = false;
  bool realtime = false;
  double speed = 0;
  bool loop = false;
  double fps = 30;
  std::int64_t max_frames = -1;
  double test_stamp_offset_s = 0, test_stamp_step_s = 0;
  std::int64_t test_stamp_step_at_frame = -1;
};

// Tests only: every stamp this camera makes moved as by a host clock that is
// off (and steps by NTP at a given frame), so that tests can show that no
// receiver takes a camera's clock for its own.
struct TestStampShift {
  double offset_s = 0, step_s = 0;
  std::int64_t step_at_frame = -1;
  bool active() const { return offset_s != 0 || step_at_frame >= 0; }
  double seconds(std::int64_t frame) const {
    return offset_s + (step_at_frame >= 0 && frame >= step_at_frame ? step_s : 0);
  }
  std::int64_t ns(std::int64_t frame) const {
    return static_cast<std::int64_t>(std::llround(seconds(frame) * 1e9));
  }
};

// The last frame's age at publication in this camera's own clock, and its
// RFC 3550 jitter (for camera.status).
struct CaptureAge {
  std::optional<double> last_ms;
  double jitter_ms = 0;
  void add(std::int64_t age_ns) {
    const double ms = static_cast<double>(age_ns) / 1e6;
    if (last_ms) jitter_ms += (std::abs(ms - *last_ms) - jitter_ms) / 16.0;
    last_ms = ms;
  }
};

bool same_intrinsics(const Intrinsics& a, const Intrinsics& b) {
  return a.image_size == b.image_size && cv::norm(a.camera_matrix, b.camera_matrix) < 1e-9 &&
         a.dist_coeffs.total() == b.dist_coeffs.total() &&
         cv::norm(a.dist_coeffs, b.dist_coeffs) < 1e-12;
}

// The simulator knows its own camera; other sources take --intrinsics.
void adopt_source_intrinsics(const FrameSource& source, CameraPipeline& pipeline) {
  if (auto k = source.intrinsics(); k && !same_intrinsics(*k, pipeline.intrinsics()))
    pipeline.set_intrinsics(*k);
}

class Service {
 public:
  // Whether the pipeline's intrinsics hold for frames of this size (checked
  // again only when the size or the intrinsics change).
  raf::Status intrinsics_fit(cv::Size size) {
    const auto& k = pipeline_->intrinsics();
    if (size == checked_size_ && k.image_size == checked_for_) return raf::Ok{};
    if (auto st = check_frame_size(k, size); !st) return st;
    checked_size_ = size;
    checked_for_ = k.image_size;
    return raf::Ok{};
  }

  Service(Options options, std::unique_ptr<FrameSource> source,
          std::unique_ptr<CameraPipeline> pipeline, std::string camera_id)
      : options_(std::move(options)),
        shift_{options_.test_stamp_offset_s, options_.test_stamp_step_s,
               options_.test_stamp_step_at_frame},
        source_(std::move(source)),
        pipeline_(std::move(pipeline)),
        camera_id_(std::move(camera_id)) {}

  // Offline: every frame of a finite source as one JSON line.
  int run_offline() {
    if (auto err = source_->open(); !err.empty()) {
      std::cerr << err << "\n";
      return 1;
    }
    std::ofstream file;
    if (options_.jsonl != "-") {
      file.open(options_.jsonl);
      if (!file) {
        std::cerr << options_.jsonl << ": cannot write\n";
        return 1;
      }
    }
    std::ostream& out = options_.jsonl == "-" ? std::cout : file;
    Frame frame;
    for (std::int64_t n = 0; !raf::shutdown_requested() && n != options_.max_frames;) {
      const ReadStatus status = source_->read(frame, 100);
      if (status == ReadStatus::End) break;
      if (status == ReadStatus::Timeout) continue;
      if (status == ReadStatus::Skipped) {
        std::cerr << "error: " << source_->error() << "\n";
        continue;
      }
      if (status == ReadStatus::Failed) {
        std::cerr << "error: " << source_->error() << "\n";
        return 1;
      }
      adopt_source_intrinsics(*source_, *pipeline_);
      if (auto fits = intrinsics_fit(frame.image.size()); !fits) {
        std::cerr << "error: " << fits.error().message << "\n";
        return 1;
      }
      auto det = process(frame);
      out << raf::proto::to_json_doc(det).dump() << "\n";
      out.flush();
      ++n;
    }
    return 0;
  }

  int run_live(zmq::socket_t& pub) {
    std::int64_t backoff_ms = 100;
    bool open = false;
    auto next_status = std::chrono::steady_clock::now();
    Frame frame;
    for (std::int64_t n = 0; !raf::shutdown_requested() && n != options_.max_frames;) {
      raf::notify::watchdog();
      if (!open) {
        const std::string err = source_->open();
        if (err.empty()) {
          open = true;
          backoff_ms = 100;
          spdlog::info("source {} open", source_->describe());
          publish_status(pub, true, "source open");
        } else {
          spdlog::warn("{} (retry in {} ms)", err, backoff_ms);
          publish_status(pub, false, err, backoff_ms);
          sleep_ms(backoff_ms);
          backoff_ms = std::min<std::int64_t>(backoff_ms * 2, 5000);
          continue;
        }
      }
      const ReadStatus status = source_->read(frame, 100);
      if (status == ReadStatus::Ok) {
        adopt_source_intrinsics(*source_, *pipeline_);
        if (auto fits = intrinsics_fit(frame.image.size()); !fits) {
          // Positions from intrinsics of another size would be wrong by
          // hundreds of millimetres with a valid pose: publish none.
          spdlog::error("{}", fits.error().message);
          publish_status(pub, false, fits.error().message, 0);
          return 1;
        }
        auto det = process(frame);
        age_.add(det.stamp_ns - det.t_capture_ns);
        raf::send_topic_message(pub, raf::proto::Detections::kTopic, raf::proto::encode(det));
        ++frames_, ++n;
      } else if (status == ReadStatus::Skipped) {
        ++skipped_;
        spdlog::warn("{}", source_->error());
      } else if (status == ReadStatus::Failed) {
        open = false;
        spdlog::warn("{}", source_->error());
        publish_status(pub, false, source_->error(), backoff_ms);
      } else if (status == ReadStatus::End) {
        spdlog::info("source {} ended after {} frames", source_->describe(), frames_);
        publish_status(pub, true, "source ended");
        break;
      }
      if (std::chrono::steady_clock::now() >= next_status) {
        publish_status(pub, open, open ? "ok" : source_->error());
        next_status = std::chrono::steady_clock::now() + std::chrono::seconds(1);
      }
    }
    return 0;
  }

 private:
  raf::proto::Detections process(const Frame& frame) {
    const std::int64_t shift = shift_.ns(frame.frame);
    auto det = pipeline_->process(frame.image, frame.frame, frame.t_capture_ns + shift);
    det.stamp_ns = raf::wall_ns() + shift;  // stamped at the edge, as it goes out
    last_frame_ = frame.frame;
    if (!frame.name.empty()) det.source_name = frame.name;
    return det;
  }

  void publish_status(zmq::socket_t& pub, bool ok, const std::string& message,
                      std::optional<std::int64_t> retry_in_ms = std::nullopt) {
    raf::proto::CameraStatus st;
    st.seq = ++status_seq_;
    st.stamp_ns = raf::wall_ns() + shift_.ns(last_frame_);
    st.camera_id = camera_id_;
    st.source = source_->describe();
    st.ok = ok;
    st.message = message;
    st.frames = frames_;
    st.dropped = std::max(skipped_, source_->dropped());
    if (!ok) st.retry_in_ms = retry_in_ms;
    st.capture_age_ms = age_.last_ms;
    if (age_.last_ms) st.capture_jitter_ms = age_.jitter_ms;
    if (shift_.active()) st.test_stamp_offset_s = shift_.seconds(last_frame_);
    raf::send_topic_message(pub, raf::proto::CameraStatus::kTopic, raf::proto::encode(st));
    raf::notify::status(st.source + ": " + message + ", " + std::to_string(frames_) + " frames");
  }

  static void sleep_ms(std::int64_t ms) {
    const auto until = std::chrono::steady_clock::now() + std::chrono::milliseconds(ms);
    while (!raf::shutdown_requested() && std::chrono::steady_clock::now() < until) {
      raf::notify::watchdog();  // a retry waits up to 5 s: as long as the watchdog
      std::this_thread::sleep_for(std::chrono::milliseconds(std::min<std::int64_t>(ms, 50)));
    }
  }

  Options options_;
  TestStampShift shift_;
  CaptureAge age_;
  std::int64_t last_frame_ = 0;
  std::unique_ptr<FrameSource> source_;
  std::unique_ptr<CameraPipeline> pipeline_;
  cv::Size checked_size_, checked_for_;
  std::string camera_id_;
  std::int64_t frames_ = 0, skipped_ = 0;
  std::uint64_t status_seq_ = 0;
};

// A frame may take longer than a second (an 8 MP simulator render, a
// blocking device read): once a stop is requested the process gets 800 ms
// to finish cleanly, then exits anyway (sockets have linger 0).
void stop_within_a_second() {
  std::thread([] {
    while (!raf::shutdown_requested()) std::this_thread::sleep_for(std::chrono::milliseconds(50));
    raf::notify::stopping("stopping");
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
  app.add_flag("--loop", o.loop, "images, video, sim: start again at the end");
  app.add_option("--fps", o.fps, "images: frame rate for capture times without timestamps.txt")
      ->check(CLI::PositiveNumber);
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

  Intrinsics intrinsics;
  if (!o.intrinsics.empty()) {
    auto k = load_intrinsics(o.intrinsics);
    if (!k) {
      std::cerr << k.error().message << "\n";
      return 1;
    }
    intrinsics = *k;
  } else if (o.source.rfind("sim:", 0) != 0) {
    std::cerr << "--intrinsics FILE is required for source " << o.source << "\n";
    return 2;
  }
  SourceOptions so{o.fps, o.realtime, o.speed, o.loop, common.config_dir};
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
  Service service(o, std::move(*source), std::move(*pipeline), camera_id);
  if (!o.jsonl.empty()) return service.run_offline();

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
  return service.run_live(pub);
}
