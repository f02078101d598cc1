#include "raf/clock/service.hpp"

#include <spdlog/spdlog.h>

#include <sys/random.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <set>

#include "raf/clock/display_state.hpp"
#include "raf/field.hpp"
#include "raf/notify.hpp"
#include "raf/runtime.hpp"

namespace raf::clock {

namespace {

constexpr std::int64_t kMsNs = 1'000'000;
constexpr std::int64_t kTickPeriodNs = 1'000'000'000;  // clock.run "tick": late joiners
constexpr int kRobotBatch = 256;                       // datagrams read per loop iteration
constexpr int kRobotReceiveBuffer = 1 << 20;

Result<Json> load(const std::filesystem::path& file) {
  return load_json_file(file);
}

// A trial's draw seed from the OS's random source (getrandom, blocking
// only until the kernel's pool is first initialised), so that no draw can be
// known before its trial starts.
Result<std::uint64_t> os_random_seed() {
  std::uint64_t seed = 0;
  auto* bytes = reinterpret_cast<unsigned char*>(&seed);
  std::size_t got = 0;
  while (got < sizeof seed) {
    const ssize_t n = ::getrandom(bytes + got, sizeof seed - got, 0);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) return make_error(std::string("getrandom: ") + std::strerror(errno));
    got += static_cast<std::size_t>(n);
  }
  return seed;
}

// config/teams.json; an event without the file has no teams (a trial's team
// is then refused, a trial without one is not).
Result<Teams> load_teams_if_any(const std::filesystem::path& file) {
  std::error_code ec;
  if (!std::filesystem::exists(file, ec)) return Teams{};
  return load_teams(file);
}

std::filesystem::path resolve(const std::filesystem::path& config_dir, const std::string& p) {
  std::filesystem::path path(p);
  return path.is_absolute() ? path : config_dir / path;
}

// What a display shows apart from the moving times: a change of it is sent at once.
std::string content_key(proto::ClockState d) {
  d.seq = 0;
  d.stamp_ns = 0;
  d.trial_left_s = 0;
  d.run_time_s = 0;
  return proto::encode(d);
}

// The command socket's keys: the clock section's own files when it names
// them, else the keys folder (raf/auth.hpp).
Result<std::optional<CurveServerOptions>> load_curve(const ServiceOptions& options,
                                                     const ServiceConfig& s) {
  const auto& config_dir = options.config_dir;
  if (s.curve_server_keys.empty()) {
    auto services = load(config_dir / "services.json");
    if (!services) return services.error();
    return command_auth(*services, "clock", options.insecure);
  }
  auto keys = load_key_pair(resolve(config_dir, s.curve_server_keys));
  if (!keys) return keys.error();
  CurveServerOptions curve{*keys, {}, {}};
  if (!s.curve_allowed_clients.empty()) {
    auto allowed = load_public_keys(resolve(config_dir, s.curve_allowed_clients));
    if (!allowed) return allowed.error();
    curve.allowed_clients = *allowed;
  }
  return std::optional<CurveServerOptions>{curve};
}

// The clock's key for signing the display datagrams (nullopt: insecure, and
// the datagrams go unsigned, which displays refuse unless insecure too).
Result<std::optional<SigningKey>> load_display_key(const ServiceOptions& options) {
  auto services = load(options.config_dir / "services.json");
  if (!services) return services.error();
  auto auth = auth_settings(*services, options.insecure, "the display datagrams are unsigned,");
  if (!auth) return auth.error();
  return clock_signing_key(*auth);
}

// The command's arguments, refusing keys it does not take (a typo must not
// look like a success).
std::optional<std::string> unknown_argument(const proto::CommandRequest& r,
                                            const std::set<std::string>& known) {
  if (!r.args.is_object()) return "args must be an object";
  for (const auto& [key, value] : r.args.items())
    if (!known.count(key)) return "unknown argument '" + key + "' for " + r.command;
  return std::nullopt;
}

// Rounds are small; trial ids stay within what a browser's JavaScript
// number holds exactly (2^53 - 1), so the web view shows the real id.
constexpr std::int64_t kMaxRoundArg = 1000;
constexpr std::int64_t kMaxTrialId = (std::int64_t{1} << 53) - 1;

// An optional integer argument in [lo, hi]; an error when present but not an
// integer or out of range (never truncated: 4294967299 is not round 3).
template <class T>
std::optional<std::string> optional_integer(const proto::CommandRequest& r, const std::string& key,
                                            std::int64_t lo, std::int64_t hi,
                                            std::optional<T>& out) {
  if (!r.args.is_object() || !r.args.contains(key)) return std::nullopt;
  auto value = json_integer_in(r.args[key], lo, hi);
  if (!value)
    return r.command + ": args." + key + " must be an integer in " + std::to_string(lo) + ".." +
           std::to_string(hi);
  out = static_cast<T>(*value);
  return std::nullopt;
}

}  // namespace

