#include "raf/runtime.hpp"

#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <csignal>
#include <cstdlib>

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
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

std::int64_t mono_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

const char* version() {
  return RAF_VERSION;
}

}  // namespace raf
