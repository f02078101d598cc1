// raf-ctl: the operators' command line for the referee's and the clock's
// command sockets.
//   raf-ctl [--referee EP] [--clock EP] [--as NAME | --key FILE --referee-key FILE
//           --clock-key FILE | --insecure] <command> [args]
//   raf-ctl keygen --setup [--client NAME...]   the keys folder (raf/auth.hpp)
// Commands are sent with the client key clients/NAME.key of the keys folder
// (services.json auth.keys_dir; NAME "operator" unless --as), which the
// services journal as the operator.
// Trial, run and round commands go to the clock (which publishes clock.run,
// which the referee follows); --to referee sends them to the referee
// directly (no clock running). score and reset-run go to the referee;
// status goes to both. Prints each reply; exits non-zero on any error.
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <iostream>

#include "raf/auth.hpp"
#include "raf/command_server.hpp"
#include "raf/json_file.hpp"
#include "raf/runtime.hpp"

namespace {

using namespace raf;
using namespace std::chrono_literals;

struct Flags {
  CommonOptions common;
  std::string referee, clock;
  std::string key, referee_key, clock_key;
  std::string as = "operator";
  bool insecure = false;
  bool keygen_setup = false;
  std::vector<std::string> keygen_clients;
  std::string to;  // "", "referee" or "clock"
  int timeout_ms = 2000;
  // command arguments
  int round = 0;
  std::int64_t trial_id = 0;
  std::string parts;
  std::string team;
  std::string delta;
  std::string reason;
  std::string keygen_out;
};

// "tcp://*:5553" (a bind address) -> "tcp://127.0.0.1:5553" (where to connect).
std::string connect_endpoint(const std::string& bind) {
  const auto star = bind.find("://*:");
  if (star == std::string::npos) return bind;
  return bind.substr(0, star) + "://127.0.0.1:" + bind.substr(star + 5);
}

// services.json's auth section; a bad one is reported and the defaults kept
// (the command then fails on the missing keys, naming them).
AuthSettings auth_settings(const Flags& flags) {
  AuthSettings auth;
  if (auto doc = load_json_file(find_config_dir() / "services.json"); doc) {
    auto parsed = AuthSettings::parse(*doc);
    if (parsed)
      auth = *parsed;
    else
      std::cerr << "raf-ctl: services.json: " << parsed.error().message << "\n";
  }
  if (flags.insecure) auth.insecure = true;
  return auth;
}

std::string default_endpoint(const std::string& service, const char* fallback) {
  auto doc = load_json_file(find_config_dir() / "services.json");
  if (!doc || !doc->contains(service)) return fallback;
  const auto& s = (*doc)[service];
  if (!s.contains("cmd_bind") || !s["cmd_bind"].is_string()) return fallback;
  return connect_endpoint(s["cmd_bind"].get<std::string>());
}

Result<std::optional<CurveClientOptions>> curve_for(const Flags& flags,
                                                    const std::string& server_key_file,
                                                    const char* which) {
  if (flags.key.empty()) return client_curve(auth_settings(flags), which, flags.as);
  if (server_key_file.empty()) {
    return make_error(std::string("--key needs --") + which +
                      "-key FILE (the server's public key) too");
  }
  auto mine = load_key_pair(flags.key);
  if (!mine) return mine.error();
  auto server = load_public_keys(server_key_file);
  if (!server) return server.error();
  if (server->size() != 1) return make_error(server_key_file + ": want exactly one public key");
  return std::optional<CurveClientOptions>{CurveClientOptions{*mine, server->front()}};
}

struct Target {
  std::string name;  // "referee" or "clock"
  std::string endpoint;
  std::string server_key_file;
};

// Sends one command and prints the reply; true when the reply is ok.
bool send(const Flags& flags, const Target& target, const std::string& command, const Json& args) {
  auto curve = curve_for(flags, target.server_key_file, target.name.c_str());
  if (!curve) {
    std::cerr << "raf-ctl: " << curve.error().message << "\n";
    return false;
  }
  proto::CommandRequest req;
  req.seq = 1;
  req.stamp_ns = wall_ns();
  req.id = "ctl-" + std::to_string(::getpid()) + "-" + std::to_string(mono_ns() % 1000000000);
  req.command = command;
  req.args = args;
  auto reply =
      send_command(target.endpoint, req, std::chrono::milliseconds(flags.timeout_ms), *curve);
  if (!reply) {
    std::cerr << "raf-ctl: " << target.name << ": " << reply.error().message << "\n";
    return false;
  }
  Json out = {{"to", target.name}, {"ok", reply->ok}};
  if (reply->error) out["error"] = *reply->error;
  if (!reply->result.empty()) out["result"] = reply->result;
  std::cout << out.dump(2) << "\n";
  if (!reply->ok)
    std::cerr << "raf-ctl: " << target.name << ": " << reply->error.value_or("error") << "\n";
  return reply->ok;
}

// The keys folder's missing keys: the servers', the clock's signing key, and
// the clients' (operator and web unless --client is given).
int keygen_setup(const Flags& flags) {
  const auto auth = auth_settings(flags);
  const auto clients = flags.keygen_clients.empty() ? kDefaultClientNames : flags.keygen_clients;
  auto made = KeyFolder(auth.keys_dir).make_missing(clients);
  if (!made) {
    std::cerr << "raf-ctl keygen: " << made.error().message << "\n";
    return 1;
  }
  for (const auto& f : *made) std::cout << "made " << f.string() << "\n";
  std::cout << "keys in " << auth.keys_dir.string() << ": " << made->size()
            << " made, the rest kept"
            << "\n";
  return 0;
}

int keygen(const Flags& flags) {
  if (flags.keygen_setup) return keygen_setup(flags);
  auto keys = make_curve_keypair();
  if (!keys) {
    std::cerr << "raf-ctl keygen: " << keys.error().message << "\n";
    return 1;
  }
  if (flags.keygen_out.empty()) {
    std::cout << Json{{"public", keys->public_z85}, {"secret", keys->secret_z85}}.dump(2) << "\n";
    return 0;
  }
  const std::string pair_file = flags.keygen_out + ".key", pub_file = flags.keygen_out + ".pub";
  if (auto st = save_key_pair(pair_file, *keys); !st) {
    std::cerr << "raf-ctl keygen: " << st.error().message << "\n";
    return 1;
  }
  std::ofstream pub(pub_file, std::ios::trunc);
  pub << keys->public_z85 << "\n";
  if (!pub) {
    std::cerr << "raf-ctl keygen: " << pub_file << ": cannot write\n";
    return 1;
  }
  std::cout << "wrote " << pair_file << " (keep it secret) and " << pub_file
            << " (public: give it to the server's --allow list)\n";
  return 0;
}

Result<int> parse_delta(const std::string& text) {
  if (text == "+1" || text == "1") return 1;
  if (text == "-1") return -1;
  return make_error("score: the change must be +1 or -1, not '" + text + "'");
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"raf-ctl: operator commands for raf-referee and raf-clock", "raf-ctl"};
  Flags f;
  add_common_options(app, f.common);
  app.add_option("--referee", f.referee, "Referee command endpoint (default from services.json)");
  app.add_option("--clock", f.clock, "Clock command endpoint (default from services.json)");
  app.add_option("--as", f.as, "Your client key's name in the keys folder (clients/NAME.key)")
      ->capture_default_str();
  app.add_flag("--insecure", f.insecure,
               "Send without keys (only to services started with --insecure)");
  app.add_option("--key", f.key, "Your key pair file, instead of the keys folder's");
  app.add_option("--referee-key", f.referee_key, "The referee's public key file (with --key)");
  app.add_option("--clock-key", f.clock_key, "The clock's public key file (with --key)");
  app.add_option("--to", f.to, "Send trial/run/round/status commands only to this service")
      ->check(CLI::IsMember({"referee", "clock"}));
  app.add_option("--timeout-ms", f.timeout_ms, "How long to wait for a reply")
      ->capture_default_str();
  app.require_subcommand(1);
  app.fallthrough();

