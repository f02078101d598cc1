#include "raf/referee/service.hpp"

#include <fmt/ranges.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <limits>
#include <map>

#include "raf/notify.hpp"
#include "raf/proto/clock.hpp"
#include "raf/proto/detections.hpp"
#include "raf/referee/camera_clocks.hpp"
#include "raf/referee/fusion_link.hpp"
#include "raf/referee/journal.hpp"
#include "raf/referee/replay.hpp"
#include "raf/referee/standings.hpp"
#include "raf/runtime.hpp"

namespace raf::referee {

namespace {

using namespace std::chrono_literals;

// Counts bad input by kind and logs each kind once, so a noisy peer cannot
// flood the log.
class BadInput {
 public:
  void count(const std::string& kind, const std::string& detail) {
    if (counts_[kind]++ == 0) {
      spdlog::warn("dropped bad message ({}): {} (logged once per kind)", kind, detail);
    }
  }
  Json to_json() const { return Json(counts_); }

 private:
  std::map<std::string, std::uint64_t> counts_;
};

// Where a frame's time goes inside the referee, per stage (decoding and
// fusing, the engine, the journal's commit, publishing), on the steady
// clock: what makes a frame late is measured, not guessed. The last
// kSamples of each stage; `status` shows count, p50, p99 and max in ms.
class StageTimes {
 public:
  using Clock = std::chrono::steady_clock;
  static double ms_since(Clock::time_point t0) {
    return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
  }
  void add(const std::string& stage, double ms) {
    auto& s = stages_[stage];
    if (s.ring.size() < kSamples) {
      s.ring.push_back(ms);
    } else {
      s.ring[s.next] = ms;
      s.next = (s.next + 1) % kSamples;
    }
    ++s.count;
    s.max = std::max(s.max, ms);
  }
  Json to_json() const {
    Json out = Json::object();
    for (const auto& [stage, s] : stages_) {
      auto sorted = s.ring;
      std::sort(sorted.begin(), sorted.end());
      const auto at = [&](double q) {
        return sorted[static_cast<std::size_t>(q * static_cast<double>(sorted.size() - 1) + 0.5)];
      };
      out[stage] = {{"count", s.count}, {"p50", at(0.5)}, {"p99", at(0.99)}, {"max", s.max}};
    }
    return out;
  }

