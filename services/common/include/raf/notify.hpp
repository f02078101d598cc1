// What the service manager hears: systemd's notify protocol (Type=notify
// units), through libsystemd's sd_notify. Every call is a no-op when
// NOTIFY_SOCKET is unset (a service run by hand, in a container, by a test),
// and safe from any thread. Part of raf_runtime.
#pragma once

#include <string>

namespace raf::notify {

// READY=1 with a STATUS= line: once the configuration is loaded and the
// sockets are bound, so that units ordered after this one find them.
void ready(const std::string& status);

// STATUS=: what the service is doing (systemctl status shows it). Sent only
// when the text changes, so a loop may call it at every iteration.
void status(const std::string& status);

// WATCHDOG=1: call at every iteration of the service's main loop, the one
// that does its work. Sent at most every quarter of the watchdog period
// (WATCHDOG_USEC, from the unit's WatchdogSec); when the loop is stuck the
// pings stop and systemd restarts the service.
//
// Test only: with RAF_TEST_WATCHDOG_STALL_AFTER_S=N in the environment, the
// call made N seconds after ready() blocks its loop, as a hung device read
// would, until a stop is requested. Never set it on a real service.
void watchdog();

// STOPPING=1 with a STATUS= line, when the service begins to stop.
void stopping(const std::string& status);

}  // namespace raf::notify
