#include "service.hpp"

#include <spdlog/spdlog.h>

#include <cerrno>
#include <map>

#include "raf/notify.hpp"
#include "raf/proto/clock.hpp"
#include "raf/proto/detections.hpp"
#include "raf/referee/journal.hpp"
#include "raf/referee/replay.hpp"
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

std::optional<ChangeBody> clock_change(const proto::ClockRun& m) {
  const auto t = m.stamp_ns;
  if (m.event == "trial_started") return TrialStarted{t, m.trial_id, m.round};
  if (m.event == "trial_stopped") return TrialStopped{t};
  // The run began run_time_s before the stamp (0 for a fresh start; more
  // when the announcement is a late one).
  const auto began = t - static_cast<std::int64_t>(m.run_time_s * 1e9);
  if (m.event == "run_started") return RunStarted{began, m.trial_id, m.round, m.run, m.draw};
  if (m.event == "run_stopped") return RunStopped{t};
  if (m.event == "round_set") return RoundSet{t, m.round};
  if (m.event == "tick") return Tick{t};
  return std::nullopt;
}

int int_arg(const Json& args, const std::string& key, int fallback) {
  if (!args.contains(key)) return fallback;
  if (!args[key].is_number_integer()) throw std::invalid_argument(key + " must be an integer");
  return args[key].get<int>();
}

std::string string_arg(const Json& args, const std::string& key) {
  if (!args.contains(key)) return "";
  if (!args[key].is_string()) throw std::invalid_argument(key + " must be a string");
  return args[key].get<std::string>();
}

// The draw of an operator's start_run: "parts": "40:B,41:G" or a list of
// {"slot", "id", "type"}.
std::vector<proto::DrawnPart> draw_arg(const Json& args) {
  if (!args.contains("parts")) throw std::invalid_argument("start_run needs parts (ID:TYPE,...)");
  const auto& parts = args["parts"];
  if (parts.is_string()) {
    auto draw = parse_parts_spec(parts.get<std::string>());
    if (!draw) throw std::invalid_argument(draw.error().message);
    return *draw;
  }
  try {
    return parts.get<std::vector<proto::DrawnPart>>();
  } catch (const Json::exception&) {
    throw std::invalid_argument("parts must be \"ID:TYPE,...\" or [{slot, id, type}]");
  }
}

class Service {
 public:
  Service(const ServiceOptions& options, const Field& field, const Rules& rules)
      : options_(options), ctx_{field, rules} {}

  int run() {
    if (!open()) return 1;
    publish_state();
    notify::ready(
        fmt::format("commands on {}, state on {}", commands_->endpoint(), options_.pub_bind));
    auto last_publish = mono_ns();
    while (!shutdown_requested()) {
      notify::watchdog();
      try {
        poll_once(50ms);
      } catch (const zmq::error_t& e) {
        // EINTR from a stop signal ends a wait early; anything else is logged.
        if (e.num() != EINTR) spdlog::warn("zmq: {}", e.what());
      }
      tick_machines();
      if (mono_ns() - last_publish >= static_cast<std::int64_t>(options_.state_republish_s * 1e9)) {
        publish_state();  // for late joiners
        last_publish = mono_ns();
      }
    }
    spdlog::info("stopping: journal at {}, score {}", state_.journal_seq, state_.score());
    notify::stopping(
        fmt::format("stopping at journal {}, score {}", state_.journal_seq, state_.score()));
    return 0;
  }

 private:
  bool open() {
    auto journal = Journal::open(options_.journal);
    if (!journal) {
      spdlog::error("{}", journal.error().message);
      return false;
    }
    journal_ = std::move(*journal);
    auto recovered = journal_->recover(ctx_);
    if (!recovered) {
      spdlog::error("{}", recovered.error().message);
      return false;
    }
    state_ = recovered->state;
    spdlog::info("journal {}: {} changes, resumed trial {} round {} run {} ({}), score {}",
                 options_.journal.string(), recovered->last_seq, state_.trial_id, state_.round,
                 state_.run, state_.run_active ? "running" : "stopped", state_.score());
    try {
      det_ = make_socket(zctx_, zmq::socket_type::sub, options_.zmq);
      det_.set(zmq::sockopt::subscribe, proto::Detections::kTopic);
      det_.connect(options_.detections_connect);
      clock_ = make_socket(zctx_, zmq::socket_type::sub, options_.zmq);
      clock_.set(zmq::sockopt::subscribe, proto::ClockRun::kTopic);
      clock_.connect(options_.clock_connect);
      // XPUB: each new subscription arrives as a message, and is answered
      // with the full state at once (late joiners need not wait a second).
      pub_ = make_socket(zctx_, zmq::socket_type::xpub, options_.zmq);
      pub_.set(zmq::sockopt::xpub_verbose, 1);
      pub_.bind(options_.pub_bind);
    } catch (const zmq::error_t& e) {
      spdlog::error("referee sockets: {}", e.what());
      return false;
    }
    CommandServerOptions cmd{options_.cmd_bind, options_.zmq, options_.curve};
    auto server = CommandServer::create(zctx_, cmd);
    if (!server) {
      spdlog::error("{}", server.error().message);
      return false;
    }
    commands_ = std::move(*server);
    spdlog::info("referee: detections {} clock {} pub {} commands {}{}",
                 options_.detections_connect, options_.clock_connect, options_.pub_bind,
                 commands_->endpoint(), options_.curve ? " (CurveZMQ)" : "");
    return true;
  }