 private:
  static constexpr std::size_t kSamples = 8192;
  struct Samples {
    std::vector<double> ring;
    std::size_t next = 0;
    std::uint64_t count = 0;
    double max = 0;
  };
  std::map<std::string, Samples> stages_;
};

// The clock's messages are few (a tick a second): two that agree are enough
// to follow a step of its time base (a restart of its host).
StampMapperSettings clock_mapper_settings() {
  StampMapperSettings s;
  s.jump_samples = 2;
  s.jump_min_span_ns = 0;
  return s;
}

// Bounds of the operator's integer arguments: never truncated (a delta of
// 4294967297 is not +1), trial ids within what a browser shows exactly.
constexpr std::int64_t kMaxScoreDelta = 1000;
constexpr std::int64_t kMaxTrialId = (std::int64_t{1} << 53) - 1;
constexpr std::int64_t kMaxRoundArg = 1000;
constexpr std::int64_t kMaxRunArg = 1'000'000;
// referee.state carries at most 16 parts (its schema's maxItems): a larger
// draw would make every state undecodable for the clock and the web view.
constexpr std::size_t kMaxDrawnParts = 16;

int int_arg(const Json& args, const std::string& key, int fallback, std::int64_t lo,
            std::int64_t hi) {
  if (!args.contains(key)) return fallback;
  auto value = json_integer_in(args[key], lo, hi);
  if (!value) {
    throw std::invalid_argument(key + " must be an integer in " + std::to_string(lo) + ".." +
                                std::to_string(hi));
  }
  return static_cast<int>(*value);
}

std::int64_t trial_id_arg(const Json& args) {
  if (!args.contains("trial_id")) return 0;
  auto value = json_integer_in(args["trial_id"], 1, kMaxTrialId);
  if (!value) {
    throw std::invalid_argument("trial_id must be an integer in 1.." + std::to_string(kMaxTrialId));
  }
  return *value;
}

std::string string_arg(const Json& args, const std::string& key) {
  if (!args.contains(key)) return "";
  if (!args[key].is_string()) throw std::invalid_argument(key + " must be a string");
  return args[key].get<std::string>();
}

proto::DrawnPart drawn_part(const Json& item, std::size_t index) {
  const std::string where = "parts[" + std::to_string(index) + "]";
  if (!item.is_object()) throw std::invalid_argument(where + " must be {slot, id, type}");
  auto slot = item.contains("slot") ? json_integer_in(item["slot"], 1, 1000) : std::nullopt;
  auto id = item.contains("id") ? json_integer_in(item["id"], 0, std::numeric_limits<int>::max())
                                : std::nullopt;
  if (!slot) throw std::invalid_argument(where + ".slot must be an integer in 1..1000");
  if (!id) throw std::invalid_argument(where + ".id must be an integer in 0..2147483647");
  if (!item.contains("type") || !item["type"].is_string())
    throw std::invalid_argument(where + ".type must be a string");
  return {static_cast<int>(*slot), static_cast<int>(*id), item["type"].get<std::string>()};
}

// The draw of an operator's start_run: "parts": "40:B,41:G" or a list of
// {"slot", "id", "type"}; at most kMaxDrawnParts.
std::vector<proto::DrawnPart> draw_arg(const Json& args) {
  if (!args.contains("parts")) throw std::invalid_argument("start_run needs parts (ID:TYPE,...)");
  const auto& parts = args["parts"];
  std::vector<proto::DrawnPart> draw;
  const auto too_many = [](std::size_t n) {
    return std::invalid_argument("start_run: at most " + std::to_string(kMaxDrawnParts) +
                                 " parts, got " + std::to_string(n));
  };
  if (parts.is_string()) {
    auto spec = parse_parts_spec(parts.get<std::string>());
    if (!spec) throw std::invalid_argument(spec.error().message);
    draw = std::move(*spec);
  } else if (parts.is_array()) {
    if (parts.size() > kMaxDrawnParts) throw too_many(parts.size());
    for (std::size_t i = 0; i < parts.size(); ++i) draw.push_back(drawn_part(parts[i], i));
  } else {
    throw std::invalid_argument("parts must be \"ID:TYPE,...\" or [{slot, id, type}]");
  }
  if (draw.size() > kMaxDrawnParts) throw too_many(draw.size());
  return draw;
}

}  // namespace

class RefereeService::Impl {
 public:
  Impl(const ServiceOptions& options, const Field& field, const Rules& rules, zmq::context_t& zctx,
       const TimeSource& time)
      : options_(options),
        ctx_{field, rules},
        zctx_(zctx),
        time_(time),
        cameras_(options.frame_time),
        clock_time_(clock_mapper_settings()) {
    if (auto fusion = fusion_settings(options)) fusion_.emplace(*fusion);
  }

  int run() {
    notify::ready(
        fmt::format("commands on {}, state on {}", commands_->endpoint(), options_.pub_bind));
    while (!shutdown_requested()) {
      notify::watchdog();
      try {
        poll_once(50ms);
      } catch (const zmq::error_t& e) {
        // EINTR from a stop signal ends a wait early; anything else is logged.
        if (e.num() != EINTR) spdlog::warn("zmq: {}", e.what());
      }
    }
    spdlog::info("stopping: journal at {}, score {}", state_.journal_seq, state_.score());
    notify::stopping(
        fmt::format("stopping at journal {}, score {}", state_.journal_seq, state_.score()));
    return 0;
  }

  void poll_once(std::chrono::milliseconds timeout) {
    serve(timeout);
    tick_machines();
    const auto republish_ns = static_cast<std::int64_t>(options_.state_republish_s * 1e9);
    if (time_.mono_ns() - last_publish_ns_ >= republish_ns) publish_state();  // for late joiners
  }

  const State& state() const { return state_; }