Result<ClockService::Parsed> ClockService::parse_config(const ServiceOptions& options) {
  const auto& dir = options.config_dir;
  auto rules_json = load(dir / "rules.json");
  if (!rules_json) return rules_json.error();
  auto rules = parse_rules(*rules_json, (dir / "rules.json").string());
  if (!rules) return rules.error();
  auto services_json = load(dir / "services.json");
  if (!services_json) return services_json.error();
  auto service = parse_services(*services_json, (dir / "services.json").string());
  if (!service) return service.error();
  auto zmq = ZmqSettings::parse(services_json->value("zmq", Json()));
  if (!zmq) return make_error((dir / "services.json").string() + ": " + zmq.error().message);
  auto field = load_field(dir / "field.json");
  if (!field) return field.error();

  auto teams = load_teams_if_any(dir / "teams.json");
  if (!teams) return teams.error();
  const auto fixed = options.seed ? options.seed : service->draw_seed;
  ClockConfig cfg{*rules, fixed.value_or(0), "", fixed.has_value(), *teams};
  if (!options.fixed_draw.empty()) {
    std::string letters;
    for (const auto& [letter, type] : rules->types) letters += letter;
    const auto& ids = rules->incoming_part_ids;
    if (options.fixed_draw.size() != ids.size() ||
        options.fixed_draw.find_first_not_of(letters) != std::string::npos)
      return make_error("--fixed-draw: expected " + std::to_string(ids.size()) + " letters of " +
                        letters + " (slot 1 first), got '" + options.fixed_draw + "'");
    cfg.fixed_draw = options.fixed_draw;
  }
  if (!options.journal.empty()) service->journal = options.journal;
  return Parsed{cfg, *service, layout_from_field(*field), *zmq};
}

Status ClockService::check_config(const ServiceOptions& options) {
  auto parsed = parse_config(options);
  if (!parsed) return parsed.error();
  // The keys are configuration too: missing ones are said before anything starts.
  if (auto curve = load_curve(options, parsed->service); !curve) return curve.error();
  if (auto key = load_display_key(options); !key) return key.error();
  return Ok{};
}

Result<std::unique_ptr<ClockService>> ClockService::create(const ServiceOptions& options) {
  auto parsed = parse_config(options);
  if (!parsed) return parsed.error();
  std::unique_ptr<ClockService> svc(
      new ClockService(parsed->rules, parsed->service, parsed->layout, options));
  svc->zmq_ = parsed->zmq;
  if (auto st = svc->resume_from_journal(); !st) return st.error();
  if (auto st = svc->open_sockets(); !st) return st.error();
  return svc;
}

ClockService::ClockService(ClockConfig rules, ServiceConfig service, SlotLayout layout,
                           const ServiceOptions& options)
    : clock_(std::move(rules)),
      service_(std::move(service)),
      layout_(std::move(layout)),
      options_(options),
      time_(*options.time),
      boot_id_(current_boot_id()),
      ctx_(1) {}

TimeAnchor ClockService::anchor_now() const {
  return {time_.wall_ns(), time_.mono_ns(), boot_id_};
}

