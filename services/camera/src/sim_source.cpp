// sim:SCENARIO — frames rendered by raf-sim, as fast as possible or paced at
// the scenario's frame rate (--realtime) or a multiple of it (--speed N),
// optionally looping.
//
// As fast as possible, a frame's capture time is the scenario's own time (from
// 0), which is what offline evaluation wants. Paced, the source behaves like a
// live camera: a frame's capture time is the wall-clock instant it is due, and
// a frame the renderer could not produce in time is skipped (a camera does not
// wait for a slow consumer), so a run at speed N takes its duration / N.
// Several simulated cameras of one run are given one epoch (the wall-clock
// instant of the scenario's time 0): each process starting its clock when it
// opens made two cameras stamp the same simulated frame up to 118 ms apart,
// so a part carried past both was seen by one at another instant than its
// stamp said. With the epoch, frame i is due (and stamped) at
// epoch + i / (fps * speed) in every camera; one that opens after the epoch
// skips the frames already due, as a camera started late would miss them.
#include <chrono>
#include <thread>

#include "raf/camera/sources.hpp"

#ifdef RAF_HAVE_SIM
#include "raf/runtime.hpp"
#include "raf/sim/field_sim.hpp"
#endif

namespace raf::camera {

#ifdef RAF_HAVE_SIM

namespace {

class SimSource : public FrameSource {
 public:
  SimSource(std::filesystem::path scenario, SourceOptions options)
      : scenario_path_(std::move(scenario)), options_(options) {}
  std::string describe() const override { return "sim:" + scenario_path_.string(); }

  Status open() override {
    const auto dir = find_config_dir(options_.config_dir);
    auto scenario = sim::Scenario::load(scenario_path_, dir);
    if (!scenario) return scenario.error();
    auto field = load_field(dir / "field.json");
    if (!field) return field.error();
    auto parts = load_parts(dir / "parts.json");
    if (!parts) return parts.error();
    scenario_ = std::move(*scenario);
    renderer_ = std::make_unique<sim::FieldRenderer>(std::move(*field), std::move(*parts));
    next_ = 0;
    restart_clock();
    intrinsics_ = scenario_->intrinsics();
    return Ok{};
  }

  ReadStatus read(Frame& frame, int timeout_ms) override {
    if (!scenario_) {
      error_ = describe() + ": not open";
      return ReadStatus::Failed;
    }
    if (next_ >= scenario_->frame_count()) {
      if (!options_.loop) return ReadStatus::End;
      next_ = 0, ++loops_;
      restart_clock();
    }
    const double speed = pace();
    std::int64_t wall_capture_ns = 0;
    if (speed > 0) {
      const double rate = scenario_->fps() * speed;
      // Skip what is already late: the frame due now is the one to show.
      const auto late = std::chrono::steady_clock::now() - start_;
      next_ = std::max(next_, std::int64_t(std::chrono::duration<double>(late).count() * rate));
      if (next_ >= scenario_->frame_count()) return read(frame, timeout_ms);  // end or loop
      const auto offset = std::chrono::nanoseconds(std::int64_t(double(next_) * 1e9 / rate));
      const auto due = start_ + offset;
      if (due - std::chrono::steady_clock::now() > std::chrono::milliseconds(timeout_ms)) {
        std::this_thread::sleep_for(std::chrono::milliseconds(timeout_ms));
        return ReadStatus::Timeout;
      }
      std::this_thread::sleep_until(due);
      wall_capture_ns = start_wall_ns_ + offset.count();
    }
    sim::SimFrame rendered = renderer_->render(*scenario_, next_);
    frame = Frame{};
    frame.image = std::move(rendered.image);
    frame.frame = next_ + loops_ * scenario_->frame_count();
    const double period_ns = 1e9 / scenario_->fps();
    frame.t_capture_ns =
        speed > 0 ? wall_capture_ns
                  : rendered.truth.t_capture_ns +
                        std::int64_t(double(loops_ * scenario_->frame_count()) * period_ns);
    intrinsics_ = rendered.truth.intrinsics;
    ++next_;
    return ReadStatus::Ok;
  }

  std::optional<Intrinsics> intrinsics() const override { return intrinsics_; }

 private:
  double pace() const {
    return options_.speed > 0 ? options_.speed : (options_.realtime ? 1.0 : 0.0);
  }
  // The steady-clock instant of the scenario's time 0 (of this loop) and the
  // wall-clock one it stands for.
  void restart_clock() {
    const auto now = std::chrono::steady_clock::now();
    const std::int64_t now_wall = wall_ns();
    if (options_.epoch_ns == 0 || pace() <= 0) {
      start_ = now;
      start_wall_ns_ = now_wall;
      return;
    }
    const double loop_ns = double(scenario_->frame_count()) * 1e9 / (scenario_->fps() * pace());
    start_wall_ns_ = options_.epoch_ns + std::int64_t(double(loops_) * loop_ns);
    start_ = now + std::chrono::nanoseconds(start_wall_ns_ - now_wall);
  }

  std::filesystem::path scenario_path_;
  SourceOptions options_;
  std::optional<sim::Scenario> scenario_;
  std::unique_ptr<sim::FieldRenderer> renderer_;
  std::optional<Intrinsics> intrinsics_;
  std::int64_t next_ = 0, loops_ = 0;
  std::chrono::steady_clock::time_point start_;
  std::int64_t start_wall_ns_ = 0;
};

}  // namespace

Result<std::unique_ptr<FrameSource>> make_sim_source(const std::string& scenario,
                                                     const SourceOptions& options) {
  if (scenario.empty()) return make_error("sim: expected sim:SCENARIO_FILE");
  return std::unique_ptr<FrameSource>(new SimSource(scenario, options));
}

#else

Result<std::unique_ptr<FrameSource>> make_sim_source(const std::string&, const SourceOptions&) {
  return make_error("sim: this build has no simulator (raf_sim was not built)");
}

#endif

}  // namespace raf::camera
