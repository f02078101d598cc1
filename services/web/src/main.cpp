// raf-web: the browser view of the match. Subscribes to the referee, the
// clock and the camera, serves the pages, an event stream (/events) and the
// operator's commands (POST /api/command, with the operator token).
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <fstream>
#include <iostream>
#include <sstream>
#include <thread>

#include "raf/auth.hpp"
#include "raf/field.hpp"
#include "raf/json_file.hpp"
#include "raf/notify.hpp"
#include "raf/runtime.hpp"
#include "raf/web/commands.hpp"
#include "raf/web/field_view.hpp"
#include "raf/web/gateway.hpp"

namespace {

struct Flags {
  raf::CommonOptions common;
  std::string token_file;
  std::string www_dir;
  int port = -1;  // -1: from the config
  std::string bind;
  bool insecure = false;
};

// A relative token file is looked up from the working directory, like the
// services' journals.
raf::Result<std::string> read_token(const std::string& path) {
  std::ifstream in(path);
  if (!in) return raf::make_error("token file '" + path + "': cannot open");
  std::stringstream ss;
  ss << in.rdbuf();
  auto token = raf::web::token_from_file_text(ss.str());
  if (!token)
    return raf::make_error("token file '" + path + "': " + token.error().message,
                           token.error().code);
  return *token;
}

// Curve options for one command socket: none unless raf-web has a key pair
// and the server's public key is known.
// Curve options for one command socket: web.curve_client_key and the
// server's key when the config names them, else the keys folder's client
// key "web" (raf/auth.hpp); none when insecure.
raf::Result<std::optional<raf::CurveClientOptions>> curve_for(const raf::web::WebConfig& c,
                                                              const std::string& server_key,
                                                              const char* name,
                                                              const raf::AuthSettings& auth) {
  if (c.curve_client_key.empty() || server_key.empty()) return raf::client_curve(auth, name, "web");
  auto mine = raf::load_key_pair(c.curve_client_key);
  if (!mine) return raf::make_error("web.curve_client_key: " + mine.error().message);
  auto theirs = raf::load_public_keys(server_key);
  if (!theirs) return raf::make_error(std::string(name) + " server key: " + theirs.error().message);
  if (theirs->empty())
    return raf::make_error(std::string(name) + " server key: " + server_key + ": no key");
  return std::optional<raf::CurveClientOptions>{raf::CurveClientOptions{*mine, theirs->front()}};
}

raf::Result<raf::web::GatewayOptions> load_options(const Flags& flags) {
  auto dir = raf::find_config_dir(flags.common.config_dir);
  auto services = raf::load_json_file(dir / "services.json");
  if (!services) return services.error();
  auto rules = raf::load_rules(dir / "rules.json");
  if (!rules) return rules.error();
  auto config = raf::web::parse_web_config(*services, *rules, (dir / "services.json").string());
  if (!config) return config.error();
  auto field = raf::load_field(dir / "field.json");
  if (!field) return field.error();
  auto parts = raf::load_parts(dir / "parts.json");
  if (!parts) return parts.error();

  raf::web::GatewayOptions o;
  o.config = *config;
  if (flags.port >= 0) o.config.http_port = flags.port;
  if (!flags.bind.empty()) o.config.http_bind = flags.bind;
  auto zmq = raf::ZmqSettings::parse(services->is_object() ? services->value("zmq", raf::Json())
                                                           : raf::Json());
  if (!zmq) return raf::make_error((dir / "services.json").string() + ": " + zmq.error().message);
  o.zmq = *zmq;
  o.www_dir = raf::web::find_www_dir(flags.www_dir.empty() ? o.config.www_dir : flags.www_dir);
  o.field = raf::web::field_view(*field, *parts);
  auto auth = raf::auth_settings(*services, flags.insecure,
                                 "raf-web sends commands without a key and believes unsigned "
                                 "clock datagrams:");
  if (!auth) return auth.error();
  auto referee_curve = curve_for(o.config, o.config.referee_server_key, "referee", *auth);
  if (!referee_curve) return referee_curve.error();
  o.referee_curve = *referee_curve;
  auto clock_curve = curve_for(o.config, o.config.clock_server_key, "clock", *auth);
  if (!clock_curve) return clock_curve.error();
  o.clock_curve = *clock_curve;
  auto display_key = raf::clock_verify_key(*auth);
  if (!display_key) return display_key.error();
  o.clock_display_key = *display_key;
  std::string token_file = flags.token_file.empty() ? o.config.token_file : flags.token_file;
  if (!token_file.empty()) {
    auto token = read_token(token_file);
    if (!token) return token.error();
    o.token = *token;
  }
  return o;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"raf-web: the clock, the field and the score in a browser (HTTP + SSE)"};
  Flags flags;
  raf::add_common_options(app, flags.common);
  app.add_option("--token-file", flags.token_file,
                 "File holding the operator token (default: web.token_file); without a token "
                 "the pages are read-only and every command is refused");
  app.add_option("--www", flags.www_dir,
                 "Folder of the static pages (default: found like --config)");
  app.add_option("--port", flags.port, "HTTP port (default: web.http_port; 0 picks a free one)");
  app.add_option("--bind", flags.bind, "HTTP address (default: web.http_bind)");
  app.add_flag("--insecure", flags.insecure,
               "No keys: commands sent plain, unsigned clock datagrams believed (tests only)");
  CLI11_PARSE(app, argc, argv);
  if (!raf::setup_logging(flags.common.log_level)) {
    std::cerr << "unknown log level '" << flags.common.log_level << "'\n";
    return 2;
  }
  raf::install_shutdown_handlers();

  auto options = load_options(flags);
  if (!options) {
    spdlog::error("{}", options.error().message);
    return 2;  // the configuration, like a bad flag
  }
  raf::web::Gateway gateway(std::move(*options));
  if (auto started = gateway.start(); !started) {
    spdlog::error("{}", started.error().message);
    return 1;
  }
  // The test harness and scripts read the real port from this line.
  std::cout << "raf-web listening on port " << gateway.http_port() << std::endl;
  raf::notify::ready("http on port " + std::to_string(gateway.http_port()));
  while (!raf::shutdown_requested()) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  spdlog::info("raf-web: stopping");
  raf::notify::stopping("stopping");
  gateway.stop();
  return 0;
}