  auto* start_trial = app.add_subcommand("start-trial", "Start a 10-minute trial");
  start_trial->add_option("--round", f.round, "Round of the trial (default: the current one)");
  start_trial->add_option("--trial-id", f.trial_id, "Trial number (default: the next one)");
  start_trial->add_option("--team", f.team, "The team whose trial it is (a teams.json id)");
  app.add_subcommand("stop-trial", "Stop the trial (and its run)");
  auto* start_run = app.add_subcommand("start-run", "Start a run (the clock draws the parts)");
  start_run->add_option("--parts", f.parts, "The draw, ID:TYPE,... (only for --to referee)");
  start_run->add_option("--round", f.round, "Round (default: the current one)");
  app.add_subcommand("stop-run", "Stop the run");
  app.add_subcommand("next-round", "Go to the next round");
  auto* set_round = app.add_subcommand("set-round", "Set the round");
  set_round->add_option("round", f.round, "1, 2 or 3")->required()->check(CLI::Range(1, 3));
  auto* score = app.add_subcommand("score", "Change the score by +1 or -1, with a reason");
  score->add_option("delta,--delta", f.delta, "+1 or -1")->required();
  score->add_option("--reason", f.reason, "Why (kept in the journal)")->required();
  app.add_subcommand("reset-run", "Parts back to Unassigned, score 0; the run goes on");
  app.add_subcommand("status", "Show the referee's and the clock's state");
  auto* keygen_cmd = app.add_subcommand("keygen", "Make a CurveZMQ key pair");
  keygen_cmd->add_option("--out", f.keygen_out, "Write PREFIX.key and PREFIX.pub (default: print)");
  keygen_cmd->add_flag("--setup", f.keygen_setup,
                       "Make the keys folder's missing keys (services.json auth.keys_dir): the "
                       "servers', the clock's signing key and the clients'");
  keygen_cmd->add_option("--client", f.keygen_clients,
                         "With --setup: the clients to make keys for (default: operator, web)");