  Status open() {
    auto journal = Journal::open(options_.journal, 50, options_.new_journal, options_.journal_sync);
    if (!journal) return journal.error();
    journal_ = std::move(*journal);
    if (!journal_->repair_note().empty()) spdlog::error("{}", journal_->repair_note());
    if (auto kept = journal_->record_timings(ctx_.rules); !kept) return kept.error();
    auto recovered = journal_->recover(ctx_);
    if (!recovered) return recovered.error();
    state_ = recovered->state;
    // The referee's time is its monotonic clock; after a reboot that clock
    // starts again lower, so it goes on from the journal's last time instead
    // (the clock's run time re-anchors the run at its next tick).
    time_base_ns_ = std::max<std::int64_t>(0, state_.now_ns - time_.mono_ns());
    spdlog::info("journal {}: {} changes, resumed trial {} round {} run {} ({}), score {}",
                 options_.journal.string(), recovered->last_seq, state_.trial_id, state_.round,
                 state_.run, state_.run_active ? "running" : "stopped", state_.score());
    try {
      det_ = make_socket(zctx_, zmq::socket_type::sub, options_.zmq);
      det_.set(zmq::sockopt::subscribe, proto::Detections::kTopic);
      for (const auto& endpoint : camera_endpoints(options_)) det_.connect(endpoint);
      clock_ = make_socket(zctx_, zmq::socket_type::sub, options_.zmq);
      clock_.set(zmq::sockopt::subscribe, proto::ClockRun::kTopic);
      clock_.connect(options_.clock_connect);
      // XPUB: each new subscription arrives as a message, and is answered
      // with the full state at once (late joiners need not wait a second).
      pub_ = make_socket(zctx_, zmq::socket_type::xpub, options_.zmq);
      pub_.set(zmq::sockopt::xpub_verbose, 1);
      pub_.bind(options_.pub_bind);
    } catch (const zmq::error_t& e) {
      return make_error(std::string("referee sockets: ") + e.what());
    }
    CommandServerOptions cmd{options_.cmd_bind, options_.zmq, options_.curve};
    auto server = CommandServer::create(zctx_, cmd);
    if (!server) return server.error();
    commands_ = std::move(*server);
    spdlog::info("referee: detections {} clock {} pub {} commands {}{}",
                 fmt::join(camera_endpoints(options_), " "), options_.clock_connect,
                 options_.pub_bind, commands_->endpoint(), options_.curve ? " (CurveZMQ)" : "");
    if (fusion_) {
      spdlog::info("referee: cameras fused, tracking {}", to_string(fusion_->settings().tracking));
    }
    publish_state();
    return Ok{};
  }

 private:
  void serve(std::chrono::milliseconds timeout) {
    zmq::pollitem_t items[] = {{det_.handle(), 0, ZMQ_POLLIN, 0},
                               {clock_.handle(), 0, ZMQ_POLLIN, 0},
                               {commands_->socket().handle(), 0, ZMQ_POLLIN, 0},
                               {pub_.handle(), 0, ZMQ_POLLIN, 0}};
    if (zmq::poll(items, 4, timeout) <= 0) return;
    if (items[3].revents & ZMQ_POLLIN) on_subscriptions();
    // Bounded batches so that no input starves the others.
    if (items[0].revents & ZMQ_POLLIN) drain(det_, 64, [this](auto& m) { on_detections(m); });
    if (items[1].revents & ZMQ_POLLIN) drain(clock_, 64, [this](auto& m) { on_clock(m); });
    if (items[2].revents & ZMQ_POLLIN) {
      commands_->serve(0ms, [this](const proto::CommandRequest& r) { return on_command(r); });
    }
  }

  template <class Fn>
  void drain(zmq::socket_t& socket, int max, Fn&& fn) {
    for (int i = 0; i < max; ++i) {
      auto got = recv_topic_message(socket, 0ms);
      if (got.status == RecvStatus::Timeout) return;
      if (got.status == RecvStatus::BadFrames) {
        bad_.count("frames", std::to_string(got.frames) + " frames instead of 2");
        continue;
      }
      fn(got.message);
    }
  }

