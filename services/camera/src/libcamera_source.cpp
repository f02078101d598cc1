// libcamera:[ID][,WxH] — a camera through libcamera (the Raspberry Pi's
// camera stack), written against libcamera 0.0.3 (Debian 12). The frames
// are taken as YUV420 when the camera allows it: the Y plane is the grey
// image the detector works on, with no conversion at all. A UVC webcam
// (YUYV) gives its Y bytes; MJPEG is refused (no decoder here).
//
// A size asked for explicitly is a contract: when the camera cannot give
// exactly that size (libcamera's validate() adjusts it), open() refuses and
// names the size it offers, rather than measuring on frames of another
// size than the intrinsics were calibrated at. Without a size, the camera's
// default is used and logged.
//
// Frame numbers are the sensor's sequence numbers (FrameMetadata::sequence,
// continued across reopen), so a frame libcamera dropped shows as a gap.
#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <vector>

#include "raf/camera/parse.hpp"
#include "raf/camera/sources.hpp"
#include "raf/runtime.hpp"

#ifdef RAF_HAVE_LIBCAMERA
#include <sys/mman.h>

#include <libcamera/libcamera.h>
#include <condition_variable>
#include <cstring>
#include <deque>
#include <map>
#include <mutex>
#endif

namespace raf::camera {

#ifdef RAF_HAVE_LIBCAMERA

namespace {

namespace lc = libcamera;

// "id (model), id (model)" or "none": an error names what does exist.
std::string list_cameras(const lc::CameraManager& manager) {
  std::string text;
  for (const auto& camera : manager.cameras()) {
    if (!text.empty()) text += ", ";
    text += "'" + camera->id() + "'";
    if (auto model = camera->properties().get(lc::properties::Model)) text += " (" + *model + ")";
  }
  return text.empty() ? "none" : text;
}

bool is_grey_plane_format(const lc::PixelFormat& f) {
  return f == lc::formats::YUV420 || f == lc::formats::YVU420 || f == lc::formats::NV12 ||
         f == lc::formats::NV21 || f == lc::formats::R8;
}

// In order of preference: a grey plane needs no conversion at all.
const std::vector<lc::PixelFormat>& supported_formats() {
  static const std::vector<lc::PixelFormat> formats = {
      lc::formats::YUV420, lc::formats::NV12,   lc::formats::YVU420,
      lc::formats::NV21,   lc::formats::R8,     lc::formats::YUYV,
      lc::formats::RGB888, lc::formats::BGR888, lc::formats::XRGB8888};
  return formats;
}

bool is_supported(const lc::PixelFormat& f) {
  const auto& formats = supported_formats();
  return std::find(formats.begin(), formats.end(), f) != formats.end();
}

// The first format of ours the stream offers (YUV420 if it lists none:
// validate() then says what it can do).
lc::PixelFormat preferred_format(const lc::StreamConfiguration& stream) {
  const auto offered = stream.formats().pixelformats();
  for (const auto& f : supported_formats())
    if (std::find(offered.begin(), offered.end(), f) != offered.end()) return f;
  return lc::formats::YUV420;
}

class LibcameraSource : public FrameSource {
 public:
  LibcameraSource(std::string id, cv::Size size) : id_(std::move(id)), size_(size) {}
  ~LibcameraSource() override {
    close();
    if (manager_) manager_->stop();
  }
  std::string describe() const override {
    return id_.empty() ? "libcamera (first camera)" : "libcamera:" + id_;
  }

