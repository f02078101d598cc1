#include "raf/camera/service.hpp"

#include <algorithm>
#include <cmath>

namespace raf::camera {

double TestStampShift::seconds(std::int64_t frame) const {
  return offset_s + (step_at_frame >= 0 && frame >= step_at_frame ? step_s : 0);
}

std::int64_t TestStampShift::ns(std::int64_t frame) const {
  return static_cast<std::int64_t>(std::llround(seconds(frame) * 1e9));
}

void CameraService::CaptureAge::add(std::int64_t age_ns) {
  const double ms = static_cast<double>(age_ns) / 1e6;
  if (last_ms) jitter_ms += (std::abs(ms - *last_ms) - jitter_ms) / 16.0;
  last_ms = ms;
}

CameraService::CameraService(std::unique_ptr<FrameSource> source,
                             std::unique_ptr<CameraPipeline> pipeline, std::string camera_id,
                             const TimeSource& time, TestStampShift shift)
    : source_(std::move(source)),
      pipeline_(std::move(pipeline)),
      camera_id_(std::move(camera_id)),
      time_(time),
      shift_(shift) {}

// Checked again only when the frames' size or the intrinsics change.
Status CameraService::intrinsics_fit(cv::Size size) {
  const auto& k = pipeline_->intrinsics();
  if (size == checked_size_ && image_size(k) == checked_for_) return Ok{};
  if (auto st = k.fits_frames(size.width, size.height); !st) return st;
  checked_size_ = size;
  checked_for_ = image_size(k);
  return Ok{};
}

Result<Step> CameraService::process(Output& out, const Frame& frame) {
  // The simulator knows its own camera; other sources come with intrinsics.
  if (auto k = source_->intrinsics(); k && *k != pipeline_->intrinsics())
    pipeline_->set_intrinsics(*k);
  // Positions from intrinsics of another size would be wrong by hundreds
  // of millimetres with a valid pose: none are published.
  if (auto fits = intrinsics_fit(frame.image.size()); !fits) return fits.error();
  const std::int64_t shift = shift_.ns(frame.frame);
  auto det = pipeline_->process(frame.image, frame.frame, frame.t_capture_ns + shift);
  det.stamp_ns = time_.wall_ns() + shift;  // stamped at the edge, as it goes out
  last_frame_ = frame.frame;
  if (!frame.name.empty()) det.source_name = frame.name;
  age_.add(det.stamp_ns - det.t_capture_ns);
  out.detections(det);
  ++frames_;
  return Step{Step::Kind::Frame, 0, {}};
}

Result<Step> CameraService::step(Output& out, int read_timeout_ms) {
  if (!open_) {
    if (auto opened = source_->open(); !opened) {
      const std::int64_t wait = backoff_ms_;
      emit_status(out, false, opened.error().message, wait);
      backoff_ms_ = std::min<std::int64_t>(backoff_ms_ * 2, 5000);
      return Step{Step::Kind::Retry, wait, opened.error().message};
    }
    open_ = true;
    backoff_ms_ = 100;
    emit_status(out, true, "source open");
  }
  Frame frame;
  Step step{Step::Kind::Nothing, 0, {}};
  switch (source_->read(frame, read_timeout_ms)) {
    case ReadStatus::Ok: {
      auto done = process(out, frame);
      if (!done) {
        emit_status(out, false, done.error().message, 0);
        return done.error();
      }
      step = *done;
      break;
    }
    case ReadStatus::Skipped:
      ++skipped_;
      step.warning = source_->error();
      break;
    case ReadStatus::Failed:
      open_ = false;
      step.warning = source_->error();
      emit_status(out, false, source_->error(), backoff_ms_);
      break;
    case ReadStatus::End:
      emit_status(out, true, "source ended");
      return Step{Step::Kind::Ended, 0, {}};
    case ReadStatus::Timeout:
      break;
  }
  if (time_.mono_ns() >= next_status_mono_ns_) {
    emit_status(out, open_, open_ ? "ok" : source_->error());
    next_status_mono_ns_ = time_.mono_ns() + 1'000'000'000;
  }
  return step;
}

Result<Step> CameraService::step_offline(Output& out) {
  if (!open_) {
    if (auto opened = source_->open(); !opened) return opened.error();
    open_ = true;
  }
  Frame frame;
  switch (source_->read(frame, 100)) {
    case ReadStatus::Ok:
      return process(out, frame);
    case ReadStatus::End:
      return Step{Step::Kind::Ended, 0, {}};
    case ReadStatus::Skipped:
      ++skipped_;
      return Step{Step::Kind::Nothing, 0, source_->error()};
    case ReadStatus::Failed:
      return make_error(source_->error());
    case ReadStatus::Timeout:
      break;
  }
  return Step{Step::Kind::Nothing, 0, {}};
}

void CameraService::emit_status(Output& out, bool ok, const std::string& message,
                                std::optional<std::int64_t> retry_in_ms) {
  proto::CameraStatus st;
  st.seq = ++status_seq_;
  st.stamp_ns = time_.wall_ns() + shift_.ns(last_frame_);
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
  out.status(st);
}

}  // namespace raf::camera
