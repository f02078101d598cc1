// raf-calibrate: camera intrinsics from a folder of chessboard or ChArUco
// images, or from a live source (the frame sources of raf-camera) with the
// views chosen automatically, written as OpenCV YAML, with a JSON summary on
// stdout.
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <system_error>

#include <sys/wait.h>
#include <unistd.h>

#include "raf/camera/calibration.hpp"
#include "raf/camera/image_files.hpp"
#include "raf/camera/intrinsics_io.hpp"
#include "raf/camera/parse.hpp"
#include "raf/camera/sources.hpp"
#include "raf/camera/view_selector.hpp"
#include "raf/runtime.hpp"

namespace {

namespace fs = std::filesystem;
using raf::camera::CalibrationSettings;
using raf::camera::CalibrationView;

// What the views came from, for the summary and the final calibration.
struct Collected {
  std::vector<CalibrationView> views;
  std::vector<std::string> not_found;
  cv::Size size;
  nlohmann::json source_summary = nlohmann::json::object();
};

struct LiveOptions {
  std::string spec;
  int views = 20;
  std::int64_t max_frames = -1;
  std::string save_views;
  raf::camera::ViewSelectionSettings selection;
  std::string config_dir;
};

// A board of 2 to 200 corners (squares) a side: beyond that no camera
// resolves the squares, and the bound keeps the numbers far from overflow.
constexpr int kMaxBoardSide = 200;

bool parse_board(const std::string& text, CalibrationSettings& s) {
  const auto size = raf::camera::parse_size(text, 2, kMaxBoardSide);
  if (!size) return false;
  s.cols = size->width;
  s.rows = size->height;
  return true;
}

// --save-views DIR, made before the source is opened (a camera takes a
// while to open); an error names the folder and why.
std::string make_views_dir(const std::string& dir) {
  if (dir.empty()) return "";
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (!ec && !fs::is_directory(dir, ec)) ec = std::make_error_code(std::errc::not_a_directory);
  return ec ? "--save-views " + dir + ": " + ec.message() : "";
}

std::string board_name(const CalibrationSettings& s) {
  return std::string(s.pattern == raf::camera::Pattern::Charuco ? "ChArUco board "
                                                                : "chessboard ") +
         std::to_string(s.cols) + "x" + std::to_string(s.rows);
}

cv::Mat to_gray(const cv::Mat& image) {
  if (image.channels() == 1) return image;
  cv::Mat gray;
  cv::cvtColor(image, gray, image.channels() == 4 ? cv::COLOR_BGRA2GRAY : cv::COLOR_BGR2GRAY);
  return gray;
}

nlohmann::json summary(const raf::camera::CalibrationResult& r, const Collected& c,
                       const std::string& out) {
  const auto& k = r.intrinsics;
  nlohmann::json j = {{"rms", k.rms},
                      {"fx", k.fx},
                      {"fy", k.fy},
                      {"cx", k.cx},
                      {"cy", k.cy},
                      {"views_used", r.views_used},
                      {"image_width", k.width},
                      {"image_height", k.height},
                      {"rejected_views", r.rejected},
                      {"views_not_found", c.not_found},
                      {"out", out}};
  j["distortion_coefficients"] = k.dist;
  for (const auto& v : r.views)
    j["per_view_errors"].push_back({{"name", v.name}, {"rms_px", v.rms_px}, {"used", v.used}});
  j.update(c.source_summary);
  return j;
}

// --images DIR: every image of the folder is a view if the board is found.
std::optional<Collected> collect_from_folder(const std::string& dir, const CalibrationSettings& s) {
  auto files = raf::camera::list_images(dir);
  if (!files) {
    std::cerr << files.error().message << "\n";
    return std::nullopt;
  }
  Collected c;
  for (std::size_t i = 0; i < files->size() && !raf::shutdown_requested(); ++i) {
    const auto& file = (*files)[i];
    const std::string name = file.filename().string();
    std::cerr << "[" << i + 1 << "/" << files->size() << "] " << name << ": ";
    auto image = raf::camera::read_image(file, cv::IMREAD_GRAYSCALE);
    if (!image) {
      std::cerr << image.error().message << "\n";
      c.not_found.push_back(name);
      continue;
    }
    if (c.size.area() == 0) c.size = image->size();
    if (image->size() != c.size) {
      std::cerr << "size " << image->cols << "x" << image->rows << " differs from the first image ("
                << c.size.width << "x" << c.size.height << "), skipped\n";
      c.not_found.push_back(name);
      continue;
    }
    auto view = raf::camera::detect_calibration_view(*image, name, s);
    if (!view) {
      std::cerr << view.error().message << "\n";
      c.not_found.push_back(name);
      continue;
    }
    std::cerr << view->image_px.size() << " corners\n";
    c.views.push_back(std::move(*view));
  }
  return c;
}

// --source SPEC: frames until --views views are taken, the source ends or
// fails, --max-frames, or Ctrl-C; the selector decides which frames count.
class LiveCollector {
 public:
  LiveCollector(LiveOptions options, CalibrationSettings settings)
      : o_(std::move(options)), s_(std::move(settings)) {}