  void on_subscriptions() {
    bool joined = false;
    for (int i = 0; i < 64; ++i) {
      zmq::message_t msg;
      if (!pub_.recv(msg, zmq::recv_flags::dontwait)) break;
      // 1 + topic prefix: a subscribe (0: an unsubscribe).
      const auto* data = static_cast<const unsigned char*>(msg.data());
      joined = joined || (msg.size() >= 1 && data[0] == 1);
    }
    if (joined) publish_state();
  }

  // The referee's own time: monotonic, never another host's.
  std::int64_t now() const { return time_.mono_ns() + time_base_ns_; }

  void on_detections(const TopicMessage& m) {
    const auto received = now();
    const auto t0 = StageTimes::Clock::now();
    auto d = proto::decode<proto::Detections>(m.body, options_.zmq.max_message_bytes);
    if (!d) {
      bad_.count(std::string("detections ") + to_string(d.error().code), d.error().message);
      return;
    }
    auto admitted = cameras_.admit(*d, received);
    if (admitted.unknown_camera_refused) {
      bad_.count("detections camera", "camera '" + d->camera_id + "': too many cameras");
      return;
    }
    for (const auto& w : admitted.warnings) spdlog::warn("{}", w);
    if (!fusion_) {
      for (auto& frame : admitted.frames) process(Change{"camera", std::move(frame)});
      return;
    }
    fusing_.remember(*d, fusion_->settings());
    for (auto& frame : admitted.frames) {
      auto sighted = fusing_.take(frame);
      if (!sighted) continue;
      auto added = fusion_->add(*sighted);
      for (const auto& line : added.log) spdlog::warn("{}", line);
      stages_.add("decode_fuse", StageTimes::ms_since(t0));
      if (added.frame) process(Change{"camera", std::move(*added.frame)});
      if (!added.log.empty()) publish_state();  // a camera set aside or back: said at once
    }
    stages_.add("frame_total", StageTimes::ms_since(t0));
  }

  void on_clock(const TopicMessage& m) {
    const auto received = now();
    auto c = proto::decode<proto::ClockRun>(m.body, options_.zmq.max_message_bytes);
    if (!c) {
      bad_.count(std::string("clock.run ") + to_string(c.error().code), c.error().message);
      return;
    }
    if (c->mono_ns <= 0) {
      // A clock that does not send its own time: the message's receipt is its time.
      on_clock_at(*c, received);
      return;
    }
    const auto decision = clock_time_.observe(received, c->mono_ns);
    const std::size_t drop = std::min(decision.drop_held, clock_held_.size());
    if (drop > 0) spdlog::warn("clock.run: {} message(s) with a wrong time dropped", drop);
    clock_held_.erase(clock_held_.begin(), clock_held_.begin() + static_cast<std::ptrdiff_t>(drop));
    if (decision.verdict == StampDecision::Verdict::Held) {
      clock_held_.push_back(*c);
      return;
    }
    if (decision.jump_ns) {
      spdlog::warn("clock.run: the clock's time base stepped by {:.3f} s (its host restarted?)",
                   static_cast<double>(*decision.jump_ns) / 1e9);
    }
    const auto& release = decision.release_held_t_ns;
    for (std::size_t i = 0; i < release.size() && i < clock_held_.size(); ++i) {
      on_clock_at(clock_held_[i], release[i]);
    }
    clock_held_.clear();
    on_clock_at(*c, decision.t_ns);
  }

  // One clock message at `t_ns`, the referee's time of it.
  void on_clock_at(const proto::ClockRun& m, std::int64_t t_ns) {
    if (const auto missed = missed_run(m, t_ns, state_)) {
      spdlog::warn("clock is in trial {} run {} that this referee never saw start: following it",
                   m.trial_id, m.run);
      process(Change{"clock", *missed});
    }
    auto body = clock_change(m, t_ns, state_);
    if (!body) {
      bad_.count("clock.run event", "unknown event '" + m.event + "'");
      return;
    }
    if (auto why = process(Change{"clock", std::move(*body)})) {
      spdlog::debug("clock {} ignored: {}", m.event, *why);
    }
  }

  // Processing delays end with time even when no frame comes.
  void tick_machines() {
    const auto now = this->now();
    for (const auto& p : state_.parts) {
      if (state_.run_active && p.status == PartStatus::OnProcess && p.ready_at_ns <= now) {
        process(Change{"timer", Tick{now}});
        return;
      }
    }
  }