Status ClockService::resume_from_journal() {
  auto journal = Journal::open(service_.journal);
  if (!journal) return journal.error();
  journal_.emplace(std::move(*journal));
  auto last = journal_->last();
  if (!last) return last.error();
  if (!last->has_value()) {
    spdlog::info("journal {}: empty, a fresh clock", service_.journal);
    return Ok{};
  }
  const auto& entry = **last;
  Recovered r = recover(entry.after, entry.at, anchor_now());
  state_ = r.state;
  const auto now = time_.mono_ns();
  spdlog::warn(
      "resumed from journal {} (row {}, after '{}'): trial {} {}, round {}, run {} {}, "
      "trial left {:.1f} s, run time {:.1f} s; {}",
      service_.journal, entry.seq, entry.change, state_.trial_id,
      state_.trial_active ? "running" : "stopped", state_.round, state_.run,
      state_.run_active ? "running" : "stopped", clock_.trial_left_s(state_, now),
      clock_.run_time_s(state_, now), r.note);
  return Ok{};
}

Status ClockService::open_sockets() {
  try {
    pub_.emplace(make_socket(ctx_, zmq::socket_type::pub, zmq_));
    pub_->bind(service_.pub_bind);
    referee_sub_.emplace(make_socket(ctx_, zmq::socket_type::sub, zmq_));
    referee_sub_->set(zmq::sockopt::subscribe, proto::RefereeState::kTopic);
    referee_sub_->connect(service_.referee_connect);
  } catch (const zmq::error_t& e) {
    return make_error("clock ZeroMQ sockets (" + service_.pub_bind + ", " +
                      service_.referee_connect + "): " + e.what());
  }
  auto curve = load_curve(options_, service_);
  if (!curve) return curve.error();
  if (auto key = load_display_key(options_); key)
    display_key_ = *key;
  else
    return key.error();
  CommandServerOptions cmd{service_.cmd_bind, zmq_, *curve};
  auto server = CommandServer::create(ctx_, cmd);
  if (!server) return server.error();
  commands_ = std::move(*server);

  auto robot = UdpSocket::bind(service_.robot_udp_bind, clock_.config().rules.robot_protocol.port);
  if (!robot) return make_error("robot protocol socket: " + robot.error().message);
  robot_udp_.emplace(std::move(*robot));
  // Room for a burst while the loop is busy elsewhere (the kernel caps it).
  (void)robot_udp_->set_receive_buffer(kRobotReceiveBuffer);
  auto display = UdpSocket::bind("0.0.0.0", 0);
  if (!display) return make_error("display socket: " + display.error().message);
  display_udp_.emplace(std::move(*display));
  if (service_.broadcast.mode == BroadcastMode::Broadcast) {
    if (auto st = display_udp_->enable_broadcast(); !st) return st.error();
  }
  std::string dests;
  for (const auto& d : service_.broadcast.destinations())
    dests += " " + d.address + ":" + std::to_string(d.port);
  spdlog::info(
      "raf-clock: commands on {}, clock.run on {}, referee from {}, robots on udp {}:{}, "
      "display {} to{} at {} Hz, {}",
      commands_->endpoint(), service_.pub_bind, service_.referee_connect, service_.robot_udp_bind,
      robot_udp_->local_port(), to_string(service_.broadcast.mode), dests,
      service_.broadcast.rate_hz,
      clock_.config().fixed_seed ? "FIXED draw seed (rehearsal)"
                                 : "draw seed from the OS's random source at each trial");
  if (clock_.config().fixed_seed)
    spdlog::warn(
        "REHEARSAL: fixed draw seed {}: the draws can be known in advance (every "
        "display says so)",
        clock_.config().draw_seed);
  if (!clock_.config().fixed_draw.empty())
    spdlog::warn("REHEARSAL: fixed draw {} for every run", clock_.config().fixed_draw);
  return Ok{};
}

int ClockService::run() {
  notify::ready(fmt::format("commands on {}, clock.run on {}, robots on udp port {}",
                            commands_->endpoint(), service_.pub_bind, robot_udp_->local_port()));
  while (!shutdown_requested()) {
    notify::watchdog();
    step();
  }
  spdlog::info("raf-clock: stopping ({} robot requests, {} errors, {} datagrams)",
               counters_.robot_requests, counters_.robot_errors, counters_.datagrams_sent);
  notify::stopping(fmt::format("stopping after {} robot requests", counters_.robot_requests));
  return 0;
}

