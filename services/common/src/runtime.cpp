#include "raf/runtime.hpp"

#include "raf/notify.hpp"
#include "raf/time_source.hpp"

#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <csignal>
#include <cstdlib>
#include <mutex>
#include <thread>

#ifdef RAF_HAVE_SYSTEMD
#include <systemd/sd-daemon.h>
#endif

#ifndef RAF_VERSION
#define RAF_VERSION "0.0.0"
#endif
#ifndef RAF_SOURCE_CONFIG_DIR
#define RAF_SOURCE_CONFIG_DIR ""
#endif

namespace raf {

namespace {
std::atomic<bool> g_shutdown{false};

extern "C" void on_signal(int) {
  g_shutdown.store(true);
}

std::filesystem::path exe_dir() {
  std::error_code ec;
  auto p = std::filesystem::read_symlink("/proc/self/exe", ec);
  return ec ? std::filesystem::path() : p.parent_path();
}

bool looks_like_config(const std::filesystem::path& dir) {
  std::error_code ec;
  return std::filesystem::exists(dir / "field.json", ec);
}
}  // namespace

void add_common_options(CLI::App& app, CommonOptions& options) {
  app.add_option("--config", options.config_dir,
                 "Configuration folder (default: $RAF_CONFIG_DIR, ./config, the installed one)");
  app.add_option("--log-level", options.log_level, "trace, debug, info, warn, error, critical, off")
      ->capture_default_str();
  app.set_version_flag("--version", std::string("raf ") + version());
}

bool setup_logging(const std::string& level) {
  auto lvl = spdlog::level::from_str(level);
  if (lvl == spdlog::level::off && level != "off") return false;
  // Logs go to stderr: stdout carries what a program outputs (JSON lines,
  // the terminal display), and systemd's journal takes both.
  if (spdlog::default_logger()->name().empty()) {
    auto logger = spdlog::get("raf");
    spdlog::set_default_logger(logger ? logger : spdlog::stderr_color_mt("raf"));
  }
  spdlog::set_level(lvl);
  spdlog::set_pattern("%Y-%m-%dT%H:%M:%S.%e %^%l%$ [%n] %v");
  return true;
}

std::filesystem::path find_config_dir(const std::string& explicit_dir) {
  if (!explicit_dir.empty()) return explicit_dir;
  if (const char* env = std::getenv("RAF_CONFIG_DIR"); env && *env) return env;
  if (looks_like_config("config")) return std::filesystem::absolute("config");
  auto installed = exe_dir() / ".." / "share" / "raf" / "config";
  if (looks_like_config(installed)) return installed;
  return RAF_SOURCE_CONFIG_DIR;
}

void install_shutdown_handlers() {
  struct sigaction sa {};
  sa.sa_handler = on_signal;
  sigemptyset(&sa.sa_mask);
  sigaction(SIGINT, &sa, nullptr);
  sigaction(SIGTERM, &sa, nullptr);
  std::signal(SIGPIPE, SIG_IGN);
}

bool shutdown_requested() {
  return g_shutdown.load();
}
void request_shutdown() {
  g_shutdown.store(true);
}

std::int64_t wall_ns() {
  return system_time().wall_ns();
}

std::int64_t mono_ns() {
  return system_time().mono_ns();
}

const char* version() {
  return RAF_VERSION;
}

namespace notify {

namespace {

// The protocol is one KEY=value per line: a status must be one line.
std::string one_line(std::string text) {
  for (char& c : text)
    if (c == '\n' || c == '\r') c = ' ';
  return text;
}

// The process's one link to the service manager. The environment is read
// once; a mutex keeps the status de-duplication and the ping times whole
// when a service notifies from more than one thread.
class Notifier {
 public:
  // Never destroyed: a thread may still notify while exit() runs the
  // static destructors (a destroyed status string written to corrupts the
  // heap).
  static Notifier& get() {
    static Notifier* const instance = new Notifier;
    return *instance;
  }

  void send(const std::string& message) {
#ifdef RAF_HAVE_SYSTEMD
    if (enabled_) sd_notify(0, message.c_str());
#else
    (void)message;
#endif
  }

  void ready(const std::string& status) {
    std::lock_guard lock(mutex_);
    ready_mono_ = mono_ns();
    last_status_ = status;
    send("READY=1\nSTATUS=" + one_line(status));
  }

  void status(const std::string& status) {
    std::lock_guard lock(mutex_);
    if (status == last_status_) return;
    last_status_ = status;
    send("STATUS=" + one_line(status));
  }

  void watchdog() {
    if (stall_due()) stall();
    if (watchdog_ns_ <= 0) return;
    std::lock_guard lock(mutex_);
    const auto now = mono_ns();
    if (last_ping_mono_ != 0 && now - last_ping_mono_ < watchdog_ns_ / 4) return;
    last_ping_mono_ = now;
    send("WATCHDOG=1");
  }

  void stopping(const std::string& status) {
    std::lock_guard lock(mutex_);
    last_status_ = status;
    send("STOPPING=1\nSTATUS=" + one_line(status));
  }

 private:
  Notifier() {
    const char* socket = std::getenv("NOTIFY_SOCKET");
    enabled_ = socket && *socket;
#ifdef RAF_HAVE_SYSTEMD
    std::uint64_t usec = 0;
    // > 0 only when WATCHDOG_USEC is set (and WATCHDOG_PID, if set, is ours).
    if (enabled_ && sd_watchdog_enabled(0, &usec) > 0)
      watchdog_ns_ = static_cast<std::int64_t>(usec) * 1000;
#endif
    if (const char* stall = std::getenv("RAF_TEST_WATCHDOG_STALL_AFTER_S"); stall && *stall) {
      char* end = nullptr;
      const double s = std::strtod(stall, &end);
      if (end && *end == '\0' && s >= 0) stall_after_ns_ = static_cast<std::int64_t>(s * 1e9);
    }
  }

  // True once: the call that is to stall.
  bool stall_due() {
    if (stall_after_ns_ < 0) return false;
    std::lock_guard lock(mutex_);
    if (stalled_ || ready_mono_ == 0 || mono_ns() - ready_mono_ < stall_after_ns_) return false;
    stalled_ = true;
    return true;
  }

  static void stall() {
    spdlog::warn("RAF_TEST_WATCHDOG_STALL_AFTER_S: this loop stalls until a stop (test only)");
    while (!shutdown_requested()) std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }

  std::mutex mutex_;
  bool enabled_ = false;
  std::int64_t watchdog_ns_ = 0;      // 0: no watchdog asked for
  std::int64_t stall_after_ns_ = -1;  // test only; < 0: never
  bool stalled_ = false;
  std::int64_t ready_mono_ = 0;
  std::int64_t last_ping_mono_ = 0;
  std::string last_status_;
};

}  // namespace

void ready(const std::string& status) {
  Notifier::get().ready(status);
}
void status(const std::string& status) {
  Notifier::get().status(status);
}
void watchdog() {
  Notifier::get().watchdog();
}
void stopping(const std::string& status) {
  Notifier::get().stopping(status);
}

}  // namespace notify

}  // namespace raf
