#include "raf/camera/marker_detector.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <opencv2/imgproc.hpp>

namespace raf::camera {

namespace {

double side_px(const DetectedMarker& m) {
  double sum = 0;
  for (int i = 0; i < 4; ++i) sum += cv::norm(m.corners[i] - m.corners[(i + 1) % 4]);
  return sum / 4;
}

cv::Rect2d bounds(const DetectedMarker& m) {
  float x0 = m.corners[0].x, x1 = x0, y0 = m.corners[0].y, y1 = y0;
  for (const auto& p : m.corners) {
    x0 = std::min(x0, p.x), x1 = std::max(x1, p.x);
    y0 = std::min(y0, p.y), y1 = std::max(y1, p.y);
  }
  return {x0, y0, x1 - x0, y1 - y0};
}

// Tracked markers are searched at about this size: enough for 5x5 bits
// (4.5 px per cell), small enough that the mosaic stays a few hundred
// thousand pixels; the corners are refined on the full frame anyway.
constexpr double kTrackedSidePx = 32.0;

// Pixel centres map as x_full + 0.5 = (x_small + 0.5) / scale.
cv::Point2f unscale(const cv::Point2f& p, double scale, cv::Point2f offset) {
  return {static_cast<float>((p.x + 0.5) / scale - 0.5) + offset.x,
          static_cast<float>((p.y + 0.5) / scale - 0.5) + offset.y};
}

double ms_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

// Rectangles that overlap become their union, until none overlap.
std::vector<cv::Rect> merge_overlapping(std::vector<cv::Rect> rects) {
  for (bool merged = true; merged;) {
    merged = false;
    for (std::size_t i = 0; i < rects.size() && !merged; ++i)
      for (std::size_t j = i + 1; j < rects.size() && !merged; ++j)
        if ((rects[i] & rects[j]).area() > 0) {
          rects[i] |= rects[j];
          rects.erase(rects.begin() + std::ptrdiff_t(j));
          merged = true;
        }
  }
  return rects;
}

// A region of the frame placed, scaled, in a mosaic.
struct Tile {
  cv::Rect source;  // in the frame
  cv::Rect placed;  // in the mosaic
  double scale;
};

// The regions (each with its scale) placed in rows of a mosaic, `gap` px
// apart and from its edges: tallest first, each row as wide as the widest
// region or `min_row_width`, a new row when the next does not fit. One
// mosaic and one detectMarkers call: per-call overhead (allocation, thread
// start-up) would otherwise dominate for dozens of small regions.
struct Mosaic {
  std::vector<Tile> tiles;
  cv::Mat image;
};

Mosaic make_mosaic(const cv::Mat& gray, std::vector<std::pair<cv::Rect, double>> regions,
                   int min_row_width, int gap) {
  Mosaic out;
  std::vector<cv::Size> sizes;
  int row_width = min_row_width;
  for (const auto& [r, scale] : regions) {
    sizes.emplace_back(std::max(1, int(std::lround(r.width * scale))),
                       std::max(1, int(std::lround(r.height * scale))));
    row_width = std::max(row_width, sizes.back().width + 2 * gap);
  }
  std::vector<std::size_t> order(regions.size());
  for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::stable_sort(order.begin(), order.end(),
                   [&](std::size_t a, std::size_t b) { return sizes[a].height > sizes[b].height; });
  int x = gap, y = gap, row_height = 0, width = 0;
  for (const std::size_t i : order) {
    if (x + sizes[i].width + gap > row_width && x > gap)
      x = gap, y += row_height + gap, row_height = 0;
    out.tiles.push_back({regions[i].first, cv::Rect(cv::Point(x, y), sizes[i]), regions[i].second});
    x += sizes[i].width + gap;
    row_height = std::max(row_height, sizes[i].height);
    width = std::max(width, x);
  }
  if (out.tiles.empty()) return out;
  out.image = cv::Mat(y + row_height + gap, width, CV_8UC1, cv::Scalar(128));
  for (const auto& t : out.tiles) {
    cv::Mat dst = out.image(t.placed);
    if (t.scale < 1.0)
      cv::resize(gray(t.source), dst, t.placed.size(), 0, 0, cv::INTER_AREA);
    else
      gray(t.source).copyTo(dst);
  }
  return out;
}

// Adds the wall time of its scope to one of a StageTimes' fields.
class StageTimer {
 public:
  StageTimer(StageTimes& times, double StageTimes::*field)
      : times_(times), field_(field), start_(std::chrono::steady_clock::now()) {}
  ~StageTimer() { times_.*field_ += ms_since(start_); }
  StageTimer(const StageTimer&) = delete;
  StageTimer& operator=(const StageTimer&) = delete;