  // "-1" would read as an option: pass "score -1" on as "score --delta=-1".
  std::vector<std::string> args(argv + 1, argv + argc);
  for (std::size_t i = 0; i + 1 < args.size(); ++i) {
    if (args[i] == "score" && (args[i + 1] == "-1" || args[i + 1] == "+1")) {
      args[i + 1] = "--delta=" + args[i + 1];
      break;
    }
  }
  std::reverse(args.begin(), args.end());
  try {
    app.parse(args);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  spdlog::set_default_logger(spdlog::stderr_color_mt("ctl"));
  setup_logging(f.common.log_level);
  if (!f.common.config_dir.empty()) ::setenv("RAF_CONFIG_DIR", f.common.config_dir.c_str(), 1);

  const std::string command = app.get_subcommands().front()->get_name();
  if (command == "keygen") return keygen(f);

  const Target referee{
      "referee",
      f.referee.empty() ? default_endpoint("referee", "tcp://127.0.0.1:5553") : f.referee,
      f.referee_key};
  const Target clock{"clock",
                     f.clock.empty() ? default_endpoint("clock", "tcp://127.0.0.1:5562") : f.clock,
                     f.clock_key};
  const Target& match_target = f.to == "referee" ? referee : clock;

  Json args_json = Json::object();
  if (f.round > 0) args_json["round"] = f.round;
  if (f.trial_id > 0) args_json["trial_id"] = f.trial_id;
  if (!f.parts.empty()) args_json["parts"] = f.parts;
  if (!f.team.empty()) args_json["team"] = f.team;

  bool ok = true;
  if (command == "score") {
    auto delta = parse_delta(f.delta);
    if (!delta) {
      std::cerr << "raf-ctl: " << delta.error().message << "\n";
      return 2;
    }
    ok = send(f, referee, "score", {{"delta", *delta}, {"reason", f.reason}});
  } else if (command == "reset-run") {
    ok = send(f, referee, "reset_run", Json::object());
  } else if (command == "status") {
    if (f.to != "clock") ok = send(f, referee, "status", Json::object()) && ok;
    if (f.to != "referee") ok = send(f, clock, "status", Json::object()) && ok;
  } else {
    std::string wire = command;
    std::replace(wire.begin(), wire.end(), '-', '_');
    ok = send(f, match_target, wire, args_json);
  }
  return ok ? 0 : 1;
}
