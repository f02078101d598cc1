#include "raf/mechatag/grabber.hpp"

#include <algorithm>
#include <atomic>
#include <filesystem>
#include <mutex>
#include <opencv2/imgcodecs.hpp>

#include "raf/sim/plate.hpp"

#ifdef RAF_MECHATAG_HAVE_CAMERA_IO
#include "raf/camera/sources.hpp"
#endif

namespace raf::mechatag {

namespace {

class SimGrabber : public FrameGrabber {
 public:
  SimGrabber(sim::PlateGeometry g, sim::PlateCase c, sim::PlateCamera cam, double wd)
      : geometry_(std::move(g)), case_(c), camera_(cam), sweep_(sim::paper_sweep(wd)) {}
  std::string describe() const override { return "sim:" + case_.name(); }
  Result<cv::Mat> grab() override {
    std::size_t i;
    {
      std::lock_guard lock(mutex_);
      i = next_++ % sweep_.size();
    }
    sim::RenderOptions o{4, 1.5, 0.02, 1000 + i};
    auto plate = sim::render_plate(geometry_, case_, camera_, sweep_[i].pose, o, &cancelled_);
    if (cancelled_) return make_error("sim: cancelled (the service is stopping)");
    return plate.image;
  }
  void cancel() override { cancelled_ = true; }
  std::optional<Intrinsics> intrinsics() const override { return intrinsics_from(camera_.K()); }

 private:
  sim::PlateGeometry geometry_;
  sim::PlateCase case_;
  sim::PlateCamera camera_;
  std::vector<sim::SweepPoint> sweep_;
  std::mutex mutex_;
  std::size_t next_ = 0;
  std::atomic<bool> cancelled_{false};
};

class FilesGrabber : public FrameGrabber {
 public:
  FilesGrabber(std::string dir, std::vector<std::filesystem::path> files)
      : dir_(std::move(dir)), files_(std::move(files)) {}
  std::string describe() const override { return "files:" + dir_; }
  Result<cv::Mat> grab() override {
    const auto& f = files_[next_++ % files_.size()];
    cv::Mat img = cv::imread(f.string(), cv::IMREAD_GRAYSCALE);
    if (img.empty()) return make_error(f.string() + ": not a readable image");
    return img;
  }

 private:
  std::string dir_;
  std::vector<std::filesystem::path> files_;
  std::size_t next_ = 0;
};

#ifdef RAF_MECHATAG_HAVE_CAMERA_IO
// Aravis through raf-camera's source (one implementation for the project).
class AravisGrabber : public FrameGrabber {
 public:
  explicit AravisGrabber(std::string name)
      : name_(std::move(name)), source_(camera::make_aravis_source(name_)) {}
  std::string describe() const override { return "aravis:" + name_; }
  Result<cv::Mat> grab() override {
    if (!open_) {
      if (auto opened = source_->open(); !opened)
        return make_error("aravis:" + name_ + ": " + opened.error().message, opened.error().code);
      open_ = true;
    }
    camera::Frame frame;
    for (int attempt = 0; attempt < 20 && !cancelled_; ++attempt) {
      switch (source_->read(frame, 100)) {
        case camera::ReadStatus::Ok:
          return frame.image;
        case camera::ReadStatus::Timeout:
        case camera::ReadStatus::Skipped:
          continue;
        default:
          open_ = false;
          return make_error("aravis:" + name_ + ": " + source_->error());
      }
    }
    if (cancelled_) return make_error("aravis:" + name_ + ": cancelled (the service is stopping)");
    open_ = false;  // the camera may have gone: reopen on the next grab
    return make_error("aravis:" + name_ + ": no frame within 2 s");
  }
  void cancel() override { cancelled_ = true; }

 private:
  std::string name_;
  std::unique_ptr<camera::FrameSource> source_;
  bool open_ = false;
  std::atomic<bool> cancelled_{false};
};
#endif

}  // namespace

Result<std::unique_ptr<FrameGrabber>> make_grabber(const std::string& spec,
                                                   const Json& mechatag_doc) {
  const auto colon = spec.find(':');
  const std::string kind = spec.substr(0, colon);
  const std::string arg = colon == std::string::npos ? "" : spec.substr(colon + 1);
  if (kind == "sim") {
    auto g = sim::PlateGeometry::from_config(mechatag_doc);
    if (!g) return g.error();
    auto c = sim::PlateCase::parse(arg.empty() ? "PBI" : arg);
    if (!c) return c.error();
    const double wd =
        mechatag_doc.value("camera", Json::object()).value("working_distance_mm", 150.0);
    return std::unique_ptr<FrameGrabber>(
        new SimGrabber(*g, *c, sim::PlateCamera::from_config(mechatag_doc), wd));
  }
  if (kind == "files") {
    std::error_code ec;
    std::vector<std::filesystem::path> files;
    for (const auto& e : std::filesystem::directory_iterator(arg, ec)) {
      const auto ext = e.path().extension().string();
      if (ext == ".png" || ext == ".jpg" || ext == ".jpeg" || ext == ".pgm")
        files.push_back(e.path());
    }
    if (ec) return make_error("files:" + arg + ": " + ec.message());
    if (files.empty()) return make_error("files:" + arg + ": no images");
    std::sort(files.begin(), files.end());
    return std::unique_ptr<FrameGrabber>(new FilesGrabber(arg, std::move(files)));
  }
  if (kind == "aravis") {
#ifdef RAF_MECHATAG_HAVE_CAMERA_IO
    return std::unique_ptr<FrameGrabber>(new AravisGrabber(arg));
#else
    return make_error("aravis: this build has no Aravis support (raf_camera_io not built)");
#endif
  }
  return make_error("camera '" + spec + "': expected sim[:CASE], files:DIR or aravis:NAME");
}

}  // namespace raf::mechatag
