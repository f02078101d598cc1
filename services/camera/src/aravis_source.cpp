// aravis:NAME — a GigE Vision or USB3 Vision camera through Aravis 0.8.
#include <chrono>
#include <opencv2/imgproc.hpp>

#include "raf/camera/sources.hpp"
#include "raf/time_source.hpp"

#ifdef RAF_HAVE_ARAVIS
#include <arv.h>
#endif

namespace raf::camera {

#ifdef RAF_HAVE_ARAVIS

namespace {

std::string take_error(GError*& error) {
  std::string message = error ? error->message : "unknown error";
  g_clear_error(&error);
  return message;
}

const char* status_name(ArvBufferStatus status) {
  switch (status) {
    case ARV_BUFFER_STATUS_SUCCESS:
      return "success";
    case ARV_BUFFER_STATUS_CLEARED:
      return "cleared";
    case ARV_BUFFER_STATUS_TIMEOUT:
      return "timeout (packets missing at the deadline)";
    case ARV_BUFFER_STATUS_MISSING_PACKETS:
      return "missing packets";
    case ARV_BUFFER_STATUS_WRONG_PACKET_ID:
      return "wrong packet id";
    case ARV_BUFFER_STATUS_SIZE_MISMATCH:
      return "size mismatch";
    case ARV_BUFFER_STATUS_FILLING:
      return "filling";
    case ARV_BUFFER_STATUS_ABORTED:
      return "aborted";
    default:
      return "unknown";
  }
}

class AravisSource : public FrameSource {
 public:
  explicit AravisSource(std::string name) : name_(std::move(name)) {}
  ~AravisSource() override { close(); }
  std::string describe() const override { return "aravis:" + name_; }

  Status open() override {
    close();
    GError* error = nullptr;
    camera_ = arv_camera_new(name_.empty() ? nullptr : name_.c_str(), &error);
    if (!camera_) return make_error(describe() + ": " + take_error(error), ErrorCode::Unavailable);
    arv_camera_set_acquisition_mode(camera_, ARV_ACQUISITION_MODE_CONTINUOUS, &error);
    if (error) return make_error(fail_open(error), ErrorCode::Unavailable);
    const guint payload = arv_camera_get_payload(camera_, &error);
    if (error) return make_error(fail_open(error), ErrorCode::Unavailable);
    stream_ = arv_camera_create_stream(camera_, nullptr, nullptr, &error);
    if (!stream_) return make_error(fail_open(error), ErrorCode::Unavailable);
    // A few buffers in flight: one being filled while we process another.
    for (int i = 0; i < 6; ++i) arv_stream_push_buffer(stream_, arv_buffer_new(payload, nullptr));
    arv_camera_start_acquisition(camera_, &error);
    if (error) return make_error(fail_open(error), ErrorCode::Unavailable);
    last_frame_ns_ = system_time().mono_ns();
    return Ok{};
  }

  ReadStatus read(Frame& frame, int timeout_ms) override {
    if (!stream_) {
      error_ = describe() + ": not open";
      return ReadStatus::Failed;
    }
    ArvBuffer* buffer = arv_stream_timeout_pop_buffer(stream_, guint64(timeout_ms) * 1000);
    if (!buffer) {
      // No buffer at all for a long time: the camera is gone (or unplugged).
      if (system_time().mono_ns() - last_frame_ns_ > kGoneAfterNs) {
        error_ = describe() + ": no buffer for " + std::to_string(kGoneAfterNs / 1000000) + " ms";
        return ReadStatus::Failed;
      }
      return ReadStatus::Timeout;
    }
    last_frame_ns_ = system_time().mono_ns();
    const ReadStatus status = convert(buffer, frame);
    arv_stream_push_buffer(stream_, buffer);
    return status;
  }

 private:
  static constexpr std::int64_t kGoneAfterNs = 3'000'000'000;

  std::string fail_open(GError*& error) {
    std::string message = describe() + ": " + take_error(error);
    close();
    return message;
  }

  ReadStatus convert(ArvBuffer* buffer, Frame& frame) {
    const ArvBufferStatus status = arv_buffer_get_status(buffer);
    if (status != ARV_BUFFER_STATUS_SUCCESS) {
      ++dropped_;
      error_ = describe() + ": incomplete frame " +
               std::to_string(arv_buffer_get_frame_id(buffer)) + " dropped (" +
               status_name(status) + ")";
      return ReadStatus::Skipped;
    }
    const int w = arv_buffer_get_image_width(buffer), h = arv_buffer_get_image_height(buffer);
    const ArvPixelFormat format = arv_buffer_get_image_pixel_format(buffer);
    size_t size = 0;
    const void* data = arv_buffer_get_image_data(buffer, &size);
    int code = -1;  // cvtColor code, -1: already gray
    if (format == ARV_PIXEL_FORMAT_BAYER_RG_8)
      code = cv::COLOR_BayerBG2BGR;
    else if (format == ARV_PIXEL_FORMAT_BAYER_GR_8)
      code = cv::COLOR_BayerGB2BGR;
    else if (format == ARV_PIXEL_FORMAT_BAYER_BG_8)
      code = cv::COLOR_BayerRG2BGR;
    else if (format == ARV_PIXEL_FORMAT_BAYER_GB_8)
      code = cv::COLOR_BayerGR2BGR;
    else if (format != ARV_PIXEL_FORMAT_MONO_8) {
      ++dropped_;
      error_ = describe() + ": unsupported pixel format 0x" + to_hex(format);
      return ReadStatus::Skipped;
    }
    if (!data || w <= 0 || h <= 0 || size < size_t(w) * size_t(h)) {
      ++dropped_;
      error_ = describe() + ": frame smaller than its " + std::to_string(w) + "x" +
               std::to_string(h) + " header";
      return ReadStatus::Skipped;
    }
    const cv::Mat view(h, w, CV_8UC1, const_cast<void*>(data));
    frame = Frame{};
    if (code < 0)
      view.copyTo(frame.image);
    else
      cv::cvtColor(view, frame.image, code);
    frame.frame = count_++;
    const guint64 system_ns = arv_buffer_get_system_timestamp(buffer);
    frame.t_capture_ns = system_ns > 0 ? std::int64_t(system_ns) : system_time().wall_ns();
    return ReadStatus::Ok;
  }

  static std::string to_hex(ArvPixelFormat f) {
    char text[16];
    std::snprintf(text, sizeof text, "%08x", unsigned(f));
    return text;
  }

  void close() {
    if (camera_ && stream_) {
      GError* error = nullptr;
      arv_camera_stop_acquisition(camera_, &error);
      g_clear_error(&error);
    }
    if (stream_) g_object_unref(stream_);
    if (camera_) g_object_unref(camera_);
    stream_ = nullptr;
    camera_ = nullptr;
  }

  std::string name_;
  ArvCamera* camera_ = nullptr;
  ArvStream* stream_ = nullptr;
  std::int64_t count_ = 0;
  std::int64_t last_frame_ns_ = 0;
};

}  // namespace

std::unique_ptr<FrameSource> make_aravis_source(const std::string& name) {
  return std::make_unique<AravisSource>(name);
}

#else

namespace {
class NoAravisSource : public FrameSource {
 public:
  std::string describe() const override { return "aravis"; }
  Status open() override {
    return make_error("aravis: this build has no Aravis support", ErrorCode::Config);
  }
  ReadStatus read(Frame&, int) override { return ReadStatus::Failed; }
};
}  // namespace

std::unique_ptr<FrameSource> make_aravis_source(const std::string&) {
  return std::make_unique<NoAravisSource>();
}

#endif

}  // namespace raf::camera
