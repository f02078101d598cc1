#!/usr/bin/env python3
"""Every service talks to systemd as a Type=notify unit with a watchdog expects.

Each service runs with a NOTIFY_SOCKET of this test's own (a unix datagram
socket it binds, as systemd does) and WATCHDOG_USEC from its unit's WatchdogSec.
The test asserts:
  - READY=1 within 2 s of the start, with a STATUS= line (on a loaded
    machine, a later READY passes when the service itself used less than 1 s
    of CPU before it: it was starved, not slow);
  - WATCHDOG=1 pings, never WATCHDOG_USEC apart, while the loop runs;
  - with the test-only RAF_TEST_WATCHDOG_STALL_AFTER_S the main loop stalls
    and the pings stop (systemd would restart the service), while the
    process is still alive;
  - on SIGTERM, STOPPING=1 and exit code 0.

usage: notify_test.py [SERVICE...]   (default: all five; BUILD_DIR names the build)
"""
import json
import os
import pathlib
import signal
import socket
import subprocess
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "scripts"))
import demo  # noqa: E402  (the demo's config copy on free ports and its binary lookup)

# WATCHDOG_USEC is the unit's WatchdogSec; the pings are checked for a little
# more than one period after READY, then the loop stalls and they must stop.
STALL_AFTER_PERIODS = 1.2
READY_WITHIN_S = 2.0
READY_CPU_MAX_S = 1.0  # when READY is late: the service's own CPU time before it


def cpu_seconds(pid):
    """User + system CPU time of a running process, from /proc."""
    try:
        fields = pathlib.Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return float("nan")


def watchdog_s(name):
    """WatchdogSec of the service's unit in deploy/systemd."""
    unit = (ROOT / "deploy" / "systemd" / f"raf-{name}.service").read_text()
    value = next((line.split("=", 1)[1].strip() for line in unit.splitlines() if line.startswith("WatchdogSec=")),
                 None)
    if value is None or not value.rstrip("s").isdigit():
        raise SystemExit(f"raf-{name}.service: WatchdogSec '{value}' is not a whole number of seconds")
    return float(value.rstrip("s"))


def small_scenario(cfg):
    """The shipped static scenario at a quarter of the pixels: the camera's loop
    waits on the renderer, and a shared 2-core machine should not decide the test."""
    sc = json.loads((cfg / "scenarios" / "paper-static-binned.json").read_text())
    sc["camera"] = {"width_px": 820, "height_px": 616, "fx": 678.55, "fy": 678.55, "cx": 410.0, "cy": 308.0,
                    **{k: v for k, v in sc["camera"].items() if k != "profile"}}
    path = cfg / "scenarios" / "notify-small.json"
    path.write_text(json.dumps(sc))
    return path


def service_argv(name, cfg, work):
    port = demo.free_tcp_port()
    scenario = small_scenario(cfg) if name == "camera" else None
    argv = {
        "referee": ["raf-referee", "--config", cfg],
        "clock": ["raf-clock", "--config", cfg],
        "web": ["raf-web", "--config", cfg, "--port", "0", "--bind", "127.0.0.1"],
        "mechatag": ["raf-mechatag", "--config", cfg, "--bind", f"tcp://127.0.0.1:{port}"],
        "camera": ["raf-camera", "--config", cfg, "--source", f"sim:{scenario}", "--realtime", "--loop",
                   "--pub", f"tcp://127.0.0.1:{port}"],
    }[name]
    return [demo.binary(argv[0]), *argv[1:]]


class Listener:
    """The service manager's end: a datagram socket that records (time, fields) per message."""

    def __init__(self, path):
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.sock.bind(str(path))
        self.messages = []

    def drain(self, until, stop_at=None):
        while not (stop_at and self.first(stop_at) is not None):
            left = until - time.monotonic()
            if left <= 0:
                return
            self.sock.settimeout(left)
            try:
                data = self.sock.recv(4096)
            except socket.timeout:
                return
            fields = dict(line.split("=", 1) for line in data.decode().splitlines() if "=" in line)
            self.messages.append((time.monotonic(), fields))

    def first(self, key):
        return next((t for t, f in self.messages if key in f), None)

    def times(self, key, after=0.0, before=float("inf")):
        return [t for t, f in self.messages if key in f and after <= t <= before]


