// raf-referee: the match service, its history, and offline re-scoring.
//   raf-referee [--config DIR] [--journal FILE] [--curve-key FILE --allow FILE...]
//   raf-referee history [--journal FILE] [--json]
//   raf-referee --replay FILE.jsonl --round N --parts ID:TYPE,... [--machine-delay-s S]
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <fstream>
#include <iostream>

#include "raf/auth.hpp"
#include "raf/command_server.hpp"
#include "raf/json_file.hpp"
#include "raf/referee/history.hpp"
#include "raf/referee/journal.hpp"
#include "raf/referee/replay.hpp"
#include "raf/referee/service.hpp"
#include "raf/runtime.hpp"

namespace {

using namespace raf;
using namespace raf::referee;

struct Flags {
  CommonOptions common;
  std::string journal;
  bool new_journal = false;
  std::string detections, clock, pub, cmd;
  std::vector<std::string> cameras;
  std::string tracking;
  std::string curve_key;
  std::vector<std::string> allow;
  bool insecure = false;
  std::optional<double> machine_delay_s, dwell_s;
  std::string replay;
  int round = 0;
  std::string parts;
  bool history_json = false;
};

struct Loaded {
  Field field;
  Rules rules;
  Json services;  // the "referee" and "zmq" objects of services.json
};

Result<Loaded> load_config(const Flags& flags) {
  const auto dir = find_config_dir(flags.common.config_dir);
  auto field = load_field(dir / "field.json");
  if (!field) return field.error();
  auto rules = load_rules(dir / "rules.json");
  if (!rules) return rules.error();
  auto services = load_json_file(dir / "services.json");
  if (!services) return services.error();
  if (!services->is_object())
    return make_error((dir / "services.json").string() + ": expected an object");
  if (flags.machine_delay_s) rules->machine_processing_delay_s = *flags.machine_delay_s;
  if (flags.dwell_s) rules->placement_dwell_s = *flags.dwell_s;
  return Loaded{std::move(*field), std::move(*rules), std::move(*services)};
}

// A flag, else the config's string, else the default; a config value that is
// not a string is an error naming the key.
std::string pick(const std::string& flag, const Json& section, const char* key,
                 const std::string& fallback) {
  // The config is checked even when a flag overrides it: it is wrong either way.
  if (section.is_object() && section.contains(key) && !section[key].is_string())
    throw KeyError{std::string("referee.") + key,
                   std::string("expected a string, got ") + section[key].type_name()};
  if (!flag.empty()) return flag;
  if (section.is_object() && section.contains(key)) return section[key].get<std::string>();
  return fallback;
}

// referee.state_republish_s: the contract is a full state at least once a
// second, and more often than 10 Hz is a flood.
double republish_s(const Json& referee) {
  if (!referee.contains("state_republish_s")) return 1.0;
  const Json& v = referee["state_republish_s"];
  if (!v.is_number())
    throw KeyError{"referee.state_republish_s",
                   std::string("expected a number, got ") + v.type_name()};
  const double s = v.get<double>();
  if (!(s >= 0.1 && s <= 1.0))
    throw KeyError{"referee.state_republish_s", "must be 0.1..1 (seconds), got " + v.dump()};
  return s;
}

// referee.cameras: the detections endpoints of several cameras, fused.
std::vector<std::string> camera_list(const Json& referee) {
  if (!referee.contains("cameras")) return {};
  const Json& list = referee["cameras"];
  std::vector<std::string> out;
  if (!list.is_array() || list.size() > 8)
    throw KeyError{"referee.cameras", "expected a list of at most 8 endpoints"};
  for (const auto& item : list) {
    if (!item.is_string() || item.get<std::string>().empty())
      throw KeyError{"referee.cameras", "expected endpoint strings, got " + item.dump()};
    out.push_back(item.get<std::string>());
  }
  return out;
}

Result<std::optional<CurveServerOptions>> curve_options(const Flags& flags, const Json& referee,
                                                        const Json& services) {
  const auto key_file = pick(flags.curve_key, referee, "curve_server_key", "");
  if (key_file.empty()) return command_auth(services, "referee", flags.insecure);
  auto keys = load_key_pair(key_file);
  if (!keys) return keys.error();
  CurveServerOptions curve{*keys, {}, {}};
  auto allow = flags.allow;
  if (allow.empty() && referee.contains("curve_allow") && referee["curve_allow"].is_string()) {
    allow.push_back(referee["curve_allow"].get<std::string>());
  }
  for (const auto& file : allow) {
    auto listed = load_public_keys(file);
    if (!listed) return listed.error();
    curve.allowed_clients.insert(curve.allowed_clients.end(), listed->begin(), listed->end());
  }
  if (curve.allowed_clients.empty()) {
    spdlog::warn("CurveZMQ on with an empty allow-list: every command will be refused");
  }
  return std::optional<CurveServerOptions>{curve};
}

int run_replay(const Flags& flags, const Loaded& cfg) {
  if (flags.round < 1 || flags.round > 3) {
    spdlog::error("--replay needs --round 1, 2 or 3");
    return 2;
  }
  auto draw = parse_parts_spec(flags.parts);
  if (!draw) {
    spdlog::error("{}", draw.error().message);
    return 2;
  }
  std::istream* in = &std::cin;
  std::ifstream file;
  if (flags.replay != "-") {
    file.open(flags.replay);
    if (!file) {
      spdlog::error("{}: cannot open", flags.replay);
      return 1;
    }
    in = &file;
  }
  std::vector<std::string> lines;
  for (std::string line; std::getline(*in, line);) lines.push_back(line);
  auto result = replay(lines, flags.round, *draw, Context{cfg.field, cfg.rules});
  for (const auto& e : result.errors) spdlog::warn("{}: {}", flags.replay, e);
  if (result.frames == 0) {
    spdlog::error("{}: no valid detections line", flags.replay);
    return 1;
  }
  std::cout << replay_report(result).dump() << "\n";
  return 0;
}

int run_history(const std::string& journal_file, bool as_json, const Rules& rules) {
  if (!std::filesystem::exists(journal_file)) {
    spdlog::error("{}: no journal (the referee has not run with it yet)", journal_file);
    return 1;
  }
  auto journal = Journal::open(journal_file);
  if (!journal) {
    spdlog::error("{}", journal.error().message);
    return 1;
  }
  auto trials = (*journal)->history();
  if (!trials) {
    spdlog::error("{}", trials.error().message);
    return 1;
  }
  const History history = summarize(std::move(*trials), rules.tie_break);
  if (as_json) {
    std::cout << history_to_json(history).dump(2) << "\n";
  } else {
    std::cout << history_to_text(history);
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"raf-referee: scores the Robot@Factory 4.0 match from the camera's detections"};
  Flags flags;
  add_common_options(app, flags.common);
  app.add_option("--journal", flags.journal,
                 "SQLite journal (default: services.json referee.journal)");
  app.add_flag("--new-journal", flags.new_journal,
               "Start a new journal when the file is empty or not a referee journal (it is "
               "kept beside, renamed); without it such a file is refused");
  app.add_option("--detections", flags.detections, "Detections endpoint to connect to");
  app.add_option("--camera", flags.cameras,
                 "A camera's detections endpoint (repeatable: the cameras are fused)");
  app.add_option("--tracking", flags.tracking,
                 "auto (default), kalman (the referee's fused track) or camera (the cameras' own)");
  app.add_option("--clock", flags.clock, "clock.run endpoint to connect to");
  app.add_option("--pub", flags.pub, "Endpoint to publish referee.state and referee.event on");
  app.add_option("--cmd", flags.cmd, "Command (ROUTER) endpoint to bind");
  app.add_option("--curve-key", flags.curve_key,
                 "Server key pair file (raf-ctl keygen): turns CurveZMQ on for commands");
  app.add_option("--allow", flags.allow, "File of allowed client public keys (repeatable)");
  app.add_flag("--insecure", flags.insecure, "Commands open to anyone, without keys (tests only)");
  app.add_option("--machine-delay-s", flags.machine_delay_s,
                 "Machine processing delay (default: rules.json)");
  app.add_option("--dwell-s", flags.dwell_s, "Placement dwell (default: rules.json)");
  app.add_option("--replay", flags.replay,
                 "Re-score recorded detections (JSON lines, '-' for stdin) and exit");
  app.add_option("--round", flags.round, "Round of the replayed run (1-3)");
  app.add_option("--parts", flags.parts, "Draw of the replayed run, e.g. 40:B,41:G,42:G,43:R");
  app.fallthrough();  // before the subcommand, which inherits it: "history --journal F"
  auto* history = app.add_subcommand("history", "List past trials and runs with their scores");
  history->add_flag("--json", flags.history_json, "As JSON");
  CLI11_PARSE(app, argc, argv);
  // Logs on stderr: stdout carries the replay's JSON and the history.
  spdlog::set_default_logger(spdlog::stderr_color_mt("referee"));
  if (!setup_logging(flags.common.log_level)) {
    std::cerr << "bad --log-level " << flags.common.log_level << "\n";
    return 2;
  }
  auto cfg = load_config(flags);
  if (!cfg) {
    spdlog::error("{}", cfg.error().message);
    return 2;  // a configuration error, like a bad flag
  }
  const Json referee = cfg->services.value("referee", Json::object());
  ServiceOptions options;
  std::string journal;
  try {
    if (!referee.is_object()) throw KeyError{"referee", "expected an object"};
    journal = pick(flags.journal, referee, "journal", "var/referee.sqlite");
    options.detections_connect =
        pick(flags.detections, referee, "detections_connect", options.detections_connect);
    options.clock_connect = pick(flags.clock, referee, "clock_connect", options.clock_connect);
    options.pub_bind = pick(flags.pub, referee, "pub_bind", options.pub_bind);
    options.cmd_bind = pick(flags.cmd, referee, "cmd_bind", options.cmd_bind);
    options.state_republish_s = republish_s(referee);
    options.cameras_connect = flags.cameras.empty() ? camera_list(referee) : flags.cameras;
    options.tracking = pick(flags.tracking, referee, "tracking", options.tracking);
    if (options.tracking != "auto" && !tracking_from_string(options.tracking))
      throw KeyError{"referee.tracking",
                     "expected auto, kalman or camera, got " + options.tracking};
    (void)pick("", referee, "curve_server_key", "");
    (void)pick("", referee, "curve_allow", "");
  } catch (const KeyError& e) {
    spdlog::error("services.json: {}: {}", e.key, e.reason);
    return 2;
  }
  auto zmq = ZmqSettings::parse(cfg->services.value("zmq", Json()));
  if (!zmq) {
    spdlog::error("services.json: {}", zmq.error().message);
    return 2;
  }
  options.zmq = *zmq;
  if (!flags.replay.empty()) return run_replay(flags, *cfg);
  if (*history) return run_history(journal, flags.history_json, cfg->rules);

  options.journal = journal;
  options.new_journal = flags.new_journal;
  if (referee.contains("max_frame_age_s")) {
    const auto& age = referee["max_frame_age_s"];
    if (!age.is_number() || age.get<double>() <= 0 || age.get<double>() > 60) {
      spdlog::error("services.json: referee.max_frame_age_s: expected seconds in (0, 60]");
      return 2;
    }
    options.frame_time.max_age_ns = static_cast<std::int64_t>(age.get<double>() * 1e9);
  }
  auto curve = curve_options(flags, referee, cfg->services);
  if (!curve) {
    spdlog::error("{}", curve.error().message);
    return 2;
  }
  options.curve = *curve;
  install_shutdown_handlers();
  return run_service(options, cfg->field, cfg->rules);
}