  // Apply, journal, then publish. Returns why a change was refused.
  std::optional<std::string> process(const Change& change) {
    auto t = StageTimes::Clock::now();
    auto applied = apply(state_, change, ctx_);
    stages_.add("apply", StageTimes::ms_since(t));
    if (applied.rejected) return applied.rejected;
    if (!applied.changed) return std::nullopt;
    t = StageTimes::Clock::now();
    auto seq = journal_->append(change, applied.state, applied.events);
    stages_.add(journal_->syncs(change, applied.events) ? "journal_synced" : "journal_written",
                StageTimes::ms_since(t));
    if (!seq) {
      // Not journalled, so not adopted and not published: nothing is lost
      // that anyone has seen.
      spdlog::error("{} (change {} dropped)", seq.error().message, change_kind(change));
      return "journal write failed: " + seq.error().message;
    }
    state_ = std::move(applied.state);
    state_.journal_seq = *seq;
    t = StageTimes::Clock::now();
    for (const auto& e : applied.events) publish_event(to_proto(e));
    publish_state();
    stages_.add("publish", StageTimes::ms_since(t));
    return std::nullopt;
  }

  void publish_event(proto::RefereeEvent e) {
    e.seq = ++event_seq_;
    e.stamp_ns = time_.wall_ns();
    spdlog::info("event {}: part {} zone {} points {}{}", e.type, e.part_id.value_or(0),
                 e.zone.value_or("-"), e.points, e.reason ? " (" + *e.reason + ")" : "");
    send_topic_message(pub_, proto::RefereeEvent::kTopic, proto::encode(e));
  }

  proto::RefereeState state_message() const {
    auto msg = to_proto(state_, ctx_.rules);
    msg.cameras = cameras_.status(time_.wall_ns() - now());
    if (fusion_) add_fusion(msg, *fusion_, now());
    return msg;
  }

  void publish_state() {
    last_publish_ns_ = time_.mono_ns();
    auto msg = state_message();
    msg.seq = ++state_seq_;
    msg.stamp_ns = time_.wall_ns();
    send_topic_message(pub_, proto::RefereeState::kTopic, proto::encode(msg));
    notify::status(fmt::format("trial {} round {} run {} {}, score {}", state_.trial_id,
                               state_.round, state_.run, state_.run_active ? "running" : "stopped",
                               state_.score()));
  }

  proto::CommandReply on_command(const proto::CommandRequest& r) {
    auto reply = make_reply(r);
    const auto& args = r.args;
    const auto t = now();
    // The operator is the name of the key the command came with, never what
    // the request says.
    const std::string by = commands_->caller().name;
    std::optional<ChangeBody> body;
    if (r.command == "status") {
      reply.result = proto::to_json_doc(state_message());
      const auto& clock = clock_time_.stats();
      reply.result["clock_link"] = {{"messages", clock.accepted},
                                    {"dropped", clock.dropped_future + clock.dropped_stale},
                                    {"steps", clock.jumps},
                                    {"jitter_ms", clock.jitter_ns / 1e6}};
      reply.result["bad_messages"] = bad_.to_json();
      reply.result["timing_ms"] = stages_.to_json();
      reply.result["journal"] = journal_->stats_json();
      if (!journal_->repair_note().empty())
        reply.result["journal_repair"] = journal_->repair_note();
      reply.result["commands"] = {{"requests", commands_->stats().requests},
                                  {"malformed", commands_->stats().malformed},
                                  {"denied", commands_->stats().denied}};
      return reply;
    } else if (r.command == "standings") {
      return standings_reply(r);
    } else if (r.command == "score") {
      body = ManualScore{t, int_arg(args, "delta", 0, -kMaxScoreDelta, kMaxScoreDelta),
                         string_arg(args, "reason"), by};
    } else if (r.command == "reset_run") {
      body = ResetRun{t, by};
    } else if (r.command == "start_trial") {
      const std::string team = string_arg(args, "team");
      if (!team.empty() && !options_.teams.find(team))
        return make_error_reply(r.id, "unknown team '" + team + "' (not in teams.json)");
      body = TrialStarted{t, trial_id_arg(args),
                          int_arg(args, "round", state_.round, 1, kMaxRoundArg), team};
    } else if (r.command == "stop_trial") {
      body = TrialStopped{t};
    } else if (r.command == "start_run") {
      body = RunStarted{t, state_.trial_id, int_arg(args, "round", state_.round, 1, kMaxRoundArg),
                        int_arg(args, "run", 0, 0, kMaxRunArg), draw_arg(args)};
    } else if (r.command == "stop_run") {
      body = RunStopped{t};
    } else if (r.command == "set_round") {
      body = RoundSet{t, int_arg(args, "round", 0, 1, kMaxRoundArg)};
    } else if (r.command == "next_round") {
      body = RoundSet{t, state_.round + 1};
    } else {
      return make_error_reply(r.id, "unknown command '" + r.command +
                                        "' (referee knows: status, standings, score, reset_run, "
                                        "start_trial, stop_trial, start_run, stop_run, "
                                        "set_round, next_round)");
    }
    if (auto why = process(Change{"operator:" + by, std::move(*body)})) {
      return make_error_reply(r.id, *why);
    }
    reply.result = {{"score", state_.score()},
                    {"round", state_.round},
                    {"run", state_.run},
                    {"run_active", state_.run_active},
                    {"journal_seq", state_.journal_seq}};
    return reply;
  }