void ClockService::step(std::chrono::milliseconds max_wait) {
  apply_change(Tick{});
  poll_once(max_wait);
  broadcast_if_due();
  if (time_.mono_ns() >= next_tick_mono_) publish_tick();
}

std::string ClockService::command_endpoint() const {
  return commands_->endpoint();
}

void ClockService::poll_once(std::chrono::milliseconds max_wait) {
  const std::int64_t until_broadcast =
      std::max<std::int64_t>(0, next_broadcast_mono_ - time_.mono_ns());
  // At most max_wait (100 ms in the service: a stop is seen quickly).
  const auto timeout = std::chrono::milliseconds(
      std::clamp<std::int64_t>(until_broadcast / kMsNs, 0, max_wait.count()));
  zmq::pollitem_t items[] = {{commands_->socket().handle(), 0, ZMQ_POLLIN, 0},
                             {referee_sub_->handle(), 0, ZMQ_POLLIN, 0},
                             {nullptr, robot_udp_->fd(), ZMQ_POLLIN, 0}};
  try {
    zmq::poll(items, 3, timeout);
  } catch (const zmq::error_t& e) {
    if (e.num() != EINTR) spdlog::error("poll: {}", e.what());
    return;
  }
  if (items[0].revents & ZMQ_POLLIN)
    commands_->serve(std::chrono::milliseconds(0),
                     [this](const proto::CommandRequest& r) { return handle_command(r); });
  if (items[1].revents & ZMQ_POLLIN) read_referee();
  if (items[2].revents & ZMQ_POLLIN) read_robots();
}

void ClockService::read_referee() {
  for (int i = 0; i < 100; ++i) {
    auto got = recv_topic_message(*referee_sub_, std::chrono::milliseconds(0));
    if (got.status == RecvStatus::Timeout) return;
    if (got.status == RecvStatus::BadFrames) {
      if (counters_.referee_bad_messages++ == 0)
        spdlog::warn("referee: a message with {} frames dropped (counted)", got.frames);
      continue;
    }
    auto d = proto::decode<proto::RefereeState>(got.message.body);
    if (!d) {
      if (counters_.referee_bad_messages++ == 0)
        spdlog::warn("referee: undecodable state dropped (counted): {}", d.error().message);
      continue;
    }
    ++counters_.referee_states;
    referee_ = std::move(*d);
    referee_seen_mono_ = time_.mono_ns();
  }
}

RobotView ClockService::robot_view(std::int64_t now) const {
  RobotView v;
  v.run_active = state_.run_active;
  v.seconds_left = clock_.trial_left_s(state_, now);
  const bool live = referee_ && referee_matches(state_, *referee_);
  v.board = make_board(Clock::incoming_letters(state_), live ? &referee_->parts : nullptr, layout_,
                       clock_.config().rules.robot_protocol.empty_slot);
  return v;
}

void ClockService::read_robots() {
  // A bounded batch, so that a flood cannot starve the other sockets; and a
  // budget per address, so that one address cannot take the answers (and
  // the receive buffer) from the other robots: over budget a request costs
  // only its read.
  for (int i = 0; i < kRobotBatch; ++i) {
    auto dg = robot_udp_->receive(std::chrono::milliseconds(0), 2048);
    if (!dg) return;
    ++counters_.robot_requests;
    if (!robot_budget_.allow(dg->from.address, time_.mono_ns())) {
      ++counters_.robot_throttled;
      continue;
    }
    auto answer = answer_robot(dg->data, robot_view(time_.mono_ns()),
                               clock_.config().rules.robot_protocol, dg->truncated);
    if (answer.is_error()) {
      ++counters_.robot_errors;
      spdlog::debug("robot {}:{}: {} request ({} bytes) -> {}", dg->from.address, dg->from.port,
                    to_string(answer.kind), dg->data.size(), answer.text);
    }
    if (auto st = robot_udp_->send_to(dg->from, answer.text); !st)
      spdlog::debug("robot answer: {}", st.error().message);
  }
}