def check_service(name, out):
    work = out / name
    work.mkdir(parents=True)
    ports = {k: demo.free_tcp_port() for k in ("camera", "referee_pub", "referee_cmd", "clock_pub", "clock_cmd")}
    ports.update(display=demo.free_udp_port(), robot=demo.free_udp_port())
    cfg = demo.make_config(work, ports, 1.0)
    demo.make_keys(cfg)
    listener = Listener(work / "notify.sock")
    period = watchdog_s(name)
    stall_after_s = STALL_AFTER_PERIODS * period
    env = dict(os.environ, NOTIFY_SOCKET=str(work / "notify.sock"), WATCHDOG_USEC=str(int(period * 1e6)),
               RAF_TEST_WATCHDOG_STALL_AFTER_S=str(stall_after_s))
    env.pop("WATCHDOG_PID", None)
    log = open(work / "service.log", "wb")
    t0 = time.monotonic()
    proc = subprocess.Popen([str(a) for a in service_argv(name, cfg, work)], env=env, cwd=work,
                            stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
    problems = []
    try:
        listener.drain(t0 + READY_WITHIN_S, stop_at="READY")
        cpu_at_ready = cpu_seconds(proc.pid)
        ready = listener.first("READY")
        if ready is None:
            # Late. On a machine shared by many builds the wall clock says little:
            # the service passes if it was starved (used little CPU), not slow.
            listener.drain(t0 + 10, stop_at="READY")
            cpu_at_ready = cpu_seconds(proc.pid)
            ready = listener.first("READY")
            if ready is None:
                raise AssertionError(f"no READY=1 within 10 s (CPU {cpu_at_ready:.2f} s)")
            if cpu_at_ready > READY_CPU_MAX_S:
                raise AssertionError(f"READY=1 after {ready - t0:.2f} s and {cpu_at_ready:.2f} s of CPU "
                                     f"(expected within {READY_WITHIN_S} s, or {READY_CPU_MAX_S} s of CPU)")
        status = next((f["STATUS"] for t, f in listener.messages if "READY" in f), "")
        if not status:
            problems.append("READY=1 came without a STATUS= line")
        # Regular pings up to the stall, then none for 1.5 watchdog periods.
        stall_at = ready + stall_after_s
        listener.drain(stall_at + 1.5 * period)
        pings = listener.times("WATCHDOG", after=ready, before=stall_at)
        beats = [ready] + pings
        gaps = [b - a for a, b in zip(beats, beats[1:])]
        if len(pings) < 3:
            problems.append(f"{len(pings)} watchdog pings in {stall_after_s} s after READY (expected >= 3)")
        elif max(gaps) >= period:
            problems.append(f"longest gap between pings {max(gaps):.2f} s >= WATCHDOG_USEC (a restart)")
        late_pings = listener.times("WATCHDOG", after=stall_at + 0.5)
        if late_pings:
            problems.append(f"{len(late_pings)} pings after the loop stalled (the watchdog would never fire)")
        if proc.poll() is not None:
            problems.append(f"the stalled service exited (code {proc.returncode}) instead of hanging")
        proc.send_signal(signal.SIGTERM)
        try:
            code = proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            code = None
        listener.drain(time.monotonic() + 0.2)
        if listener.first("STOPPING") is None:
            problems.append("no STOPPING=1 on SIGTERM")
        if code != 0:
            problems.append(f"exit code {code} after SIGTERM (expected 0)")
        statuses = [f["STATUS"] for t, f in listener.messages if "STATUS" in f]
        print(f"{name}: READY after {ready - t0:.2f} s ({cpu_at_ready:.2f} s CPU), "
              f"{len(pings)} pings in {stall_after_s:.1f} s (WatchdogSec={period:g}, longest gap {max(gaps):.2f} s), {len(late_pings)} after the stall; "
              f"status '{status}' ... '{statuses[-1]}'")
    except AssertionError as e:
        problems.append(str(e))
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        log.close()
    if problems:
        tail = (work / "service.log").read_text(errors="replace").splitlines()[-10:]
        print(f"FAIL {name}: " + "; ".join(problems) + "\n  " + "\n  ".join(tail))
    return not problems


def main():
    names = sys.argv[1:] or ["referee", "clock", "web", "mechatag", "camera"]
    with tempfile.TemporaryDirectory(prefix="raf-notify-") as tmp:
        results = {n: check_service(n, pathlib.Path(tmp)) for n in names}
    failed = [n for n, ok in results.items() if not ok]
    print(f"{len(results) - len(failed)} passed, {len(failed)} failed")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