  std::optional<Collected> run() {
    if (auto err = make_views_dir(o_.save_views); !err.empty()) return fail(err);
    raf::camera::SourceOptions so;
    so.config_dir = o_.config_dir;
    auto source = raf::camera::make_source(o_.spec, so);
    if (!source) return fail(source.error().message);
    source_ = std::move(*source);
    if (auto opened = source_->open(); !opened) return fail(opened.error().message);
    raf::camera::Frame frame;
    while (!raf::shutdown_requested() && int(c_.views.size()) < o_.views &&
           frames_ != o_.max_frames) {
      const auto status = source_->read(frame, 200);
      if (status == raf::camera::ReadStatus::End) break;
      if (status == raf::camera::ReadStatus::Failed) {
        std::cerr << "error: " << source_->error() << "\n";
        break;
      }
      if (status == raf::camera::ReadStatus::Skipped)
        std::cerr << "error: " << source_->error() << "\n";
      if (status == raf::camera::ReadStatus::Ok) take(frame);
      progress(false);
    }
    progress(true);
    if (found_ == 0)
      return fail("no " + board_name(s_) + " found in any of the " + std::to_string(frames_) +
                  " frames of " + o_.spec);
    c_.source_summary = {{"source", o_.spec},
                         {"frames_read", frames_},
                         {"frames_with_board", found_},
                         {"coverage", selector_ ? selector_->coverage() : 0.0}};
    return std::move(c_);
  }

 private:
  std::optional<Collected> fail(const std::string& message) {
    std::cerr << "error: " << message << "\n";
    return std::nullopt;
  }

  void take(const raf::camera::Frame& frame) {
    ++frames_;
    const cv::Mat gray = to_gray(frame.image);
    if (!selector_) {
      c_.size = gray.size();
      selector_.emplace(c_.size, o_.selection);
    }
    if (gray.size() != c_.size) {
      std::cerr << "frame " << frame.frame << ": size changed, skipped\n";
      return;
    }
    char name[64];
    std::snprintf(name, sizeof name, "frame_%06lld", static_cast<long long>(frame.frame));
    auto view = raf::camera::detect_calibration_view(
        gray, frame.name.empty() ? std::string(name) : frame.name, s_);
    if (!view) {
      selector_->board_lost();
      return;
    }
    ++found_;
    const auto verdict = selector_->offer(gray, *view);
    if (!verdict.accepted) {
      spdlog::debug("{}: not taken: {} (+{} cells, tilt {:.0f}/{:.0f} deg {}, edge {:.1f} px)",
                    view->name, verdict.reason, verdict.new_cells, verdict.tilt_x_deg,
                    verdict.tilt_y_deg, verdict.new_tilt ? "new" : "known", verdict.edge_width_px);
      return;
    }
    if (!o_.save_views.empty()) save(frame.image, int(c_.views.size()) + 1, view->name);
    std::fprintf(stderr,
                 "%s: view %zu/%d taken (%s, +%d cells, tilt %.0f/%.0f deg, edge %.1f px), "
                 "coverage %.0f %%\n",
                 view->name.c_str(), c_.views.size() + 1, o_.views, verdict.reason.c_str(),
                 verdict.new_cells, verdict.tilt_x_deg, verdict.tilt_y_deg, verdict.edge_width_px,
                 100 * selector_->coverage());
    c_.views.push_back(std::move(*view));
  }

  void save(const cv::Mat& image, int index, const std::string& name) {
    char file[32];
    std::snprintf(file, sizeof file, "view_%02d_", index);
    const fs::path path = fs::path(o_.save_views) / (file + name + ".png");
    if (!cv::imwrite(path.string(), image)) std::cerr << path.string() << ": cannot write\n";
  }