std::optional<std::string> ClockService::apply_change(const Change& change) {
  const std::int64_t now = time_.mono_ns();
  Outcome out = clock_.apply(state_, change, now);
  if (out.error) return out.error;
  if (!out.changed()) return std::nullopt;
  // Journal first: what was published must survive a kill -9.
  if (auto st = journal_->append(change_name(change), state_, out.state, anchor_now()); !st) {
    spdlog::error("{}: {}", change_name(change), st.error().message);
    return "journal write failed, change not applied: " + st.error().message;
  }
  state_ = out.state;
  for (const auto& e : out.events) publish_event(e);
  next_broadcast_mono_ = 0;  // a change goes to the displays at once
  return std::nullopt;
}

void ClockService::publish_event(const ClockEvent& event) {
  proto::ClockRun m = make_run_message(clock_, state_, event, time_.mono_ns());
  m.seq = ++run_seq_;
  m.stamp_ns = time_.wall_ns();
  send_topic_message(*pub_, proto::ClockRun::kTopic, proto::encode(m));
  spdlog::info("clock.run {}: trial {} round {} run {} ({}){}", m.event, m.trial_id, m.round, m.run,
               event.reason, m.draw.empty() ? "" : " draw " + Clock::incoming_letters(state_));
}

void ClockService::publish_tick() {
  const std::int64_t now = time_.mono_ns();
  proto::ClockRun m = make_run_message(clock_, state_, std::nullopt, now);
  m.seq = ++run_seq_;
  m.stamp_ns = time_.wall_ns();
  send_topic_message(*pub_, proto::ClockRun::kTopic, proto::encode(m));
  next_tick_mono_ = now + kTickPeriodNs;
  notify::status(fmt::format("trial {} round {} {}, run {} {}", state_.trial_id, state_.round,
                             state_.trial_active ? "running" : "stopped", state_.run,
                             state_.run_active ? "running" : "stopped"));
}

void ClockService::broadcast_if_due() {
  const std::int64_t now = time_.mono_ns();
  const auto display = make_display_state(clock_, state_, referee_, now);
  const std::string key = content_key(display);
  if (now < next_broadcast_mono_ && key == last_display_key_) return;
  last_display_key_ = key;
  broadcast(display);
  const auto period = static_cast<std::int64_t>(1e9 / service_.broadcast.rate_hz);
  // On a fixed grid, so that a loop woken late (a loaded machine, a flood)
  // does not lower the rate; a change sent at once, or a loop more than a
  // period behind, starts the grid anew.
  const bool on_grid = next_broadcast_mono_ > 0 && now >= next_broadcast_mono_ &&
                       now - next_broadcast_mono_ < period;
  next_broadcast_mono_ = on_grid ? next_broadcast_mono_ + period : now + period;
}

void ClockService::broadcast(const proto::ClockState& display) {
  proto::ClockState d = display;
  d.seq = ++display_seq_;
  d.stamp_ns = time_.wall_ns();
  auto bytes = encode_datagram(d, display_key_ ? kSignatureTrailerBytes : 0);
  if (!bytes) {
    spdlog::error("display datagram not sent: {}", bytes.error().message);
    return;
  }
  // Signed, so that nobody else on the network can show a display anything.
  if (display_key_) *bytes = sign_datagram(kClockDisplayDomain, *bytes, *display_key_);
  for (const auto& to : service_.broadcast.destinations()) {
    if (auto st = display_udp_->send_to({to.address, to.port}, *bytes); !st) {
      ++counters_.datagram_send_errors;
      if (!send_error_logged_)
        spdlog::warn("display datagram: {} (logged once)", st.error().message);
      send_error_logged_ = true;
    } else {
      ++counters_.datagrams_sent;
    }
  }
}

