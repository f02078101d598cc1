// ArUco detection that stays fast on 8 MP frames and misses nothing a
// whole-frame search would find.
//
// Plain cv::aruco::detectMarkers thresholds and traces contours over every
// pixel with three window sizes; on a 3280x2464 frame that costs seconds.
// This detector does its whole-frame ("full") search on a decimated image
// (the markers of the field are still >= ~20 px there), or, at 1640 px and
// less, on the frame smoothed by a 3 x 3 Gaussian (pixel noise would
// otherwise make thousands of contours), with two threshold windows sized
// for that image; it reads the rejected candidates again on the frame
// (MarkerRescue) and refines the corners on the full-resolution image with
// cornerSubPix. Between full searches, per frame:
//
//  - a marker of the previous frame whose pixels have not changed since a
//    search last found it is kept there, its corners refined on the frame;
//  - the others are searched in small regions around them (one mosaic, one
//    detectMarkers call);
//  - where the image changed since it was last searched (ChangeDetector)
//    and around the predicted position of every marker that was lost, it
//    searches with the full search's own scale and parameters, in the same
//    frame: a part put down, uncovered or carried is found where it appears;
//  - a camera that moved (most of the image changed) gets a full search in
//    that frame;
//  - a full search also runs on a schedule in capture time
//    (`full_search_interval_ms`), by default on a worker thread beside the
//    tracking; what it finds joins the next frame's tracking. It bounds the
//    time to find what changed nothing in the image (a marker that becomes
//    legible as the light changes slowly).
//
// All times are the frames' capture stamps, never the clock: a recording
// replayed at any speed is processed as it was live, and 2 fps and 30 fps
// get the same guarantees in seconds.
#pragma once

#include <array>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <map>
#include <mutex>
#include <opencv2/aruco.hpp>
#include <opencv2/core.hpp>
#include <optional>
#include <thread>
#include <vector>

#include "raf/camera/change_detector.hpp"
#include "raf/camera/marker_rescue.hpp"

namespace raf::camera {

struct DetectedMarker {
  int id = 0;
  std::array<cv::Point2f, 4> corners;  // OpenCV order TL, TR, BR, BL, full-resolution px
};

struct DetectorSettings {
  // Plain mode: cv::aruco::detectMarkers with default parameters on the full
  // image (plus the sub-pixel refinement). The benchmark's baseline.
  bool plain = false;
  // Full searches run on an image at most this wide (0: never decimate).
  int full_search_max_width = 1700;
  // A full search that is not decimated finds its candidates on the frame
  // smoothed by a 3 x 3 Gaussian (the rescue and the corners read the frame
  // itself): far fewer noise contours, cells read better. Only with the
  // rescue, which reads back at full resolution what smoothing blurs.
  bool full_search_smoothing = true;
  // false: a full search on every frame.
  bool tracking = true;
  // With tracking, a full search at least this often, in capture time.
  double full_search_interval_ms = 1000;
  // The scheduled full search runs on a worker thread (the second core)
  // beside the tracking; false: in the frame that is due (that frame then
  // takes a full search's time).
  bool full_search_in_background = true;
  // A tracked marker whose pixels (its box and a little around it) differ
  // nowhere by more than the change threshold (`change.threshold`, after a
  // 3 x 3 box average) from when a search last found it is kept where it
  // was, without a search: it has not moved by more than ~0.2 px (an edge
  // of the marker's contrast moving that far changes its pixels by more).
  // false: every tracked marker is searched again in every frame.
  bool carry_unchanged = true;
  // A tracked region is the marker's box grown by this many marker sizes on each side.
  double roi_margin = 0.4;
  // A lost marker is searched around its predicted position (its last one
  // moved by its last velocity, for at most a second) for this long, in a
  // region grown by half the distance it would have moved, up to this many
  // marker sizes on each side.
  double lost_search_s = 5.0;
  double lost_max_growth = 4.0;
  // A full search in the same frame when fewer than this fraction of the
  // previous frame's markers are found again (a knocked camera whose image
  // the change detector did not see as moved).
  double min_tracked_fraction = 0.5;
  // Regions covering more than this fraction of the frame: a full search instead.
  double max_region_fraction = 0.5;
  ChangeSettings change;
  bool subpixel = true;
  // Full searches read the candidates cv::aruco rejected again on the
  // full-resolution frame (MarkerRescue: small, blurred, unevenly lit markers).
  bool rescue = true;
};

// Where one frame's detection time went, ms of wall time in the frame (the
// worker's full search is not in it: see DetectorStats). The stages add up
// to total_ms but for bookkeeping; the last three are parts of the others
// (every cv::aruco::detectMarkers call, every reading of rejected
// candidates, every cornerSubPix), to see what a stage is made of.
struct StageTimes {
  double change_ms = 0;   // the change detector
  double carried_ms = 0;  // checking which tracked markers' pixels did not change
  double tracked_ms = 0;  // the tracked markers that changed, searched again
  double region_ms = 0;   // changed and lost regions
  double full_ms = 0;     // a full search in the frame
  double total_ms = 0;
  double aruco_ms = 0;   // of the above: inside cv::aruco::detectMarkers
  double rescue_ms = 0;  // ... reading rejected candidates again
  double refine_ms = 0;  // ... cornerSubPix on the full frame
  StageTimes& operator+=(const StageTimes& o);
  StageTimes& operator-=(const StageTimes& o);
};

// One frame's markers and how they were found.
struct Detection {
  std::vector<DetectedMarker> markers;
  StageTimes times;
  bool full_search = false;  // a whole-frame search in this frame
  int carried = 0;           // tracked markers kept without a search (their pixels unchanged)
};

// What the detector did, for tests, the benchmark and the logs.
struct DetectorStats {
  int frames = 0;
  int full_searches = 0;                 // in the frame (first, moved camera, lost tracking, due)
  int background_full_searches = 0;      // on the worker thread
  double background_full_search_ms = 0;  // their summed wall time
  int region_searches = 0;               // frames with a changed or lost region searched
  double region_fraction = 0;            // summed fraction of the frame those regions covered
  long carried = 0;                      // tracked markers kept without a search, summed
  long tracked = 0;                      // tracked markers searched again, summed
  StageTimes times;                      // summed over the frames
  StageTimes background_times;           // the worker's full searches, summed
};

class MarkerDetector {
 public:
  MarkerDetector(cv::Ptr<cv::aruco::Dictionary> dictionary, DetectorSettings settings);
  ~MarkerDetector();
  MarkerDetector(const MarkerDetector&) = delete;
  MarkerDetector& operator=(const MarkerDetector&) = delete;