  // The event's standings from the journal's finished runs (read-only).
  proto::CommandReply standings_reply(const proto::CommandRequest& r) {
    auto trials = journal_->history();
    if (!trials) return make_error_reply(r.id, trials.error().message);
    std::vector<RunRecord> runs;
    for (const auto& t : *trials)
      for (const auto& row : t.runs) runs.push_back(row.run);
    auto reply = make_reply(r);
    reply.result = standings_to_json(compute_standings(runs, options_.teams, ctx_.rules));
    reply.result["trial"] = {{"trial_id", state_.trial_id},     {"team", state_.team},
                             {"round", state_.round},           {"run", state_.run},
                             {"run_active", state_.run_active}, {"score", state_.score()}};
    return reply;
  }

  ServiceOptions options_;
  Context ctx_;
  State state_;
  std::unique_ptr<Journal> journal_;
  zmq::context_t& zctx_;
  const TimeSource& time_;
  zmq::socket_t det_, clock_, pub_;
  std::unique_ptr<CommandServer> commands_;
  BadInput bad_;
  StageTimes stages_;
  CameraClocks cameras_;
  std::optional<Fusion> fusion_;  // several cameras, or the referee's own tracking
  PendingFrames fusing_;
  StampMapper clock_time_;  // the clock's own monotonic stamps in the referee's time
  std::vector<proto::ClockRun> clock_held_;
  std::int64_t time_base_ns_ = 0;
  std::int64_t last_publish_ns_ = 0;
  std::uint64_t state_seq_ = 0, event_seq_ = 0;
};

RefereeService::RefereeService(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
RefereeService::~RefereeService() = default;

Result<std::unique_ptr<RefereeService>> RefereeService::open(const ServiceOptions& options,
                                                             const Field& field, const Rules& rules,
                                                             zmq::context_t& zmq_context,
                                                             const TimeSource& time) {
  auto impl = std::make_unique<Impl>(options, field, rules, zmq_context, time);
  if (auto opened = impl->open(); !opened) return opened.error();
  return std::unique_ptr<RefereeService>(new RefereeService(std::move(impl)));
}

void RefereeService::poll_once(std::chrono::milliseconds timeout) {
  impl_->poll_once(timeout);
}

int RefereeService::run() {
  return impl_->run();
}

const State& RefereeService::state() const {
  return impl_->state();
}

int run_service(const ServiceOptions& options, const Field& field, const Rules& rules) {
  zmq::context_t zctx;
  auto service = RefereeService::open(options, field, rules, zctx);
  if (!service) {
    spdlog::error("{}", service.error().message);
    return 1;
  }
  return (*service)->run();
}

}  // namespace raf::referee
