// raf-clock: trial and run time, the part draw, the robots' UDP protocol and
// the display broadcast. Thin: flags, config, construct, run, stop on a signal.
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <iostream>

#include "raf/clock/service.hpp"
#include "raf/runtime.hpp"

int main(int argc, char** argv) {
  CLI::App app{"RaF clock: trial and run time, part draw, robot UDP protocol, display broadcast"};
  raf::CommonOptions common;
  raf::add_common_options(app, common);
  raf::clock::ServiceOptions options;
  std::uint64_t seed = 0;
  auto* seed_opt = app.add_option(
      "--seed", seed,
      "Rehearsals only: a fixed draw seed, shown on every display (default: services.json "
      "clock.draw_seed; absent: a new seed from the OS's random source each trial)");
  app.add_option("--fixed-draw", options.fixed_draw,
                 "Rehearsal: every run gets these part types, slot 1 first (e.g. BGGR) instead of "
                 "the random draw");
  app.add_option("--journal", options.journal,
                 "Journal file (default: services.json clock.journal)");
  app.add_flag("--insecure", options.insecure,
               "Without keys: commands open to anyone, display datagrams unsigned (tests only)");
  CLI11_PARSE(app, argc, argv);
  if (!raf::setup_logging(common.log_level)) {
    std::cerr << "unknown log level '" << common.log_level << "'\n";
    return 2;
  }
  if (*seed_opt) options.seed = seed;
  options.config_dir = raf::find_config_dir(common.config_dir);
  if (auto config = raf::clock::ClockService::check_config(options); !config) {
    spdlog::critical("raf-clock: {}", config.error().message);
    return 2;
  }
  raf::install_shutdown_handlers();
  auto service = raf::clock::ClockService::create(options);
  if (!service) {
    spdlog::critical("raf-clock: {}", service.error().message);
    return 1;
  }
  return (*service)->run();
}
