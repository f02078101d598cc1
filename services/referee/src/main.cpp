// raf-referee: the match service, its history, and offline re-scoring.
//   raf-referee [--config DIR] [--journal FILE] [--curve-key FILE --allow FILE...]
//   raf-referee history [--journal FILE] [--json]
//   raf-referee standings [--journal FILE] [--csv FILE] [--json FILE]
//   raf-referee --replay PATH... [--report FILE]   re-score the record: raf-tap
//       recordings, the journal, or a folder holding them (the demo's output)
//   raf-referee --replay FILE.jsonl --round N --parts ID:TYPE,... [--machine-delay-s S]
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <fstream>
#include <iostream>

#include "raf/auth.hpp"
#include "raf/command_server.hpp"
#include "raf/json_file.hpp"
#include "raf/referee/config.hpp"
#include "raf/referee/history.hpp"
#include "raf/referee/journal.hpp"
#include "raf/referee/replay.hpp"
#include "raf/referee/service.hpp"
#include "raf/referee/standings.hpp"
#include "raf/runtime.hpp"
#include "raf/teams.hpp"

namespace {

using namespace raf;
using namespace raf::referee;

struct Flags {
  CommonOptions common;
  std::string journal;
  bool new_journal = false;
  bool journal_sync_every_change = false;
  std::string detections, clock, pub, cmd;
  std::vector<std::string> cameras;
  std::string tracking;
  std::string curve_key;
  std::vector<std::string> allow;
  bool insecure = false;
  std::optional<double> machine_delay_s, dwell_s;
  std::vector<std::string> replay;
  std::string replay_report;
  int round = 0;
  std::string parts;
  bool history_json = false;
  std::string standings_csv, standings_json;
};

struct Loaded {
  Field field;
  Rules rules;
  Teams teams;
  Json services;  // the "referee" and "zmq" objects of services.json
  RefereeConfig referee;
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
  auto referee = parse_referee_config(*services, (dir / "services.json").string());
  if (!referee) return referee.error();
  // An event without a teams file has no teams: trials are then "(no team)".
  Teams teams;
  std::error_code ec;
  if (std::filesystem::exists(dir / "teams.json", ec)) {
    auto loaded = load_teams(dir / "teams.json");
    if (!loaded) return loaded.error();
    teams = std::move(*loaded);
  }
  if (flags.machine_delay_s) rules->machine_processing_delay_s = *flags.machine_delay_s;
  if (flags.dwell_s) rules->placement_dwell_s = *flags.dwell_s;
  return Loaded{std::move(*field), std::move(*rules), std::move(teams), std::move(*services),
                std::move(*referee)};
}

// A flag when given, else the configuration's value.
std::string flag_or(const std::string& flag, const std::string& configured) {
  return flag.empty() ? configured : flag;
}

Result<std::optional<CurveServerOptions>> curve_options(const Flags& flags,
                                                        const RefereeConfig& referee,
                                                        const Json& services) {
  const auto key_file = flag_or(flags.curve_key, referee.curve_server_key);
  if (key_file.empty()) return command_auth(services, "referee", flags.insecure);
  auto keys = load_key_pair(key_file);
  if (!keys) return keys.error();
  CurveServerOptions curve{*keys, {}, {}};
  auto allow = flags.allow;
  if (allow.empty() && !referee.curve_allow.empty()) allow.push_back(referee.curve_allow);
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
  if (flags.replay.size() != 1) {
    spdlog::error("--replay with --round and --parts re-scores one recording");
    return 2;
  }
  const std::string& replay_file = flags.replay.front();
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
  if (replay_file != "-") {
    file.open(replay_file);
    if (!file) {
      spdlog::error("{}: cannot open", replay_file);
      return 1;
    }
    in = &file;
  }
  std::vector<std::string> lines;
  for (std::string line; std::getline(*in, line);) lines.push_back(line);
  auto result = replay(lines, flags.round, *draw, Context{cfg.field, cfg.rules});
  for (const auto& e : result.errors) spdlog::warn("{}: {}", replay_file, e);
  if (result.frames == 0) {
    spdlog::error("{}: no valid detections line", replay_file);
    return 1;
  }
  std::cout << replay_report(result).dump() << "\n";
  return 0;
}

// An existing journal, opened for reading its record.
Result<std::unique_ptr<Journal>> open_existing(const std::string& journal_file) {
  if (!std::filesystem::exists(journal_file))
    return make_error(journal_file + ": no journal (the referee has not run with it yet)");
  return Journal::open(journal_file);
}

// An existing journal and its trials, read once for the record's commands.
struct JournalRecord {
  std::unique_ptr<Journal> journal;  // open, for what else the command reads
  std::vector<TrialRow> trials;
};

Result<JournalRecord> read_record(const std::string& journal_file) {
  auto journal = open_existing(journal_file);
  if (!journal) return journal.error();
  auto trials = (*journal)->history();
  if (!trials) return trials.error();
  return JournalRecord{std::move(*journal), std::move(*trials)};
}

// Logs the error; the exit code it calls for.
int failed(const Error& error) {
  spdlog::error("{}", error.message);
  return exit_code(error);
}

std::vector<RunRecord> all_runs(const std::vector<TrialRow>& trials) {
  std::vector<RunRecord> runs;
  for (const auto& t : trials)
    for (const auto& r : t.runs) runs.push_back(r.run);
  return runs;
}

Status write_file(const std::string& file, const std::string& text) {
  std::ofstream out(file, std::ios::trunc);
  out << text;
  out.close();
  if (!out) return make_error(file + ": cannot write");
  return Ok{};
}

int run_standings(const Flags& flags, const std::string& journal_file, const Loaded& cfg) {
  auto record = read_record(journal_file);
  if (!record) return failed(record.error());
  const Standings standings = compute_standings(all_runs(record->trials), cfg.teams, cfg.rules);
  std::cout << standings_to_text(standings);
  if (!flags.standings_csv.empty()) {
    if (auto st = write_file(flags.standings_csv, standings_to_csv(standings)); !st)
      return failed(st.error());
  }
  if (!flags.standings_json.empty()) {
    auto st = write_file(flags.standings_json, standings_to_json(standings).dump(2) + "\n");
    if (!st) return failed(st.error());
  }
  return 0;
}

// What a --replay path holds: a journal (SQLite), or a raf-tap recording; a
// folder stands for the record files it holds (the demo's output folder).
struct RecordFiles {
  std::vector<std::string> journals, recordings;
};

Result<RecordFiles> record_files(const std::vector<std::string>& paths) {
  RecordFiles out;
  for (const auto& p : paths) {
    const std::filesystem::path path(p);
    std::error_code ec;
    if (std::filesystem::is_directory(path, ec)) {
      bool any = false;
      for (const char* name : {"detections.jsonl", "clock.jsonl", "referee.jsonl"}) {
        if (!std::filesystem::exists(path / name, ec)) continue;
        out.recordings.push_back((path / name).string());
        any = true;
      }
      if (std::filesystem::exists(path / "referee.sqlite", ec)) {
        out.journals.push_back((path / "referee.sqlite").string());
        any = true;
      }
      if (!any)
        return make_error(p +
                          ": holds no detections.jsonl, clock.jsonl, referee.jsonl "
                          "or referee.sqlite");
    } else if (path.extension() == ".sqlite") {
      out.journals.push_back(p);
    } else {
      out.recordings.push_back(p);
    }
  }
  return out;
}

std::string joined(const std::vector<std::string>& items) {
  std::string out;
  for (const auto& i : items) out += (out.empty() ? "" : " ") + i;
  return out;
}

Result<std::vector<std::string>> read_lines(const std::vector<std::string>& files) {
  std::vector<std::string> lines;
  for (const auto& f : files) {
    std::ifstream in(f);
    if (!in) return make_error(f + ": cannot open");
    for (std::string line; std::getline(in, line);) lines.push_back(line);
  }
  return lines;
}

// Prints one source's comparison; the number of runs that differ.
std::size_t report(const std::string& what, const std::vector<RunComparison>& runs, Json& out) {
  std::cout << what << "\n" << comparisons_to_text(runs);
  const auto differ = static_cast<std::size_t>(
      std::count_if(runs.begin(), runs.end(), [](const RunComparison& c) { return !c.same(); }));
  out[what] = {{"runs", comparisons_to_json(runs)}, {"different", differ}};
  return differ;
}

// Re-scores the record: the journal's own changes, and the recordings'
// detections, clock messages and manual changes; prints each run's live and
// re-scored result. Exit 0 when every run agrees, 1 when one differs.
int run_rescore(const Flags& flags, const Loaded& cfg) {
  auto files = record_files(flags.replay);
  if (!files) {
    spdlog::error("{}", files.error().message);
    return 2;
  }
  // The timings the live referee ran with, from its journal, unless flags say.
  Rules rules = cfg.rules;
  if (!flags.machine_delay_s && !flags.dwell_s) {
    for (const auto& file : files->journals) {
      auto journal = open_existing(file);
      if (!journal) continue;
      auto timings = (*journal)->timings();
      if (!timings || !*timings) continue;
      rules.machine_processing_delay_s = (*timings)->first;
      rules.placement_dwell_s = (*timings)->second;
      std::cout << "timings of " << file << ": machine delay " << rules.machine_processing_delay_s
                << " s, placement dwell " << rules.placement_dwell_s << " s\n";
    }
  }
  const Context context{cfg.field, rules};
  Json summary = Json::object();
  std::size_t differ = 0, runs = 0;
  std::vector<RunRecord> journal_live;
  for (const auto& file : files->journals) {
    auto journal = open_existing(file);
    if (!journal) {
      spdlog::error("{}", journal.error().message);
      return 1;
    }
    auto changes = (*journal)->changes();
    auto trials = (*journal)->history();
    if (!changes || !trials) {
      spdlog::error("{}", (!changes ? changes.error() : trials.error()).message);
      return 1;
    }
    journal_live = all_runs(*trials);
    const auto compared = compare_runs(journal_live, rescore_changes(*changes, context));
    differ += report("journal " + file + " (" + std::to_string(changes->size()) + " changes)",
                     compared, summary);
    runs += compared.size();
  }
  if (!files->recordings.empty()) {
    auto lines = read_lines(files->recordings);
    if (!lines) {
      spdlog::error("{}", lines.error().message);
      return 1;
    }
    const Rescored rescored = rescore_recording(*lines, context);
    for (const auto& e : rescored.errors) spdlog::warn("{}", e);
    if (rescored.frames == 0 && rescored.clock_messages == 0) {
      spdlog::error("no detections or clock.run line in {}", joined(files->recordings));
      return 1;
    }
    // The live results: the referee's events when recorded, else its journal's.
    const auto& live = rescored.live.empty() ? journal_live : rescored.live;
    const auto compared = compare_runs(live, rescored.rescored);
    differ +=
        report("recording " + joined(files->recordings) + " (" + std::to_string(rescored.frames) +
                   " frames, " + std::to_string(rescored.clock_messages) + " clock messages, " +
                   std::to_string(rescored.manual_changes) + " manual changes)",
               compared, summary);
    runs += compared.size();
  }
  std::cout << runs << " runs compared, " << differ << " different\n";
  if (!flags.replay_report.empty()) {
    if (auto st = write_file(flags.replay_report, summary.dump(2) + "\n"); !st) {
      spdlog::error("{}", st.error().message);
      return 1;
    }
  }
  return differ == 0 ? 0 : 1;
}

int run_history(const std::string& journal_file, bool as_json, const Rules& rules) {
  auto record = read_record(journal_file);
  if (!record) return failed(record.error());
  History history = summarize(std::move(record->trials), rules.tie_break);
  auto audit = record->journal->audit();
  if (!audit) return failed(audit.error());
  history.manual_changes = std::move(*audit);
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
  app.add_flag("--journal-sync-every-change", flags.journal_sync_every_change,
               "Wait for the disk at every change, moves too (slower; the default waits only "
               "for changes that cause events: bench_referee's baseline)");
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
                 "Re-score the record and exit: raf-tap recordings (detections, clock.run, "
                 "referee.event), the journal (.sqlite) or a folder holding them; prints each "
                 "run's live and re-scored result (exit 1 when one differs). With --round and "
                 "--parts: one run of recorded detections ('-' for stdin), as JSON");
  app.add_option("--report", flags.replay_report, "With --replay: the comparison as JSON too");
  app.add_option("--round", flags.round, "Round of the replayed run (1-3)");
  app.add_option("--parts", flags.parts, "Draw of the replayed run, e.g. 40:B,41:G,42:G,43:R");
  app.fallthrough();  // before the subcommand, which inherits it: "history --journal F"
  auto* history = app.add_subcommand("history", "List past trials and runs with their scores");
  history->add_flag("--json", flags.history_json, "As JSON");
  auto* standings = app.add_subcommand(
      "standings", "Standings per round and overall, with each team's statistics");
  standings->add_option("--csv", flags.standings_csv, "Write them as CSV too");
  standings->add_option("--json", flags.standings_json, "Write them as JSON too");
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
  const RefereeConfig& referee = cfg->referee;
  ServiceOptions options;
  const std::string journal = flag_or(flags.journal, referee.journal);
  options.detections_connect = flag_or(flags.detections, referee.detections_connect);
  options.clock_connect = flag_or(flags.clock, referee.clock_connect);
  options.pub_bind = flag_or(flags.pub, referee.pub_bind);
  options.cmd_bind = flag_or(flags.cmd, referee.cmd_bind);
  options.state_republish_s = referee.state_republish_s;
  options.frame_time.max_age_ns = static_cast<std::int64_t>(referee.max_frame_age_s * 1e9);
  options.cameras_connect = flags.cameras.empty() ? referee.cameras : flags.cameras;
  options.tracking = flag_or(flags.tracking, referee.tracking);
  if (options.tracking != "auto" && !tracking_from_string(options.tracking)) {
    spdlog::error("--tracking: expected auto, kalman or camera, got {}", options.tracking);
    return 2;
  }
  auto zmq = ZmqSettings::parse(cfg->services.value("zmq", Json()));
  if (!zmq) {
    spdlog::error("services.json: {}", zmq.error().message);
    return 2;
  }
  options.zmq = *zmq;
  if (!flags.replay.empty() && (flags.round > 0 || !flags.parts.empty()))
    return run_replay(flags, *cfg);
  if (!flags.replay.empty()) return run_rescore(flags, *cfg);
  if (*history) return run_history(journal, flags.history_json, cfg->rules);
  if (*standings) return run_standings(flags, journal, *cfg);

  options.journal = journal;
  options.new_journal = flags.new_journal;
  options.journal_sync =
      flags.journal_sync_every_change ? JournalSync::EveryChange : JournalSync::ScoreChanges;
  options.teams = cfg->teams;
  auto curve = curve_options(flags, referee, cfg->services);
  if (!curve) {
    spdlog::error("{}", curve.error().message);
    return 2;
  }
  options.curve = *curve;
  install_shutdown_handlers();
  return run_service(options, cfg->field, cfg->rules);
}