 private:
  StageTimes& times_;
  double StageTimes::*field_;
  std::chrono::steady_clock::time_point start_;
};

// The box whose pixels stand for a tracked marker: its corners' bounds and
// the start of the quiet zone around them (a move shows on its edges).
cv::Rect reference_box(const DetectedMarker& m, const cv::Size& frame) {
  const cv::Rect2d b = bounds(m);
  const double grow = 2 + 0.05 * side_px(m);
  return cv::Rect(cv::Point(int(std::floor(b.x - grow)), int(std::floor(b.y - grow))),
                  cv::Point(int(std::ceil(b.x + b.width + grow)),
                            int(std::ceil(b.y + b.height + grow)))) &
         cv::Rect(cv::Point(0, 0), frame);
}

}  // namespace

StageTimes& StageTimes::operator+=(const StageTimes& o) {
  change_ms += o.change_ms, carried_ms += o.carried_ms, tracked_ms += o.tracked_ms;
  region_ms += o.region_ms, full_ms += o.full_ms, total_ms += o.total_ms;
  aruco_ms += o.aruco_ms, rescue_ms += o.rescue_ms, refine_ms += o.refine_ms;
  return *this;
}

StageTimes& StageTimes::operator-=(const StageTimes& o) {
  change_ms -= o.change_ms, carried_ms -= o.carried_ms, tracked_ms -= o.tracked_ms;
  region_ms -= o.region_ms, full_ms -= o.full_ms, total_ms -= o.total_ms;
  aruco_ms -= o.aruco_ms, rescue_ms -= o.rescue_ms, refine_ms -= o.refine_ms;
  return *this;
}

namespace {

// Markers found in a mosaic, back in frame pixels; one per id and place.
std::vector<DetectedMarker> markers_from_mosaic(std::vector<DetectedMarker> in_mosaic,
                                                const std::vector<Tile>& tiles) {
  std::vector<DetectedMarker> found;
  for (auto m : in_mosaic) {
    const cv::Point2f c = (m.corners[0] + m.corners[2]) * 0.5f;
    const auto tile = std::find_if(tiles.begin(), tiles.end(),
                                   [&](const Tile& t) { return t.placed.contains(c); });
    if (tile == tiles.end()) continue;
    const cv::Point2f offset(float(tile->source.x), float(tile->source.y));
    for (auto& p : m.corners)
      p = unscale(p - cv::Point2f(float(tile->placed.x), float(tile->placed.y)), tile->scale,
                  offset);
    // Neighbouring regions may both see one marker; keep it once.
    const bool duplicate = std::any_of(found.begin(), found.end(), [&](const DetectedMarker& f) {
      return f.id == m.id && cv::norm(f.corners[0] - m.corners[0]) < 3;
    });
    if (!duplicate) found.push_back(m);
  }
  return found;
}

}  // namespace

// The worker thread of the scheduled full search: one job at a time, on a
// copy of the frame (the caller may reuse its buffer).
struct MarkerDetector::Worker {
  std::mutex mutex;
  std::condition_variable wake, idle;
  cv::Mat job;
  std::int64_t job_t_ns = 0;
  bool busy = false, stop = false;
  std::optional<std::vector<DetectedMarker>> result;
  std::int64_t result_t_ns = 0;
  int searches = 0;
  double ms = 0;
  StageTimes times;
  std::thread thread;
};

MarkerDetector::MarkerDetector(cv::Ptr<cv::aruco::Dictionary> dictionary, DetectorSettings settings)
    : dictionary_(std::move(dictionary)),
      settings_(settings),
      rescue_(dictionary_),
      changes_(settings.change) {
  plain_params_ = cv::aruco::DetectorParameters::create();
  // Full search on the decimated image: markers there are 12-80 px wide, so
  // two threshold windows cover them instead of the default three.
  full_params_ = cv::aruco::DetectorParameters::create();
  full_params_->adaptiveThreshWinSizeMin = 7;
  full_params_->adaptiveThreshWinSizeMax = 23;
  full_params_->adaptiveThreshWinSizeStep = 16;
  full_params_->minMarkerPerimeterRate = 0.02;
  // A tracked region holds a marker of known size scaled to ~48 px: its
  // perimeter is a large fraction of the region's size.
  roi_params_ = cv::aruco::DetectorParameters::create();
  roi_params_->adaptiveThreshWinSizeMin = 11;
  roi_params_->adaptiveThreshWinSizeMax = 11;
  roi_params_->adaptiveThreshWinSizeStep = 10;
  roi_params_->minMarkerPerimeterRate = 0.3;
  roi_params_->minDistanceToBorder = 1;
}

MarkerDetector::~MarkerDetector() {
  if (!worker_) return;
  {
    std::lock_guard lock(worker_->mutex);
    worker_->stop = true;
  }
  worker_->wake.notify_all();
  worker_->thread.join();
}

void MarkerDetector::wait_for_background_search() {
  if (!worker_) return;
  std::unique_lock lock(worker_->mutex);
  worker_->idle.wait(lock, [&] { return !worker_->busy; });
}

void MarkerDetector::reset() {
  wait_for_background_search();
  if (worker_) {
    std::lock_guard lock(worker_->mutex);
    worker_->result.reset();
  }
  tracks_.clear();
  changes_.reset();
  t_last_ns_.reset();
  t_last_full_ns_.reset();
  t_view_ns_.reset();
}

DetectorStats MarkerDetector::stats() const {
  DetectorStats s = stats_;
  if (worker_) {
    std::lock_guard lock(worker_->mutex);
    s.background_full_searches = worker_->searches;
    s.background_full_search_ms = worker_->ms;
    s.background_times = worker_->times;
  }
  return s;
}

Detection MarkerDetector::finish(Detection d, std::chrono::steady_clock::time_point start) {
  d.times.total_ms = ms_since(start);
  last_full_ = d.full_search;
  stats_.times += d.times;
  stats_.carried += d.carried;
  return d;
}

Detection MarkerDetector::detect(const cv::Mat& gray, std::int64_t t_ns) {
  const auto start = std::chrono::steady_clock::now();
  ++stats_.frames;
  Detection d;
  d.full_search = true;
  if (settings_.plain) {
    {
      StageTimer timer(d.times, &StageTimes::full_ms);
      d.markers = detect_in(gray, plain_params_, d.times);
      if (settings_.subpixel) refine_corners(gray, d.markers, d.times);
    }
    ++stats_.full_searches;
    return finish(std::move(d), start);
  }
  if (!settings_.tracking) {
    ++stats_.full_searches;
    {
      StageTimer timer(d.times, &StageTimes::full_ms);
      d.markers = full_search(gray, d.times);
    }
    return finish(std::move(d), start);
  }
  if (t_last_ns_ && t_ns < *t_last_ns_) reset();  // a new recording, a loop
  t_last_ns_ = t_ns;
  adopt_background_result();
  Changes changes;
  {
    StageTimer timer(d.times, &StageTimes::change_ms);
    changes = changes_.update(gray, t_ns);
  }
  const bool moved = changes.camera_moved(changes_.settings()) || !t_last_full_ns_;
  const bool due = t_last_full_ns_ &&
                   double(t_ns - *t_last_full_ns_) * 1e-6 >= settings_.full_search_interval_ms;
  const bool background =
      settings_.full_search_in_background && std::thread::hardware_concurrency() > 1;

  std::optional<Found> found;
  if (!moved && !(due && !background)) found = track(gray, t_ns, changes, d.times);
  if (!found) {
    found.emplace();
    {
      StageTimer timer(d.times, &StageTimes::full_ms);
      found->markers = full_search(gray, d.times);
    }
    ++stats_.full_searches;
    changes_.mark_all_searched();
    t_last_full_ns_ = t_ns;
    if (moved) t_view_ns_ = t_ns;
    update_tracks(gray, *found, t_ns, moved);
    d.markers = std::move(found->markers);
    return finish(std::move(d), start);
  }
  d.full_search = false;
  d.carried = int(found->carried.size());
  update_tracks(gray, *found, t_ns, false);
  if (due) start_background_search(gray, t_ns);
  d.markers = std::move(found->markers);
  return finish(std::move(d), start);
}

// Whether a tracked marker's pixels are as when a search last found it: no
// 5 x 5 box mean of their difference beyond the change threshold. Noise
// (sigma ~5 grey levels a pixel on the simulator's frames, a fifth of that
// in the box) stays below it; the marker moving by a third of a pixel (its
// edges' contrast times the shift, over the box), a shadow or a robot's edge
// over it, a change of exposure do not.
bool MarkerDetector::unchanged(const cv::Mat& gray, const Track& t) const {
  if (t.reference.empty()) return false;
  cv::Mat diff;
  cv::subtract(gray(t.reference_box), t.reference, diff, cv::noArray(), CV_16S);
  cv::blur(diff, diff, cv::Size(5, 5), cv::Point(-1, -1), cv::BORDER_REPLICATE);
  double lo = 0, hi = 0;
  cv::minMaxLoc(diff, &lo, &hi);
  return std::max(-lo, hi) <= settings_.change.threshold;
}

// Tracking, changed regions and lost markers; nullopt when the frame needs a
// full search instead (most tracked markers gone, or regions as large as
// the frame).
std::optional<MarkerDetector::Found> MarkerDetector::track(const cv::Mat& gray, std::int64_t t_ns,
                                                           const Changes& changes,
                                                           StageTimes& times) {
  Found found;
  std::vector<DetectedMarker> search_again;
  double largest_side = 0;
  std::size_t previous = 0;
  {
    StageTimer timer(times, &StageTimes::carried_ms);
    for (const auto& [id, t] : tracks_) {
      largest_side = std::max(largest_side, side_px(t.marker));
      if (!t.seen_last_frame) continue;
      ++previous;
      if (settings_.carry_unchanged && unchanged(gray, t)) {
        found.markers.push_back(t.marker);
        found.carried.push_back(id);
      } else {
        search_again.push_back(t.marker);
      }
    }
    // Their corners measured again on this frame (as tracking would), from
    // where they were: a sub-threshold drift is followed.
    if (settings_.subpixel) refine_corners(gray, found.markers, times);
  }
  stats_.tracked += long(search_again.size());
  if (!search_again.empty()) {
    StageTimer timer(times, &StageTimes::tracked_ms);
    for (auto& m : tracked_search(gray, search_again, times)) found.markers.push_back(m);
  }
  if (previous >= 4 &&
      double(found.markers.size()) < settings_.min_tracked_fraction * double(previous))
    return std::nullopt;

  // A marker that appeared changed as a whole (its black border and cells
  // against what was there); the region around it needs the threshold
  // window's context and the quiet zone: half the largest marker seen (or
  // 1.5 % of the width), at least 12 px.
  const cv::Rect frame(0, 0, gray.cols, gray.rows);
  const int grow =
      std::max(12, int(std::ceil(0.5 * (largest_side > 0 ? largest_side : 0.03 * gray.cols))));
  std::vector<cv::Rect> regions = lost_regions(t_ns, found.markers, changes, gray.size());
  for (const auto& r : changes.regions)
    regions.push_back(cv::Rect(r.x - grow, r.y - grow, r.width + 2 * grow, r.height + 2 * grow) &
                      frame);
  regions = merge_overlapping(std::move(regions));
  double area = 0;
  for (const auto& r : regions) area += r.area();
  if (area > settings_.max_region_fraction * double(frame.area())) return std::nullopt;
  if (regions.empty()) return found;
  ++stats_.region_searches;
  stats_.region_fraction += area / double(frame.area());
  StageTimer timer(times, &StageTimes::region_ms);
  for (const auto& m : region_search(gray, regions, times)) {
    const bool known = std::any_of(found.markers.begin(), found.markers.end(),
                                   [&](const DetectedMarker& f) { return f.id == m.id; });
    if (!known) found.markers.push_back(m);
  }
  changes_.mark_searched(regions, grow);
  return found;
}

// Where each marker not found in this frame would be: its last corners moved
// by its last velocity, grown with the time since it was seen. One lost
// before the previous frame is searched only where the image changed since
// the last search there (in pixels as they were when searched it was not
// found, and it would not be found again).
std::vector<cv::Rect> MarkerDetector::lost_regions(std::int64_t t_ns,
                                                   const std::vector<DetectedMarker>& found,
                                                   const Changes& changes,
                                                   const cv::Size& frame) const {
  std::vector<cv::Rect> regions;
  for (const auto& [id, t] : tracks_) {
    const bool again = std::any_of(found.begin(), found.end(),
                                   [&, id = id](const DetectedMarker& f) { return f.id == id; });
    if (again) continue;
    const double dt_s = double(t_ns - t.t_seen_ns) * 1e-9;
    const double side = side_px(t.marker);
    // A marker that stood still is hidden where it was (a robot over it) or
    // carried away (then it is in the robot's changed region); one that was
    // moving is looked for along its way, in a region growing with its speed.
    const double horizon_s = std::min(dt_s, 1.0);
    const double speed = cv::norm(t.velocity_px_s);
    const double grow = side * settings_.roi_margin + 4 +
                        std::min(settings_.lost_max_growth * side, 0.5 * speed * horizon_s);
    const cv::Point2f shift = t.velocity_px_s * float(horizon_s);
    cv::Rect2d b = bounds(t.marker);
    b.x += shift.x, b.y += shift.y;
    const cv::Rect r(
        cv::Point(int(std::floor(b.x - grow)), int(std::floor(b.y - grow))),
        cv::Point(int(std::ceil(b.x + b.width + grow)), int(std::ceil(b.y + b.height + grow))));
    const cv::Rect inside = r & cv::Rect(cv::Point(0, 0), frame);
    const bool changed = std::any_of(changes.regions.begin(), changes.regions.end(),
                                     [&](const cv::Rect& c) { return (c & inside).area() > 0; });
    if (inside.area() > 0 && (t.seen_last_frame || changed || !settings_.change.since_searched))
      regions.push_back(inside);
  }
  return regions;
}

// A marker found by a search takes this frame's pixels as its reference; a
// carried one keeps the reference of the search that last found it, so that
// a slow drift adds up against it instead of passing frame by frame.
void MarkerDetector::update_tracks(const cv::Mat& gray, const Found& found, std::int64_t t_ns,
                                   bool forget_lost) {
  if (forget_lost) tracks_.clear();  // a new view: old positions mean nothing
  std::map<int, Track> before;
  before.swap(tracks_);
  for (const auto& m : found.markers) {
    if (tracks_.count(m.id)) continue;  // a second marker with one id: keep the first
    Track t{m, {}, t_ns, true, {}, {}};
    const auto old = before.find(m.id);
    const bool carried =
        std::find(found.carried.begin(), found.carried.end(), m.id) != found.carried.end();
    if (carried && old != before.end()) {
      t.reference_box = old->second.reference_box;
      t.reference = old->second.reference;
    } else if (settings_.carry_unchanged) {
      t.reference_box = reference_box(m, gray.size());
      if (t.reference_box.area() > 0) t.reference = gray(t.reference_box).clone();
    }
    if (old != before.end() && old->second.seen_last_frame && t_ns > old->second.t_seen_ns) {
      const float dt_s = float(double(t_ns - old->second.t_seen_ns) * 1e-9);
      const cv::Point2f c_now = (m.corners[0] + m.corners[2]) * 0.5f;
      const cv::Point2f c_then =
          (old->second.marker.corners[0] + old->second.marker.corners[2]) * 0.5f;
      t.velocity_px_s = (c_now - c_then) / dt_s;
    }
    tracks_[m.id] = std::move(t);
  }
  for (auto& [id, t] : before) {
    if (tracks_.count(id)) continue;
    if (double(t_ns - t.t_seen_ns) * 1e-9 > settings_.lost_search_s) continue;
    t.seen_last_frame = false;
    tracks_[id] = std::move(t);
  }
}

// The worker's markers (from an earlier frame) join this frame's tracking:
// those not tracked already are searched around where it saw them.
void MarkerDetector::adopt_background_result() {
  if (!worker_) return;
  std::vector<DetectedMarker> result;
  std::int64_t t_result = 0;
  {
    std::lock_guard lock(worker_->mutex);
    if (!worker_->result) return;
    result = std::move(*worker_->result);
    t_result = worker_->result_t_ns;
    worker_->result.reset();
  }
  if (t_view_ns_ && t_result < *t_view_ns_) return;  // from before the camera moved
  for (const auto& m : result) {
    auto it = tracks_.find(m.id);
    if (it != tracks_.end() && it->second.seen_last_frame) continue;
    tracks_[m.id] = Track{m, {}, t_result, true, {}, {}};  // no reference: searched again
  }
}

void MarkerDetector::start_background_search(const cv::Mat& gray, std::int64_t t_ns) {
  if (!worker_) {
    worker_ = std::make_unique<Worker>();
    worker_->thread = std::thread([this] {
      Worker& w = *worker_;
      std::unique_lock lock(w.mutex);
      while (true) {
        w.wake.wait(lock, [&] { return w.stop || !w.job.empty(); });
        if (w.stop) return;
        const cv::Mat image = std::move(w.job);
        const std::int64_t t = w.job_t_ns;
        w.job.release();
        lock.unlock();
        const auto start = std::chrono::steady_clock::now();
        StageTimes times;
        auto markers = full_search(image, times);
        times.full_ms = times.total_ms = ms_since(start);
        lock.lock();
        w.result = std::move(markers);
        w.result_t_ns = t;
        ++w.searches;
        w.ms += times.total_ms;
        w.times += times;
        w.busy = false;
        w.idle.notify_all();
      }
    });
  }
  std::lock_guard lock(worker_->mutex);
  if (worker_->busy) return;  // still on the last one: try again next frame
  worker_->job = gray.clone();
  worker_->job_t_ns = t_ns;
  worker_->busy = true;
  t_last_full_ns_ = t_ns;
  worker_->wake.notify_one();
}

// Pixel noise (sigma 5-9 grey levels on a binned sensor) breaks the
// smallest threshold window's image into speckle: contours by the
// thousand to trace, and cells misread. A 3 x 3 Gaussian (sigma 0.8) takes
// most of it away and keeps cells of 3 px; the decimated search has that
// from the decimation. The rescue and cornerSubPix read the frame itself;
// without the rescue, the smallest markers that cv::aruco reads on the frame
// but not on the smoothed image would be lost, so it smooths only with it
// (hard set: plain 59.9 %, smoothed without the rescue 48.6 %, with it 90.8 %).
cv::Mat MarkerDetector::smoothed_for_search(const cv::Mat& image) const {
  if (!settings_.full_search_smoothing || !settings_.rescue) return image;
  cv::Mat smooth;
  cv::GaussianBlur(image, smooth, cv::Size(3, 3), 0);
  return smooth;
}

double MarkerDetector::full_search_scale(const cv::Mat& gray) const {
  const int max_w = settings_.full_search_max_width;
  return (max_w > 0 && gray.cols > max_w) ? double(max_w) / gray.cols : 1.0;
}

std::vector<DetectedMarker> MarkerDetector::detect_in(
    const cv::Mat& image, const cv::Ptr<cv::aruco::DetectorParameters>& params, StageTimes& times,
    std::vector<Quad>* rejected) const {
  StageTimer timer(times, &StageTimes::aruco_ms);
  std::vector<std::vector<cv::Point2f>> corners, rejected_corners;
  std::vector<int> ids;
  if (rejected)
    cv::aruco::detectMarkers(image, dictionary_, corners, ids, params, rejected_corners);
  else
    cv::aruco::detectMarkers(image, dictionary_, corners, ids, params);
  std::vector<DetectedMarker> out(ids.size());
  for (std::size_t i = 0; i < ids.size(); ++i) {
    out[i].id = ids[i];
    for (int c = 0; c < 4; ++c) out[i].corners[c] = corners[i][c];
  }
  if (rejected)
    for (const auto& q : rejected_corners)
      if (q.size() == 4) rejected->push_back({q[0], q[1], q[2], q[3]});
  return out;
}

// The rejected candidates (full-resolution px) read again on the full frame.
void MarkerDetector::add_rescued(const cv::Mat& gray, const std::vector<Quad>& rejected,
                                 std::vector<DetectedMarker>& found, StageTimes& times) {
  StageTimer timer(times, &StageTimes::rescue_ms);
  std::vector<Quad> found_corners;
  std::vector<int> found_ids;
  for (const auto& m : found) {
    found_corners.push_back(m.corners);
    found_ids.push_back(m.id);
  }
  for (const RescuedMarker& r : rescue_.rescue(gray, rejected, found_corners, found_ids)) {
    found.push_back({r.id, r.corners});
    ++rescued_;
  }
}

std::vector<DetectedMarker> MarkerDetector::full_search(const cv::Mat& gray, StageTimes& times) {
  const double scale = full_search_scale(gray);
  std::vector<DetectedMarker> found;
  std::vector<Quad> rejected;
  std::vector<Quad>* want_rejected = settings_.rescue ? &rejected : nullptr;
  if (scale < 1.0) {
    cv::Mat small;
    cv::resize(gray, small, cv::Size(), scale, scale, cv::INTER_AREA);
    found = detect_in(small, full_params_, times, want_rejected);
    for (auto& m : found)
      for (auto& p : m.corners) p = unscale(p, scale, {0, 0});
    for (auto& q : rejected)
      for (auto& p : q) p = unscale(p, scale, {0, 0});
  } else {
    found = detect_in(smoothed_for_search(gray), full_params_, times, want_rejected);
  }
  if (settings_.rescue) add_rescued(gray, rejected, found, times);
  if (settings_.subpixel) refine_corners(gray, found, times);
  return found;
}

// The regions around the previous markers, each scaled so that its marker
// is ~32 px wide, in one mosaic.
std::vector<DetectedMarker> MarkerDetector::tracked_search(
    const cv::Mat& gray, const std::vector<DetectedMarker>& previous, StageTimes& times) const {
  const cv::Rect image_rect(0, 0, gray.cols, gray.rows);
  std::vector<std::pair<cv::Rect, double>> regions;
  double smallest = 1e9;  // the smallest marker side in the mosaic, px
  for (const auto& m : previous) {
    const double side = side_px(m);
    const double grow = settings_.roi_margin * side + 4;
    const cv::Rect2d b = bounds(m);
    cv::Rect r(
        cv::Point(int(std::floor(b.x - grow)), int(std::floor(b.y - grow))),
        cv::Point(int(std::ceil(b.x + b.width + grow)), int(std::ceil(b.y + b.height + grow))));
    r &= image_rect;
    if (r.area() <= 0) continue;
    const double scale = std::min(1.0, kTrackedSidePx / std::max(1.0, side));
    smallest = std::min(smallest, side * scale);
    regions.emplace_back(r, scale);
  }
  const Mosaic mosaic = make_mosaic(gray, std::move(regions), 1024, 6);
  if (mosaic.tiles.empty()) return {};
  // The perimeter gate follows the smallest marker expected (it may have
  // shrunk a little since the last frame), not the mosaic's size.
  auto params = cv::makePtr<cv::aruco::DetectorParameters>(*roi_params_);
  params->minMarkerPerimeterRate =
      0.6 * 4 * smallest / std::max(mosaic.image.cols, mosaic.image.rows);
  auto found = markers_from_mosaic(detect_in(mosaic.image, params, times), mosaic.tiles);
  if (settings_.subpixel) refine_corners(gray, found, times);
  return found;
}

// Changed and lost regions are searched as the full search would search
// them: at its scale, with its parameters, in one mosaic.
std::vector<DetectedMarker> MarkerDetector::region_search(const cv::Mat& gray,
                                                          const std::vector<cv::Rect>& regions,
                                                          StageTimes& times) const {
  const double scale = full_search_scale(gray);
  // At an integer decimation, crops start on the decimated grid so that
  // their pixels are the full search's pixels.
  const int step = std::max(1, int(std::lround(1.0 / scale)));
  const bool integer_step = std::abs(1.0 / scale - step) < 1e-9;
  const cv::Rect image_rect(0, 0, gray.cols, gray.rows);
  std::vector<std::pair<cv::Rect, double>> scaled;
  for (cv::Rect r : regions) {
    if (integer_step && step > 1) {
      const int x0 = r.x - r.x % step, y0 = r.y - r.y % step;
      r = cv::Rect(x0, y0, r.width + r.x - x0, r.height + r.y - y0) & image_rect;
    }
    scaled.emplace_back(r, scale);
  }
  const Mosaic mosaic = make_mosaic(gray, std::move(scaled), 1024, 8);
  if (mosaic.tiles.empty()) return {};
  // The full search's smallest marker, in pixels, as a share of the mosaic.
  auto params = cv::makePtr<cv::aruco::DetectorParameters>(*full_params_);
  params->minMarkerPerimeterRate = full_params_->minMarkerPerimeterRate *
                                   std::max(gray.cols, gray.rows) * scale /
                                   std::max(mosaic.image.cols, mosaic.image.rows);
  const cv::Mat searched = scale < 1.0 ? mosaic.image : smoothed_for_search(mosaic.image);
  auto found = markers_from_mosaic(detect_in(searched, params, times), mosaic.tiles);
  if (settings_.subpixel) refine_corners(gray, found, times);
  return found;
}

void MarkerDetector::refine_corners(const cv::Mat& gray, std::vector<DetectedMarker>& markers,
                                    StageTimes& times) const {
  StageTimer timer(times, &StageTimes::refine_ms);
  const cv::TermCriteria criteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 30, 0.01);
  for (auto& m : markers) {
    // The window stays within one cell of the marker so that the inner
    // pattern's edges do not pull the corner.
    const int half = std::clamp(int(side_px(m) / 10.0), 2, 6);
    std::vector<cv::Point2f> pts(m.corners.begin(), m.corners.end());
    bool inside = true;
    for (const auto& p : pts)
      inside = inside && p.x >= half + 1 && p.y >= half + 1 && p.x < gray.cols - half - 1 &&
               p.y < gray.rows - half - 1;
    if (!inside) continue;
    cv::cornerSubPix(gray, pts, cv::Size(half, half), cv::Size(-1, -1), criteria);
    for (int c = 0; c < 4; ++c) m.corners[c] = pts[c];
  }
}

}  // namespace raf::camera