  // gray: CV_8UC1 full-resolution image; t_capture_ns: its capture time
  // (a time earlier than the previous frame's starts again, as after reset()).
  Detection detect(const cv::Mat& gray, std::int64_t t_capture_ns);
  // Forget the tracked markers and the background (the next frame does a full search).
  void reset();
  // Blocks until the worker's full search (if one runs) is done; its result
  // still joins the next frame. For a benchmark that times something else
  // between frames without the worker beside it.
  void wait_for_background_search();

  // What the last detect() did, for tests and the benchmark.
  bool last_was_full_search() const { return last_full_; }
  // Markers the full searches found only by reading rejected candidates again.
  int rescued() const { return rescued_.load(); }
  int full_searches() const { return stats_.full_searches; }
  DetectorStats stats() const;

 private:
  struct Track {
    DetectedMarker marker;        // where it was last seen (or predicted by a full search)
    cv::Point2f velocity_px_s{};  // from its last two sightings
    std::int64_t t_seen_ns = 0;
    bool seen_last_frame = false;
    // The pixels around it when a search last found it there (empty: it
    // must be searched again, as after a worker's result from an older frame).
    cv::Rect reference_box;
    cv::Mat reference;
  };
  // One frame's markers; `carried`: the ids kept without a search.
  struct Found {
    std::vector<DetectedMarker> markers;
    std::vector<int> carried;
  };
  struct Worker;

  std::vector<DetectedMarker> full_search(const cv::Mat& gray, StageTimes& times);
  std::vector<DetectedMarker> tracked_search(const cv::Mat& gray,
                                             const std::vector<DetectedMarker>& previous,
                                             StageTimes& times) const;
  std::vector<DetectedMarker> region_search(const cv::Mat& gray,
                                            const std::vector<cv::Rect>& regions,
                                            StageTimes& times) const;
  // `rejected`, if given, receives the candidate quads that did not decode.
  std::vector<DetectedMarker> detect_in(const cv::Mat& image,
                                        const cv::Ptr<cv::aruco::DetectorParameters>& params,
                                        StageTimes& times,
                                        std::vector<Quad>* rejected = nullptr) const;
  void add_rescued(const cv::Mat& gray, const std::vector<Quad>& rejected,
                   std::vector<DetectedMarker>& found, StageTimes& times);
  void refine_corners(const cv::Mat& gray, std::vector<DetectedMarker>& markers,
                      StageTimes& times) const;

  std::optional<Found> track(const cv::Mat& gray, std::int64_t t_ns, const Changes& changes,
                             StageTimes& times);
  bool unchanged(const cv::Mat& gray, const Track& t) const;
  std::vector<cv::Rect> lost_regions(std::int64_t t_ns, const std::vector<DetectedMarker>& found,
                                     const Changes& changes, const cv::Size& frame) const;
  void update_tracks(const cv::Mat& gray, const Found& found, std::int64_t t_ns, bool forget_lost);
  void adopt_background_result();
  void start_background_search(const cv::Mat& gray, std::int64_t t_ns);
  double full_search_scale(const cv::Mat& gray) const;
  cv::Mat smoothed_for_search(const cv::Mat& image) const;
  Detection finish(Detection d, std::chrono::steady_clock::time_point start);

  cv::Ptr<cv::aruco::Dictionary> dictionary_;
  DetectorSettings settings_;
  cv::Ptr<cv::aruco::DetectorParameters> plain_params_;
  cv::Ptr<cv::aruco::DetectorParameters> full_params_;
  cv::Ptr<cv::aruco::DetectorParameters> roi_params_;
  MarkerRescue rescue_;
  // Full searches run in the frame and on the worker thread.
  std::atomic<int> rescued_{0};
  ChangeDetector changes_;
  std::map<int, Track> tracks_;
  std::optional<std::int64_t> t_last_ns_;
  std::optional<std::int64_t> t_last_full_ns_;  // when the last full search's frame was captured
  std::optional<std::int64_t> t_view_ns_;       // ... and the last one for a camera that moved
  bool last_full_ = false;
  DetectorStats stats_;
  std::unique_ptr<Worker> worker_;
};

}  // namespace raf::camera