  Status open() override {
    close();
    if (!manager_) {
      // One camera manager per process (libcamera's rule); it lives as long
      // as the source, so that a camera plugged in later is seen on reopen.
      auto manager = std::make_unique<lc::CameraManager>();
      if (const int r = manager->start(); r < 0)
        return make_error(describe() + ": camera manager does not start: " + std::strerror(-r),
                          ErrorCode::Unavailable);
      manager_ = std::move(manager);
    }
    if (auto err = select_camera(); !err.empty()) return make_error(err, ErrorCode::Unavailable);
    if (camera_->acquire() < 0) {
      camera_.reset();
      return make_error(describe() + ": camera " + camera_id_ + " is busy (another process has it)",
                        ErrorCode::Unavailable);
    }
    acquired_ = true;
    if (auto err = configure(); !err.empty())
      return make_error(fail_open(err), ErrorCode::Unavailable);
    if (auto err = start(); !err.empty()) return make_error(fail_open(err), ErrorCode::Unavailable);
    last_frame_ns_ = raf::mono_ns();
    return Ok{};
  }

  ReadStatus read(Frame& frame, int timeout_ms) override {
    if (!running_) {
      error_ = describe() + ": not open";
      return ReadStatus::Failed;
    }
    bool disconnected = false;
    lc::Request* request = wait_completed(timeout_ms, disconnected);
    if (disconnected) {
      error_ = describe() + ": camera " + camera_id_ + " disconnected";
      return ReadStatus::Failed;
    }
    if (!request) {
      if (raf::mono_ns() - last_frame_ns_ > kGoneAfterNs) {
        error_ = describe() + ": no frame for " + std::to_string(kGoneAfterNs / 1000000) + " ms";
        return ReadStatus::Failed;
      }
      return ReadStatus::Timeout;
    }
    last_frame_ns_ = raf::mono_ns();
    const ReadStatus status = convert(*request, frame);
    request->reuse(lc::Request::ReuseBuffers);
    camera_->queueRequest(request);
    return status;
  }

 private:
  static constexpr std::int64_t kGoneAfterNs = 3'000'000'000;

  std::string select_camera() {
    const auto cameras = manager_->cameras();
    if (id_.empty()) {
      if (cameras.empty()) return describe() + ": no camera found (cameras: none)";
      camera_ = cameras.front();
    } else {
      camera_ = manager_->get(id_);
      // A small number is an index into the list, for the command line.
      if (const auto index = parse_int(id_, 0, 99);
          !camera_ && index && std::size_t(*index) < cameras.size())
        camera_ = cameras[std::size_t(*index)];
      if (!camera_)
        return describe() + ": camera '" + id_ +
               "' not found (cameras: " + list_cameras(*manager_) + ")";
    }
    camera_id_ = camera_->id();
    return "";
  }

  std::string configure() {
    config_ = camera_->generateConfiguration({lc::StreamRole::VideoRecording});
    if (!config_ || config_->empty()) return describe() + ": no stream configuration";
    lc::StreamConfiguration& stream = config_->at(0);
    stream.pixelFormat = preferred_format(stream);
    const lc::Size asked(static_cast<unsigned>(size_.width), static_cast<unsigned>(size_.height));
    if (size_.area() > 0) stream.size = asked;
    const auto validity = config_->validate();
    if (validity == lc::CameraConfiguration::Invalid)
      return describe() + ": configuration " + stream.toString() + " is invalid";
    if (size_.area() > 0 && stream.size != asked)
      return describe() + ": camera " + camera_id_ + " cannot give " + asked.toString() +
             " (it offers " + stream.size.toString() + "; ask for that size)";
    if (!is_supported(stream.pixelFormat))
      return describe() + ": pixel format " + stream.pixelFormat.toString() +
             " not supported (YUV420, NV12, YVU420, NV21, R8, YUYV, RGB888, BGR888, XRGB8888)";
    if (validity == lc::CameraConfiguration::Adjusted)
      spdlog::warn("{}: libcamera adjusted the configuration to {}", describe(), stream.toString());
    spdlog::info("{}: camera {} streams {}", describe(), camera_id_, stream.toString());
    if (camera_->configure(config_.get()) < 0)
      return describe() + ": cannot configure " + stream.toString();
    format_ = stream.pixelFormat;
    width_ = int(stream.size.width), height_ = int(stream.size.height);
    stride_ = stream.stride;
    stream_ = stream.stream();
    return "";
  }