  // A line every two seconds (and at the end), so a long run shows it is alive.
  void progress(bool last) {
    const auto now = std::chrono::steady_clock::now();
    if (!last && now < next_progress_) return;
    next_progress_ = now + std::chrono::seconds(2);
    std::fprintf(stderr, "%lld frames, board in %lld, %zu/%d views, coverage %.0f %%\n",
                 static_cast<long long>(frames_), static_cast<long long>(found_), c_.views.size(),
                 o_.views, selector_ ? 100 * selector_->coverage() : 0.0);
  }

  LiveOptions o_;
  CalibrationSettings s_;
  std::unique_ptr<raf::camera::FrameSource> source_;
  std::optional<raf::camera::ViewSelector> selector_;
  Collected c_;
  std::int64_t frames_ = 0, found_ = 0;
  std::chrono::steady_clock::time_point next_progress_ = std::chrono::steady_clock::now();
};

// --report DIR: everything the report draws, as JSON (the residual field is
// per corner, so it is not in the stdout summary).
nlohmann::json report_data(const raf::camera::CalibrationResult& r, const Collected& c,
                           const CalibrationSettings& s, const std::string& out) {
  nlohmann::json j = summary(r, c, out);
  j["schema"] = "raf.calibration.report/1";
  j["board"] = board_name(s);
  j["square_mm"] = s.square_mm;
  j["parameters"] = nlohmann::json::array();
  for (const auto& p : r.parameters)
    j["parameters"].push_back({{"name", p.name}, {"value", p.value}, {"std", p.std_dev}});
  j["views"] = nlohmann::json::array();
  for (const auto& v : r.views) {
    nlohmann::json corners = nlohmann::json::array(), residuals = nlohmann::json::array();
    for (const auto& p : v.image_px) corners.push_back({p.x, p.y});
    for (const auto& d : v.residual_px) residuals.push_back({d.x, d.y});
    j["views"].push_back({{"name", v.name},
                          {"used", v.used},
                          {"rms_px", v.rms_px},
                          {"corners_px", corners},
                          {"residuals_px", residuals}});
  }
  return j;
}

// The report tool: $RAF_REPORT, else raf-report beside this program (an
// installed tree), else the source tree's.
fs::path report_tool() {
  if (const char* env = std::getenv("RAF_REPORT"); env && *env) return env;
  std::error_code ec;
  const fs::path beside = fs::read_symlink("/proc/self/exe", ec).parent_path() / "raf-report";
  if (!ec && fs::exists(beside, ec)) return beside;
  return RAF_REPORT_SOURCE;
}

// Runs argv without a shell (the folder name is the user's); its exit status.
int run_program(const std::vector<std::string>& argv) {
  std::vector<char*> args;
  for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  const pid_t pid = fork();
  if (pid < 0) return -1;
  if (pid == 0) {
    dup2(STDERR_FILENO, STDOUT_FILENO);  // stdout carries only the JSON summary
    execvp(args[0], args.data());
    std::perror(args[0]);
    _exit(127);
  }
  int status = 0;
  while (waitpid(pid, &status, 0) < 0)
    if (errno != EINTR) return -1;
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

// Writes DIR/calibration.json and has the report tool draw DIR/index.html.
bool write_report(const nlohmann::json& data, const std::string& dir) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  const fs::path json_path = fs::path(dir) / "calibration.json";
  std::ofstream(json_path) << data.dump() << "\n";
  if (ec || !fs::exists(json_path, ec)) {
    std::cerr << "--report " << dir << ": cannot write " << json_path.string() << "\n";
    return false;
  }
  const fs::path tool = report_tool();
  const int status = run_program({tool.string(), "calibration", json_path.string(), "--out", dir});
  if (status != 0) {
    std::cerr << "--report: " << tool.string() << " failed (exit " << status << "); the data is in "
              << json_path.string() << "\n";
    return false;
  }
  std::cerr << "report: " << (fs::path(dir) / "index.html").string() << "\n";
  return true;
}

int calibrate_and_report(const Collected& c, const CalibrationSettings& s, const std::string& out,
                         const std::string& report_dir) {
  std::cerr << "calibrating on " << c.views.size() << " views...\n";
  auto result = raf::camera::calibrate(c.views, c.size, s);
  if (!result) {
    std::cerr << "calibration failed: " << result.error().message << "\n";
    return 1;
  }
  for (const auto& name : result->rejected) {
    for (const auto& v : result->views)
      if (v.name == name)
        std::cerr << "rejected " << name << ": " << v.rms_px << " px, far above the other views\n";
  }
  if (auto saved = raf::camera::save_intrinsics(out, *result); !saved) {
    std::cerr << saved.error().message << "\n";
    return 1;
  }
  std::cerr << "RMS " << result->intrinsics.rms << " px over " << result->views_used
            << " views, written to " << out << "\n";
  std::cout << summary(*result, c, out).dump() << std::endl;
  if (!report_dir.empty() && !write_report(report_data(*result, c, s, out), report_dir)) return 1;
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"Camera intrinsics from chessboard or ChArUco images (OpenCV YAML out)"};
  raf::CommonOptions common;
  raf::add_common_options(app, common);
  std::string pattern, board, images, out, report_dir, dictionary = "DICT_6X6_250";
  CalibrationSettings s;
  LiveOptions live;
  app.add_option("--pattern", pattern, "chessboard or charuco")
      ->required()
      ->check(CLI::IsMember({"chessboard", "charuco"}));
  app.add_option("--board", board,
                 "COLSxROWS: inner corners of a chessboard, squares of a ChArUco board")
      ->required();
  app.add_option("--square-mm", s.square_mm, "Square size in mm")
      ->required()
      ->check(CLI::PositiveNumber);
  app.add_option("--marker-mm", s.marker_mm, "ChArUco marker size in mm")
      ->check(CLI::PositiveNumber);
  app.add_option("--dictionary", dictionary, "ChArUco dictionary, e.g. DICT_6X6_250");
  auto* images_opt = app.add_option("--images", images, "Folder of images (png, jpg, ...)");
  auto* source_opt = app.add_option(
      "--source", live.spec,
      "Live source as for raf-camera (video:FILE, v4l2:/dev/videoN, gst:PIPELINE, aravis:NAME, "
      "libcamera:ID, images:DIR); views are taken automatically");
  images_opt->excludes(source_opt);
  app.add_option("--out", out, "Output intrinsics (OpenCV YAML)")->required();
  app.add_option("--report", report_dir,
                 "Write a report to DIR: index.html, summary.md, figures (coverage, per-view "
                 "error, residual field, parameters' standard deviations)");
  app.add_option("--reject-factor", s.reject_factor,
                 "Reject a view whose error is above this many times the median");
  app.add_option("--views", live.views, "--source: stop after this many views")
      ->check(CLI::PositiveNumber);
  auto* max_frames_opt = app.add_option(
      "--max-frames", live.max_frames, "--source: stop after this many frames (default: no limit)");
  app.add_option("--save-views", live.save_views, "--source: write the views taken to DIR");
  app.add_option("--still-frames", live.selection.still_frames,
                 "--source: frames the board must be still before a view is taken")
      ->check(CLI::PositiveNumber);
  app.add_option("--max-blur-px", live.selection.max_edge_width_px,
                 "--source: widest edge (px) of a sharp board")
      ->check(CLI::PositiveNumber);
  CLI11_PARSE(app, argc, argv);
  if (!raf::setup_logging(common.log_level)) {
    std::cerr << "unknown log level '" << common.log_level << "'\n";
    return 2;
  }
  raf::install_shutdown_handlers();
  s.pattern =
      pattern == "charuco" ? raf::camera::Pattern::Charuco : raf::camera::Pattern::Chessboard;
  s.dictionary = dictionary;
  if (!parse_board(board, s)) {
    std::cerr << "--board: expected COLSxROWS with 2 to " << kMaxBoardSide
              << " each (e.g. 9x6), got '" << board << "'\n";
    return 2;
  }
  if (max_frames_opt->count() > 0 && live.max_frames < 1) {
    std::cerr << "--max-frames: expected a number of frames >= 1 (leave it out for no limit), got "
              << live.max_frames << "\n";
    return 2;
  }
  if (s.pattern == raf::camera::Pattern::Charuco &&
      !(s.marker_mm > 0 && s.marker_mm < s.square_mm)) {
    std::cerr << "--marker-mm: a ChArUco board needs 0 < marker < square\n";
    return 2;
  }
  if (images.empty() == live.spec.empty()) {
    std::cerr << "give either --images DIR or --source SPEC\n";
    return 2;
  }
  if (!report_dir.empty()) {
    // Made before the views are collected: a typo in the folder costs no calibration.
    std::error_code ec;
    fs::create_directories(report_dir, ec);
    if (ec || !fs::is_directory(report_dir, ec)) {
      std::cerr << "--report " << report_dir << ": "
                << (ec ? ec.message() : std::string("not a directory")) << "\n";
      return 2;
    }
  }
  live.config_dir = common.config_dir;
  const auto collected =
      images.empty() ? LiveCollector(live, s).run() : collect_from_folder(images, s);
  if (!collected) return 1;
  return calibrate_and_report(*collected, s, out, report_dir);
}