Json ClockService::status_json(std::int64_t now) const {
  const Json draw = state_.draw;
  const double spacing = clock_.config().rules.spacing_s(state_.round);
  double wait = 0;
  if (spacing > 0 && state_.last_run_start_ns && state_.trial_active)
    wait = std::max(0.0, spacing - static_cast<double>(now - *state_.last_run_start_ns) / 1e9);
  Json referee = {{"seen", referee_.has_value()}};
  if (referee_) {
    referee["age_s"] = static_cast<double>(now - referee_seen_mono_) / 1e9;
    referee["describes_this_run"] = referee_matches(state_, *referee_);
    referee["score"] = referee_->score;
  }
  const Board board = robot_view(now).board;
  return {{"trial_id", state_.trial_id},
          {"round", state_.round},
          {"run", state_.run},
          {"trial_active", state_.trial_active},
          {"trial_expired", state_.trial_expired},
          {"run_active", state_.run_active},
          {"trial_elapsed_s", clock_.trial_elapsed_s(state_, now)},
          {"trial_left_s", clock_.trial_left_s(state_, now)},
          {"run_time_s", clock_.run_time_s(state_, now)},
          {"next_run_start_wait_s", wait},
          {"incoming", Clock::incoming_letters(state_)},
          {"draw", draw},
          {"board",
           {{"IWP", board.incoming},
            {"OWP", board.outgoing},
            {"MAP", board.machine_a},
            {"MBP", board.machine_b}}},
          {"team", state_.team},
          {"draw_seed", std::to_string(state_.trial_seed)},
          {"rehearsal", state_.rehearsal},
          {"referee", referee},
          {"robot",
           {{"requests", counters_.robot_requests},
            {"errors", counters_.robot_errors},
            {"throttled", counters_.robot_throttled}}},
          {"display",
           {{"seq", display_seq_},
            {"sent", counters_.datagrams_sent},
            {"signed", display_key_.has_value()},
            {"send_errors", counters_.datagram_send_errors}}},
          {"journal", service_.journal}};
}

proto::CommandReply ClockService::handle_command(const proto::CommandRequest& r) {
  static const std::set<std::string> kNone;
  std::optional<Change> change;
  std::set<std::string> known = kNone;
  if (r.command == "start_trial") {
    known = {"round", "trial_id", "team"};
    StartTrial c;
    if (r.args.is_object() && r.args.contains("team")) {
      if (!r.args["team"].is_string())
        return make_error_reply(r.id, "start_trial: args.team must be a string (a teams.json id)");
      c.team = r.args["team"].get<std::string>();
    }
    if (!clock_.config().fixed_seed && !state_.trial_active) {
      auto seed = os_random_seed();
      if (!seed) return make_error_reply(r.id, "start_trial: " + seed.error().message);
      c.seed = *seed;
    }
    if (auto bad = optional_integer(r, "round", 1, kMaxRoundArg, c.round))
      return make_error_reply(r.id, *bad);
    if (auto bad = optional_integer(r, "trial_id", 1, kMaxTrialId, c.trial_id))
      return make_error_reply(r.id, *bad);
    if (!c.trial_id && state_.trial_id >= kMaxTrialId)
      return make_error_reply(r.id, "start_trial: the trial ids are used up; give args.trial_id");
    change = c;
  } else if (r.command == "stop_trial") {
    change = StopTrial{};
  } else if (r.command == "start_run") {
    known = {"round"};
    StartRun c;
    if (auto bad = optional_integer(r, "round", 1, kMaxRoundArg, c.round))
      return make_error_reply(r.id, *bad);
    change = c;
  } else if (r.command == "stop_run") {
    change = StopRun{};
  } else if (r.command == "next_round") {
    change = NextRound{};
  } else if (r.command == "set_round") {
    known = {"round"};
    std::optional<int> round;
    if (auto bad = optional_integer(r, "round", 1, kMaxRoundArg, round))
      return make_error_reply(r.id, *bad);
    if (!round) return make_error_reply(r.id, "set_round needs args.round, an integer (1..3)");
    change = SetRound{*round};
  } else if (r.command != "status") {
    return make_error_reply(r.id, "unknown command '" + r.command +
                                      "' (known: start_trial, stop_trial, start_run, stop_run, "
                                      "set_round, next_round, status)");
  }
  if (auto bad = unknown_argument(r, known)) return make_error_reply(r.id, *bad);
  if (change) {
    if (auto why = apply_change(*change)) {
      spdlog::info("command {} refused: {}", r.command, *why);
      auto reply = make_error_reply(r.id, *why);
      reply.result = status_json(time_.mono_ns());
      return reply;
    }
    spdlog::info("command {} done", r.command);
  }
  auto reply = make_reply(r);
  reply.result = status_json(time_.mono_ns());
  return reply;
}

}  // namespace raf::clock