  std::string start() {
    allocator_ = std::make_unique<lc::FrameBufferAllocator>(camera_);
    if (allocator_->allocate(stream_) < 0) return describe() + ": cannot allocate buffers";
    for (const auto& buffer : allocator_->buffers(stream_)) {
      const lc::FrameBuffer::Plane& plane = buffer->planes().front();
      const std::size_t length = std::size_t(plane.offset) + plane.length;
      void* base = mmap(nullptr, length, PROT_READ, MAP_SHARED, plane.fd.get(), 0);
      if (base == MAP_FAILED) return describe() + ": cannot map a buffer";
      maps_.push_back({base, length});
      planes_[buffer.get()] = static_cast<const std::uint8_t*>(base) + plane.offset;
      std::unique_ptr<lc::Request> request = camera_->createRequest();
      if (!request || request->addBuffer(stream_, buffer.get()) < 0)
        return describe() + ": cannot create a request";
      requests_.push_back(std::move(request));
    }
    camera_->requestCompleted.connect(this, &LibcameraSource::completed);
    camera_->disconnected.connect(this, &LibcameraSource::gone);
    if (camera_->start() < 0) return describe() + ": cannot start";
    running_ = true;
    for (auto& request : requests_)
      if (camera_->queueRequest(request.get()) < 0) return describe() + ": cannot queue a request";
    return "";
  }

  // libcamera's own thread calls these two.
  void completed(lc::Request* request) {
    if (request->status() == lc::Request::RequestCancelled) return;
    std::lock_guard lock(mutex_);
    done_.push_back(request);
    ready_.notify_one();
  }
  void gone() {
    std::lock_guard lock(mutex_);
    disconnected_ = true;
    ready_.notify_one();
  }

  lc::Request* wait_completed(int timeout_ms, bool& disconnected) {
    std::unique_lock lock(mutex_);
    ready_.wait_for(lock, std::chrono::milliseconds(timeout_ms),
                    [this] { return !done_.empty() || disconnected_; });
    disconnected = disconnected_;
    if (done_.empty()) return nullptr;
    lc::Request* request = done_.front();
    done_.pop_front();
    return request;
  }

  ReadStatus convert(const lc::Request& request, Frame& frame) {
    lc::FrameBuffer* buffer = request.findBuffer(stream_);
    const lc::FrameMetadata& meta = buffer->metadata();
    const std::int64_t number = frame_number(meta.sequence);
    if (meta.status != lc::FrameMetadata::FrameSuccess) {
      ++dropped_;
      error_ = describe() + ": frame " + std::to_string(meta.sequence) + " dropped (incomplete)";
      return ReadStatus::Skipped;
    }
    auto* data = const_cast<std::uint8_t*>(planes_.at(buffer));
    frame = Frame{};
    if (is_grey_plane_format(format_)) {
      cv::Mat(height_, width_, CV_8UC1, data, stride_).copyTo(frame.image);
    } else if (format_ == lc::formats::YUYV) {  // Y U Y V: Y is every other byte
      cv::extractChannel(cv::Mat(height_, width_, CV_8UC2, data, stride_), frame.image, 0);
    } else if (format_ == lc::formats::XRGB8888) {
      cv::cvtColor(cv::Mat(height_, width_, CV_8UC4, data, stride_), frame.image,
                   cv::COLOR_BGRA2BGR);
    } else if (format_ == lc::formats::BGR888) {  // memory order R, G, B
      cv::cvtColor(cv::Mat(height_, width_, CV_8UC3, data, stride_), frame.image,
                   cv::COLOR_RGB2BGR);
    } else {  // RGB888: memory order B, G, R, OpenCV's own
      cv::Mat(height_, width_, CV_8UC3, data, stride_).copyTo(frame.image);
    }
    frame.frame = number;
    // The sensor's stamp is on the monotonic clock; capture times are wall clock.
    const auto age_ns = raf::mono_ns() - std::int64_t(meta.timestamp);
    frame.t_capture_ns = raf::wall_ns() - (age_ns >= 0 && meta.timestamp > 0 ? age_ns : 0);
    return ReadStatus::Ok;
  }

