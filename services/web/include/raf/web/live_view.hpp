// The gateway's picture of the match: the latest referee state, the clock
// (from clock.run and the display datagram), the camera's pose and parts, a
// log of recent events, and how healthy each source is. A pure state machine:
// messages and the time come in, JSON updates for the browsers go out.
#pragma once

#include <array>
#include <cstdint>
#include <deque>
#include <optional>
#include <string>
#include <vector>

#include "raf/proto/clock.hpp"
#include "raf/proto/detections.hpp"
#include "raf/proto/referee.hpp"

namespace raf::web {

using Json = nlohmann::json;

enum class Source { Referee, Clock, ClockUdp, Camera };
const char* to_string(Source source);

// One message for the browsers: an SSE event name and its JSON payload.
struct Update {
  std::string event;  // "referee", "event", "clock", "camera", "status"
  Json data;
};

struct LiveViewOptions {
  std::size_t event_log_size = 200;
  double camera_rate_hz = 10;     // camera updates forwarded at most this often
  double trial_duration_s = 600;  // time left when only clock.run is heard
  double udp_fresh_s = 2.0;       // the datagram wins over clock.run while this fresh
};

struct SourceHealth {
  std::optional<std::int64_t> last_mono_ns;
  std::uint64_t messages = 0;
  std::uint64_t bad = 0;
  std::uint64_t gaps = 0;  // messages missed, from sequence numbers
  std::uint64_t last_seq = 0;
  std::string last_error;
};

class LiveView {
 public:
  explicit LiveView(LiveViewOptions options = {});

  std::vector<Update> on_referee_state(const proto::RefereeState& state, std::int64_t now_ns);
  std::vector<Update> on_referee_event(const proto::RefereeEvent& event, std::int64_t now_ns);
  std::vector<Update> on_clock_run(const proto::ClockRun& run, std::int64_t now_ns);
  std::vector<Update> on_clock_state(const proto::ClockState& state, std::int64_t now_ns);
  std::vector<Update> on_detections(const proto::Detections& detections, std::int64_t now_ns);
  // A message that did not decode: counted and remembered, changes nothing else.
  void on_bad_message(Source source, const std::string& error);

  // A camera update held back by the rate limit, once it is due; call
  // this often (every 100 ms) so the last position always reaches the page.
  std::vector<Update> tick(std::int64_t now_ns);

  // Everything a browser needs to draw the page from scratch.
  Json snapshot(std::int64_t now_ns) const;
  Json status(std::int64_t now_ns) const;
  const SourceHealth& health(Source source) const;

 private:
  SourceHealth& touch(Source source, std::uint64_t seq, std::int64_t now_ns);
  Update log(Json entry);
  Update clock_update() const { return {"clock", clock_}; }
  bool udp_is_fresh(std::int64_t now_ns) const;
  std::optional<Update> camera_update(std::int64_t now_ns);

  LiveViewOptions options_;
  SourceHealth health_[4];
  Json referee_;  // null until the first state
  Json clock_;    // the merged clock view; null until heard
  Json camera_;   // null until the first detections
  bool camera_pending_ = false;
  std::optional<std::int64_t> camera_sent_ns_;
  std::deque<Json> events_;
};

// The camera's optical axis in the field frame, from the Rodrigues vector of
// the field -> camera rotation (the third row of R).
std::array<double, 3> camera_view_direction(const std::array<double, 3>& rvec);

}  // namespace raf::web
