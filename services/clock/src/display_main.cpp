// raf-clock-display: listens to the clock's UDP display datagrams and shows
// the time left in large digits, the round, run, score and the parts grid;
// "no signal" after 2 s of silence. --once / --plain print text lines.
#include <spdlog/spdlog.h>
#include <sys/ioctl.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <iostream>

#include "raf/auth.hpp"
#include "raf/clock/config.hpp"
#include "raf/clock/display.hpp"
#include "raf/json_file.hpp"
#include "raf/runtime.hpp"
#include "raf/udp.hpp"

namespace {

struct Options {
  int port = -1;  // -1: services.json clock.broadcast.port
  std::string bind = "0.0.0.0";
  std::string group;  // multicast group to join (default: the config's, in multicast mode)
  bool once = false;
  bool plain = false;
  bool no_color = false;
  double timeout_s = 3.0;
  double silence_s = 2.0;
  int interval_ms = 100;
  std::string clock_key;  // the clock's public signing key (default: the keys folder's)
  bool insecure = false;  // accept unsigned datagrams
};

// The key this display verifies with: --clock-key when given, else the keys
// folder's (services.json auth); nullopt when insecure.
raf::Result<std::optional<raf::VerifyKey>> display_verify_key(const raf::Json& services_root,
                                                              const Options& o) {
  if (!o.clock_key.empty() && !o.insecure) {
    auto key = raf::load_verify_key(o.clock_key);
    if (!key) return key.error();
    return std::optional<raf::VerifyKey>{*key};
  }
  auto auth =
      raf::auth_settings(services_root, o.insecure, "this display believes unsigned datagrams:");
  if (!auth) return auth.error();
  return raf::clock_verify_key(*auth);
}

int terminal_width() {
  winsize w{};
  if (::ioctl(STDOUT_FILENO, TIOCGWINSZ, &w) == 0 && w.ws_col > 20) return w.ws_col;
  return 80;
}

double seconds_since(std::int64_t mono) {
  return static_cast<double>(raf::mono_ns() - mono) / 1e9;
}

void print_plain(const raf::clock::DisplayView& v) {
  for (const auto& line : raf::clock::render_plain(v)) std::cout << line << "\n";
  std::cout << "---" << std::endl;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"RaF clock display: the clock's UDP broadcast on a terminal"};
  raf::CommonOptions common;
  raf::add_common_options(app, common);
  Options o;
  app.add_option("--port", o.port, "UDP port (default: services.json clock.broadcast.port)");
  app.add_option("--bind", o.bind, "Address to listen on")->capture_default_str();
  app.add_option("--group", o.group, "Multicast group to join (default: the config's)");
  app.add_flag("--once", o.once, "Print the first state received as text lines, then exit");
  app.add_flag("--plain", o.plain, "Print text lines (a block per interval) instead of a screen");
  app.add_flag("--no-color", o.no_color, "No ANSI colours");
  app.add_option("--timeout", o.timeout_s, "--once: give up after this many seconds")
      ->capture_default_str();
  app.add_option("--silence", o.silence_s, "Seconds without a datagram before 'no signal'")
      ->capture_default_str();
  app.add_option("--interval-ms", o.interval_ms, "Redraw interval")
      ->check(CLI::Range(10, 5000))
      ->capture_default_str();
  app.add_option(
      "--clock-key", o.clock_key,
      "The clock's public signing key (default: the keys folder's servers/clock.sign.pub)");
  app.add_flag("--insecure", o.insecure,
               "Believe unsigned datagrams (a clock run with --insecure)");
  CLI11_PARSE(app, argc, argv);
  if (!raf::setup_logging(common.log_level)) {
    std::cerr << "unknown log level '" << common.log_level << "'\n";
    return 2;
  }
  const auto dir = raf::find_config_dir(common.config_dir);
  auto services = raf::load_json_file(dir / "services.json");
  if (!services) {
    spdlog::critical("{}", services.error().message);
    return 1;
  }
  auto cfg = raf::clock::parse_services(*services, (dir / "services.json").string());
  if (!cfg) {
    spdlog::critical("{}", cfg.error().message);
    return 1;
  }
  auto verify = display_verify_key(*services, o);
  if (!verify) {
    spdlog::critical("raf-clock-display: {}", verify.error().message);
    return 2;
  }
  const std::uint16_t port = o.port >= 0 ? static_cast<std::uint16_t>(o.port) : cfg->broadcast.port;
  if (o.group.empty() && cfg->broadcast.mode == raf::clock::BroadcastMode::Multicast)
    o.group = cfg->broadcast.address;
  auto socket = raf::UdpSocket::bind(o.bind, port, /*reuse_address=*/true);
  if (!socket) {
    spdlog::critical("raf-clock-display: {}", socket.error().message);
    return 1;
  }
  if (!o.group.empty()) {
    if (auto st = socket->join_multicast(o.group); !st) {
      spdlog::critical("raf-clock-display: {}", st.error().message);
      return 1;
    }
  }
  spdlog::debug("listening on {}:{}", o.bind, socket->local_port());
  raf::install_shutdown_handlers();

  raf::clock::DatagramFilter filter;
  std::int64_t last_mono = 0;
  std::uint64_t bad = 0;
  const std::int64_t started = raf::mono_ns();
  std::int64_t next_draw = 0;
  const bool color = !o.no_color && !o.plain && ::isatty(STDOUT_FILENO);
  while (!raf::shutdown_requested()) {
    // Wait for the first datagram, then take what else is queued without waiting.
    auto wait = std::chrono::milliseconds(std::min(o.interval_ms, 100));
    for (int n = 0; n < 64; ++n, wait = std::chrono::milliseconds(0)) {
      auto dg = socket->receive(wait, 2048);
      if (!dg) break;
      auto d = raf::clock::read_display_datagram(dg->data, *verify);
      if (!d) {
        if (bad++ == 0) spdlog::warn("dropped a datagram (counted): {}", d.error().message);
        continue;
      }
      if (filter.offer(*d, raf::mono_ns())) last_mono = raf::mono_ns();
      if (o.once) break;
    }
    const double age = filter.latest() ? seconds_since(last_mono) : 1e9;
    const auto view = raf::clock::make_view(filter.latest(), age, o.silence_s);
    if (o.once) {
      if (filter.latest()) {
        print_plain(view);
        return 0;
      }
      if (seconds_since(started) > o.timeout_s) {
        print_plain(view);
        return 1;
      }
      continue;
    }
    if (raf::mono_ns() < next_draw) continue;
    next_draw = raf::mono_ns() + static_cast<std::int64_t>(o.interval_ms) * 1'000'000;
    if (o.plain) {
      print_plain(view);
    } else {
      std::cout << raf::clock::render_terminal(view, color, terminal_width()) << std::flush;
    }
  }
  return 0;
}