  // The sensor's sequence, counted on from the frames before a reopen (the
  // sequence starts again with the camera); frames never delivered are
  // counted as dropped.
  std::int64_t frame_number(unsigned sequence) {
    if (!first_sequence_) first_sequence_ = sequence, base_ = next_number_;
    const std::int64_t number = base_ + std::int64_t(std::uint32_t(sequence - *first_sequence_));
    if (number > next_number_) dropped_ += number - next_number_;
    next_number_ = std::max(next_number_, number + 1);
    return number;
  }

  std::string fail_open(const std::string& message) {
    close();
    return message;
  }

  void close() {
    if (camera_) {
      if (running_) camera_->stop();
      camera_->requestCompleted.disconnect(this);
      camera_->disconnected.disconnect(this);
    }
    running_ = false;
    first_sequence_.reset();
    requests_.clear();
    for (const auto& [base, length] : maps_) munmap(base, length);
    maps_.clear();
    planes_.clear();
    allocator_.reset();
    config_.reset();
    if (camera_ && acquired_) camera_->release();
    acquired_ = false;
    camera_.reset();
    std::lock_guard lock(mutex_);
    done_.clear();
    disconnected_ = false;
  }

  std::string id_;
  cv::Size size_;
  std::unique_ptr<lc::CameraManager> manager_;
  std::shared_ptr<lc::Camera> camera_;
  std::string camera_id_;
  bool acquired_ = false, running_ = false;
  std::unique_ptr<lc::CameraConfiguration> config_;
  std::unique_ptr<lc::FrameBufferAllocator> allocator_;
  lc::Stream* stream_ = nullptr;
  lc::PixelFormat format_;
  int width_ = 0, height_ = 0;
  unsigned stride_ = 0;
  std::vector<std::unique_ptr<lc::Request>> requests_;
  std::vector<std::pair<void*, std::size_t>> maps_;
  std::map<const lc::FrameBuffer*, const std::uint8_t*> planes_;
  std::mutex mutex_;
  std::condition_variable ready_;
  std::deque<lc::Request*> done_;
  bool disconnected_ = false;
  std::optional<unsigned> first_sequence_;
  std::int64_t base_ = 0, next_number_ = 0;
  std::int64_t last_frame_ns_ = 0;
};

}  // namespace

#else

namespace {
class NoLibcameraSource : public FrameSource {
 public:
  std::string describe() const override { return "libcamera"; }
  Status open() override {
    return make_error(
        "libcamera: this build has no libcamera support (pkg-config libcamera not found at "
        "build time; gst:libcamerasrc ! ... ! appsink is the alternative)",
        ErrorCode::Config);
  }
  ReadStatus read(Frame&, int) override { return ReadStatus::Failed; }
};
}  // namespace

#endif

Result<std::unique_ptr<FrameSource>> make_libcamera_source(const std::string& target) {
  constexpr int kMaxSide = 16384;  // above any sensor; far from int overflow
  // ID[,WxH]: camera ids contain '/', '@' and ':' (e.g.
  // /base/soc/i2c0mux/i2c@1/imx219@10), never ','.
  std::string id = target;
  cv::Size size;
  if (const auto comma = target.find(','); comma != std::string::npos) {
    id = target.substr(0, comma);
    const auto parsed = parse_size(std::string_view(target).substr(comma + 1), 1, kMaxSide);
    if (!parsed)
      return make_error("source 'libcamera:" + target +
                        "': expected libcamera:[ID][,WIDTHxHEIGHT] with 1 to " +
                        std::to_string(kMaxSide) + " pixels a side");
    size = *parsed;
  }
#ifdef RAF_HAVE_LIBCAMERA
  return std::unique_ptr<FrameSource>(new LibcameraSource(id, size));
#else
  (void)size;
  return std::unique_ptr<FrameSource>(new NoLibcameraSource());
#endif
}

}  // namespace raf::camera
