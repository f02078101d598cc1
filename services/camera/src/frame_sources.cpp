#include <chrono>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>
#include <thread>

#include "raf/camera/image_files.hpp"
#include "raf/camera/sources.hpp"

namespace raf::camera {

namespace {

std::int64_t now_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

// images:DIR — files in name order; capture times from DIR/timestamps.txt or
// frame / fps. A bad file is Skipped with an error naming it.
class ImageFolderSource : public FrameSource {
 public:
  ImageFolderSource(std::filesystem::path dir, SourceOptions options)
      : dir_(std::move(dir)), options_(options) {}
  std::string describe() const override { return "images:" + dir_.string(); }

  Status open() override {
    auto files = list_images(dir_);
    if (!files) return files.error();
    auto stamps = load_timestamps(dir_);
    if (!stamps) return stamps.error();
    files_ = std::move(*files);
    stamps_ = std::move(*stamps);
    next_ = 0;
    return Ok{};
  }

  ReadStatus read(Frame& frame, int /*timeout_ms*/) override {
    if (next_ >= files_.size()) {
      if (!options_.loop || files_.empty()) return ReadStatus::End;
      next_ = 0;
      ++loops_;
    }
    const std::size_t index = next_++;
    const auto& file = files_[index];
    frame = Frame{};
    frame.frame = static_cast<std::int64_t>(index + loops_ * files_.size());
    frame.name = file.filename().string();
    auto stamp = stamps_.find(frame.name);
    frame.t_capture_ns = stamp != stamps_.end()
                             ? stamp->second
                             : static_cast<std::int64_t>(double(frame.frame) * 1e9 / options_.fps);
    auto image = read_image(file, cv::IMREAD_UNCHANGED);
    if (!image) {
      error_ = image.error().message;
      ++dropped_;
      return ReadStatus::Skipped;
    }
    frame.image = std::move(*image);
    return ReadStatus::Ok;
  }

 private:
  std::filesystem::path dir_;
  SourceOptions options_;
  std::vector<std::filesystem::path> files_;
  std::map<std::string, std::int64_t> stamps_;
  std::size_t next_ = 0;
  std::size_t loops_ = 0;
};

// video:FILE, v4l2:/dev/videoN and gst:PIPELINE through cv::VideoCapture.
class CaptureSource : public FrameSource {
 public:
  CaptureSource(std::string kind, std::string target, SourceOptions options)
      : kind_(std::move(kind)), target_(std::move(target)), options_(options) {}
  std::string describe() const override { return kind_ + ":" + target_; }

  Status open() override {
    const int api = kind_ == "v4l2"  ? cv::CAP_V4L2
                    : kind_ == "gst" ? cv::CAP_GSTREAMER
                                     : cv::CAP_ANY;
    try {
      capture_.release();
      if (!capture_.open(target_, api))
        return make_error(describe() + ": cannot open", ErrorCode::Unavailable);
    } catch (const cv::Exception& e) {
      return make_error(describe() + ": " + e.what(), ErrorCode::Unavailable);
    }
    start_ns_ = now_ns();
    return Ok{};
  }

  ReadStatus read(Frame& frame, int /*timeout_ms*/) override {
    frame = Frame{};
    if (!capture_.isOpened()) {
      error_ = describe() + ": not open";
      return ReadStatus::Failed;
    }
    if (!capture_.read(frame.image) || frame.image.empty()) {
      if (kind_ == "video" && options_.loop && capture_.set(cv::CAP_PROP_POS_FRAMES, 0) &&
          capture_.read(frame.image) && !frame.image.empty()) {
        ++loops_;
      } else if (kind_ == "video") {
        return ReadStatus::End;
      } else {
        error_ = describe() + ": no frame (device gone?)";
        return ReadStatus::Failed;
      }
    }
    frame.frame = count_++;
    if (kind_ == "video") {
      // Files carry their own time base: position in the stream.
      frame.t_capture_ns =
          static_cast<std::int64_t>(double(frame.frame) * 1e9 / (fps() > 0 ? fps() : options_.fps));
    } else {
      frame.t_capture_ns = now_ns();
    }
    return ReadStatus::Ok;
  }

 private:
  double fps() { return capture_.get(cv::CAP_PROP_FPS); }
  std::string kind_, target_;
  SourceOptions options_;
  cv::VideoCapture capture_;
  std::int64_t count_ = 0, loops_ = 0, start_ns_ = 0;
};

}  // namespace

Result<std::unique_ptr<FrameSource>> make_source(const std::string& spec,
                                                 const SourceOptions& options) {
  const auto colon = spec.find(':');
  if (colon == std::string::npos)
    return make_error(
        "source '" + spec +
        "': expected KIND:TARGET with KIND images, video, sim, v4l2, gst, aravis or libcamera");
  const std::string kind = spec.substr(0, colon), target = spec.substr(colon + 1);
  if (kind == "images") return std::unique_ptr<FrameSource>(new ImageFolderSource(target, options));
  if (kind == "video" || kind == "v4l2" || kind == "gst") {
    if (target.empty()) return make_error("source '" + spec + "': empty target");
    return std::unique_ptr<FrameSource>(new CaptureSource(kind, target, options));
  }
  if (kind == "aravis") return make_aravis_source(target);
  if (kind == "sim") return make_sim_source(target, options);
  if (kind == "libcamera") return make_libcamera_source(target);
  return make_error("source '" + spec + "': unknown kind '" + kind +
                    "' (images, video, sim, v4l2, gst, aravis, libcamera)");
}

}  // namespace raf::camera