  void poll_once(std::chrono::milliseconds timeout) {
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

  void on_detections(const TopicMessage& m) {
    auto d = proto::decode<proto::Detections>(m.body, options_.zmq.max_message_bytes);
    if (!d) {
      bad_.count(std::string("detections ") + proto::to_string(d.error->kind), d.error->message());
      return;
    }
    process(Change{"camera", to_frame(*d.value)});
  }

  void on_clock(const TopicMessage& m) {
    auto c = proto::decode<proto::ClockRun>(m.body, options_.zmq.max_message_bytes);
    if (!c) {
      bad_.count(std::string("clock.run ") + proto::to_string(c.error->kind), c.error->message());
      return;
    }
    if (const auto missed = missed_run(*c.value)) {
      spdlog::warn("clock is in trial {} run {} that this referee never saw start: following it",
                   c.value->trial_id, c.value->run);
      process(Change{"clock", *missed});
    }
    auto body = clock_change(*c.value);
    if (!body) {
      bad_.count("clock.run event", "unknown event '" + c.value->event + "'");
      return;
    }
    if (auto why = process(Change{"clock", std::move(*body)})) {
      spdlog::debug("clock {} ignored: {}", c.value->event, *why);
    }
  }

  // The clock's ticks carry the draw during a run, so a referee that started
  // (with an empty journal) after the run began learns the run from them. Only
  // a run it has never seen: a finished one is never restarted.
  std::optional<ChangeBody> missed_run(const proto::ClockRun& m) const {
    if (m.event != "tick" || m.draw.empty() || m.run <= 0) return std::nullopt;
    const bool seen = m.trial_id == state_.trial_id && m.run <= state_.run;
    if (seen) return std::nullopt;
    const auto began = m.stamp_ns - static_cast<std::int64_t>(m.run_time_s * 1e9);
    return RunStarted{began, m.trial_id, m.round, m.run, m.draw};
  }

  // Processing delays end with time even when no frame comes.
  void tick_machines() {
    const auto now = wall_ns();
    for (const auto& p : state_.parts) {
      if (state_.run_active && p.status == PartStatus::OnProcess && p.ready_at_ns <= now) {
        process(Change{"timer", Tick{now}});
        return;
      }
    }
  }

  // Apply, journal, then publish. Returns why a change was refused.
  std::optional<std::string> process(const Change& change) {
    auto applied = apply(state_, change, ctx_);
    if (applied.rejected) return applied.rejected;
    if (!applied.changed) return std::nullopt;
    auto seq = journal_->append(change, applied.state, applied.events);
    if (!seq) {
      // Not journalled, so not adopted and not published: nothing is lost
      // that anyone has seen.
      spdlog::error("{} (change {} dropped)", seq.error().message, change_kind(change));
      return "journal write failed: " + seq.error().message;
    }
    state_ = std::move(applied.state);
    state_.journal_seq = *seq;
    for (auto& e : applied.events) publish_event(e);
    publish_state();
    return std::nullopt;
  }

  void publish_event(proto::RefereeEvent e) {
    e.seq = ++event_seq_;
    e.stamp_ns = wall_ns();
    spdlog::info("event {}: part {} zone {} points {}{}", e.type, e.part_id.value_or(0),
                 e.zone.value_or("-"), e.points, e.reason ? " (" + *e.reason + ")" : "");
    send_topic_message(pub_, proto::RefereeEvent::kTopic, proto::encode(e));
  }

  void publish_state() {
    auto msg = to_proto(state_);
    msg.seq = ++state_seq_;
    msg.stamp_ns = wall_ns();
    send_topic_message(pub_, proto::RefereeState::kTopic, proto::encode(msg));
    notify::status(fmt::format("trial {} round {} run {} {}, score {}", state_.trial_id,
                               state_.round, state_.run, state_.run_active ? "running" : "stopped",
                               state_.score()));
  }

  proto::CommandReply on_command(const proto::CommandRequest& r) {
    auto reply = make_reply(r);
    const auto& args = r.args;
    const auto t = wall_ns();
    const std::string by = string_arg(args, "by").empty() ? "operator" : string_arg(args, "by");
    std::optional<ChangeBody> body;
    if (r.command == "status") {
      reply.result = proto::to_json_doc(to_proto(state_));
      reply.result["bad_messages"] = bad_.to_json();
      reply.result["commands"] = {{"requests", commands_->stats().requests},
                                  {"malformed", commands_->stats().malformed},
                                  {"denied", commands_->stats().denied}};
      return reply;
    } else if (r.command == "score") {
      body = ManualScore{t, int_arg(args, "delta", 0), string_arg(args, "reason"), by};
    } else if (r.command == "reset_run") {
      body = ResetRun{t, by};
    } else if (r.command == "start_trial") {
      body = TrialStarted{t, int_arg(args, "trial_id", 0), int_arg(args, "round", state_.round)};
    } else if (r.command == "stop_trial") {
      body = TrialStopped{t};
    } else if (r.command == "start_run") {
      body = RunStarted{t, state_.trial_id, int_arg(args, "round", state_.round),
                        int_arg(args, "run", 0), draw_arg(args)};
    } else if (r.command == "stop_run") {
      body = RunStopped{t};
    } else if (r.command == "set_round") {
      body = RoundSet{t, int_arg(args, "round", 0)};
    } else if (r.command == "next_round") {
      body = RoundSet{t, state_.round + 1};
    } else {
      return make_error_reply(r.id, "unknown command '" + r.command +
                                        "' (referee knows: status, score, reset_run, "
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

  ServiceOptions options_;
  Context ctx_;
  State state_;
  std::unique_ptr<Journal> journal_;
  zmq::context_t zctx_;
  zmq::socket_t det_, clock_, pub_;
  std::unique_ptr<CommandServer> commands_;
  BadInput bad_;
  std::uint64_t state_seq_ = 0, event_seq_ = 0;
};

}  // namespace

int run_service(const ServiceOptions& options, const Field& field, const Rules& rules) {
  Service service(options, field, rules);
  return service.run();
}

}  // namespace raf::referee
