// What every executable shares: flags, logging, config lookup, shutdown, time.
#pragma once

#include <atomic>
#include <chrono>
#include <cstdint>
#include <filesystem>
#include <string>

namespace CLI {
class App;
}

namespace raf {

// Flags common to all executables: --config, --log-level, --version.
struct CommonOptions {
  std::string config_dir;  // empty: search (see find_config_dir)
  std::string log_level = "info";
};

// Adds --config DIR, --log-level and --version to an app.
void add_common_options(CLI::App& app, CommonOptions& options);

// Sets up spdlog with the given level name (trace..critical, off); false on a bad name.
bool setup_logging(const std::string& level);

// The configuration folder: the explicit one if given, else $RAF_CONFIG_DIR,
// ./config, <exe>/../share/raf/config, then the source tree's config/.
std::filesystem::path find_config_dir(const std::string& explicit_dir = "");

// Installs SIGINT/SIGTERM handlers that set a flag; services poll it with
// short timeouts so that they stop within a second. Polling it also tells
// systemd (Type=notify) that the service is ready and feeds its watchdog.
void install_shutdown_handlers();
bool shutdown_requested();
void request_shutdown();

// The system's time (system_time() in time_source.hpp), for mains and tools;
// services take a TimeSource instead, so that tests can drive them.
std::int64_t wall_ns();
std::int64_t mono_ns();

const char* version();

}  // namespace raf
