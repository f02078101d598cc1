#!/usr/bin/env python3
"""The demo: the whole stack on a simulated Robot@Factory round-3 run.

Separate processes over real ZeroMQ and UDP on loopback: raf-camera reading
raf-sim frames of the paper's round-3 run, raf-referee, raf-clock, the clock's
terminal display, and recorders. It shows progress and ends with the final
score, each part's arrival time, and a folder with the detections log, the
referee journal, annotated frames and a report (position errors against the
simulator's ground truth, frame-to-score latency, each service's CPU time and
peak memory). Any process that fails ends the demo with a clear message and a
non-zero exit.

--speed N plays the world N times faster: the camera paces the scenario at N
times its frame rate and the referee's machine delay and placement dwell are
divided by N, so every stamp stays an honest wall-clock stamp. Times in the
report are converted back to the scenario's (match) seconds.
"""
import argparse
import json
import math
import os
import pathlib
import random
import shutil
import signal
import socket
import statistics
import subprocess
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent


def log(msg):
    print(msg, flush=True)


def ephemeral_range_start():
    """The first port of the kernel's ephemeral range (connect()'s source ports)."""
    try:
        low = int(pathlib.Path("/proc/sys/net/ipv4/ip_local_port_range").read_text().split()[0])
        return low if low > 11000 else 32768
    except (OSError, ValueError, IndexError):
        return 32768


_HANDED_OUT = set()


def free_port(kind):
    """A free 127.0.0.1 port for a child to bind, below the ephemeral range: one the kernel
    hands out there can be taken, before the child binds it, as the source port of another
    process's outgoing connection (the services started meanwhile connect their sockets), and the
    child then fails with "Address already in use". Never the same port twice in one demo."""
    rng, high = random.SystemRandom(), ephemeral_range_start()
    for _ in range(1000):
        port = rng.randrange(10000, high)
        if port in _HANDED_OUT:
            continue
        with socket.socket(socket.AF_INET, kind) as s:
            try:
                s.bind(("127.0.0.1", port))
            except OSError:
                continue
        _HANDED_OUT.add(port)
        return port
    raise DemoFailed("no free port on 127.0.0.1 below the ephemeral range")


def free_tcp_port():
    return free_port(socket.SOCK_STREAM)


def free_udp_port():
    return free_port(socket.SOCK_DGRAM)


# The time a camera takes from its start to its first frame (loading the scenario, building the
# renderer; about 1 s on a busy machine), with room to spare: with several cameras, their shared
# epoch is this far ahead of their start.
CAMERA_LEAD_S = 1.5


class DemoFailed(Exception):
    pass


class Process:
    def __init__(self, name, argv, log_path, expect_exit=False):
        self.name, self.argv, self.expect_exit = name, argv, expect_exit
        self.log_path = log_path
        self.log_file = open(log_path, "wb")
        self.popen = subprocess.Popen(argv, stdout=self.log_file, stderr=subprocess.STDOUT,
                                      stdin=subprocess.DEVNULL, cwd=ROOT)
        self.rusage = None
        self.returncode = None
        self.peak_rss_kb = 0

    def poll(self):
        """Reaps the process if it ended (keeping its rusage); returns its exit code or None."""
        if self.returncode is not None:
            return self.returncode
        pid, status, rusage = os.wait4(self.popen.pid, os.WNOHANG)
        if pid == 0:
            return None
        self.rusage = rusage
        self.returncode = os.waitstatus_to_exitcode(status)
        self.popen.returncode = self.returncode
        self.log_file.close()
        return self.returncode

    def sample_memory(self):
        """Peak resident memory of the running program (VmHWM: ru_maxrss would count the
        Python parent's image that the child had between fork and exec)."""
        if self.returncode is not None:
            return
        try:
            for line in open(f"/proc/{self.popen.pid}/status"):
                if line.startswith("VmHWM:"):
                    self.peak_rss_kb = max(self.peak_rss_kb, int(line.split()[1]))
        except (OSError, ValueError):
            pass

    def stop(self, timeout=None):
        timeout = timeout or startup_s(3.0)
        self.sample_memory()
        if self.poll() is not None:
            return
        self.popen.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.poll() is not None:
                return
            time.sleep(0.05)
        self.popen.kill()
        while self.poll() is None:
            time.sleep(0.05)

    def tail(self, n=15):
        try:
            return "\n".join(pathlib.Path(self.log_path).read_text(errors="replace").splitlines()[-n:])
        except OSError:
            return ""


class Stack:
    def __init__(self, out):
        self.out = out
        self.procs = {}

    def start(self, name, argv, expect_exit=False):
        proc = Process(name, [str(a) for a in argv], self.out / "logs" / f"{name}.log", expect_exit)
        self.procs[name] = proc
        return proc

    def check(self):
        for p in self.procs.values():
            p.sample_memory()
            code = p.poll()
            if code is not None and (not p.expect_exit or code != 0):
                raise DemoFailed(f"{p.name} exited with code {code}:\n{p.tail()}")

    def stop_all(self):
        for p in reversed(list(self.procs.values())):
            p.stop()


# --image: every program of the stack runs in its own container of that image
# (podman, host networking, the demo's folders mounted at the same paths).
CONTAINERS = {"image": None, "mounts": [], "names": []}


def startup_s(seconds):
    """A wait that includes starting a program: a container takes seconds to start on a busy machine."""
    return seconds * 4 if CONTAINERS["image"] else seconds


def program(name):
    """The argv prefix that runs one of the project's programs: the build's binary, or a container."""
    if not CONTAINERS["image"]:
        return [str(binary(name))]
    cname = f"raf-demo-{os.getpid()}-{len(CONTAINERS['names'])}-{name}"
    CONTAINERS["names"].append(cname)
    mounts = [a for m in CONTAINERS["mounts"] for a in ("-v", f"{m}:{m}")]
    return ["podman", "run", "--rm", "--network", "host", "--name", cname, *mounts, CONTAINERS["image"], name]


def remove_containers():
    """Containers whose podman client was killed can outlive it."""
    if CONTAINERS["names"]:
        subprocess.run(["podman", "rm", "--force", "--ignore", "--time", "0", *CONTAINERS["names"]],
                       capture_output=True, timeout=60)


def build_dir():
    return pathlib.Path(os.environ.get("BUILD_DIR", ROOT / "build")).resolve()


def binary(name):
    found = list((build_dir() / "services").glob(f"*/{name}"))
    if not found:
        raise DemoFailed(f"{name} is not built in {build_dir()} (run scripts/build)")
    return found[0]


def make_config(out, ports, speed, cameras=1):
    """A copy of config/ on free loopback ports, so the demo never collides with a running stack."""
    cfg = out / "config"
    shutil.copytree(ROOT / "config", cfg)
    services = json.loads((cfg / "services.json").read_text())
    services["camera"]["pub_bind"] = f"tcp://127.0.0.1:{ports['camera']}"
    ref = services["referee"]
    ref["detections_connect"] = f"tcp://127.0.0.1:{ports['camera']}"
    if cameras > 1:
        # The referee fuses every camera listed; each camera has its own id and port.
        ref["cameras"] = [f"tcp://127.0.0.1:{ports[camera_port(i)]}" for i in range(cameras)]
    ref["clock_connect"] = f"tcp://127.0.0.1:{ports['clock_pub']}"
    ref["pub_bind"] = f"tcp://127.0.0.1:{ports['referee_pub']}"
    ref["cmd_bind"] = f"tcp://127.0.0.1:{ports['referee_cmd']}"
    ref["journal"] = str(out / "referee.sqlite")
    clk = services["clock"]
    clk["referee_connect"] = f"tcp://127.0.0.1:{ports['referee_pub']}"
    clk["pub_bind"] = f"tcp://127.0.0.1:{ports['clock_pub']}"
    clk["cmd_bind"] = f"tcp://127.0.0.1:{ports['clock_cmd']}"
    clk["journal"] = str(out / "clock.sqlite")
    clk["broadcast"] = {"mode": "unicast", "address": "127.0.0.1", "port": ports["display"],
                        "targets": [{"address": "127.0.0.1", "port": ports["display"]}], "rate_hz": 10}
    clk["robot_udp_bind"] = "127.0.0.1"
    # Keys of the run's own (raf-ctl keygen --setup below): every command is authenticated and
    # every display datagram signed, as at a venue.
    services["auth"] = {"keys_dir": str(out / "keys"), "insecure": False}
    services["mechatag"]["operator_bind"] = f"tcp://127.0.0.1:{free_tcp_port()}"
    (cfg / "services.json").write_text(json.dumps(services, indent=2))
    rules = json.loads((cfg / "rules.json").read_text())
    rules["robot_protocol"]["port"] = ports["robot"]
    (cfg / "rules.json").write_text(json.dumps(rules, indent=2))
    for i in range(1, cameras):
        # The other cameras' folders: the same config, their own camera id and port.
        other = out / f"config-cam{i}"
        shutil.copytree(cfg, other)
        services["camera"]["pub_bind"] = f"tcp://127.0.0.1:{ports[camera_port(i)]}"
        services["camera"]["camera_id"] = f"cam{i}"
        (other / "services.json").write_text(json.dumps(services, indent=2))
    return cfg


def camera_port(i):
    return "camera" if i == 0 else f"camera{i}"


def camera_scenario(scenario, i):
    """Camera i's view of the run: the scenario itself for the first, else SCENARIO-corner-b.json beside it
    (the same run from the opposite corner)."""
    if i == 0:
        return scenario
    other = scenario.with_name(f"{scenario.stem}-corner-b.json")
    if not other.exists():
        raise DemoFailed(f"--cameras {i + 1}: no second view {other.name} beside {scenario.name}")
    return other


def make_keys(cfg):
    """The keys folder of services.json auth.keys_dir, its missing keys made (the servers', the clock's
    signing key, the operator's and raf-web's)."""
    r = subprocess.run([*program("raf-ctl"), "--config", str(cfg), "keygen", "--setup"],
                       capture_output=True, text=True, timeout=startup_s(30))
    if r.returncode != 0:
        raise DemoFailed(f"raf-ctl keygen --setup failed: {r.stdout}{r.stderr}")


def read_jsonl(path):
    out = []
    try:
        with open(path) as f:
            for line in f:
                line = line.strip()
                if line:
                    try:
                        out.append(json.loads(line))
                    except json.JSONDecodeError:
                        pass
    except FileNotFoundError:
        pass
    return out


def last_referee_state(tap_path):
    states = [r["msg"] for r in read_jsonl(tap_path) if r.get("topic") == "referee.state"]
    return states[-1] if states else None


def ctl(cfg, ports, *args):
    argv = [*program("raf-ctl"), "--config", cfg, "--clock", f"tcp://127.0.0.1:{ports['clock_cmd']}",
            "--referee", f"tcp://127.0.0.1:{ports['referee_cmd']}", *args]
    r = subprocess.run([str(a) for a in argv], capture_output=True, text=True, timeout=startup_s(10))
    if r.returncode != 0:
        raise DemoFailed(f"raf-ctl {' '.join(args)} failed: {r.stdout}{r.stderr}")
    return r.stdout


def wait_for(cond, timeout, what, stack):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        stack.check()
        if cond():
            return
        time.sleep(0.1)
    raise DemoFailed(f"timed out after {timeout:.0f} s waiting for {what}")


def parts_line(state):
    return "  ".join(f"{p['id']}:{p['color'][0]}/{p['state']}" for p in state.get("parts", []))


def percentile(values, q):
    if not values:
        return None
    values = sorted(values)
    k = min(len(values) - 1, max(0, int(round(q / 100.0 * (len(values) - 1)))))
    return values[k]


def latency_ms(referee_tap, detections_taps):
    """Capture stamp of a frame -> the referee's publication of the state it caused (first state per
    frame). The referee names the frame by the camera's numbering (last_frame), not by its stamp; the
    stamp comes from the detections recorded on the same host."""
    captured = {}
    for tap in detections_taps:
        for r in read_jsonl(tap):
            if r.get("topic") == "detections":
                m = r["msg"]
                captured[(m["camera_id"], m["frame"])] = m["t_capture_ns"]
    seen, lat = set(), []
    for r in read_jsonl(referee_tap):
        if r.get("topic") != "referee.state":
            continue
        m = r["msg"]
        f = m.get("last_frame")
        key = (f["camera_id"], f["frame"]) if f else None
        if key and key not in seen and key in captured:
            seen.add(key)
            lat.append((m["stamp_ns"] - captured[key]) / 1e6)
    return lat


def write_intrinsics_yaml(path, intr):
    k = [intr["fx"], 0, intr["cx"], 0, intr["fy"], intr["cy"], 0, 0, 1]
    d = intr.get("dist", [0, 0, 0, 0, 0])
    path.write_text(
        "%YAML:1.0\n---\n"
        f"image_width: {intr['width_px']}\nimage_height: {intr['height_px']}\n"
        "camera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n"
        f"   data: [ {', '.join(repr(float(v)) for v in k)} ]\n"
        "distortion_coefficients: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n"
        f"   data: [ {', '.join(repr(float(v)) for v in d)} ]\n")


def position_errors(out, scenario, detections_tap, cfg, frame_step):
    """Renders every frame_step-th frame with its ground truth, compares the camera's part positions
    for the same frames, and annotates those frames."""
    dets = {}
    for r in read_jsonl(detections_tap):
        if r.get("topic") == "detections":
            dets[r["msg"]["frame"]] = r["msg"]
    if not dets:
        return {"frames": 0}
    frames_dir = out / "frames"
    frames_dir.mkdir(exist_ok=True)
    last = max(dets)
    wanted = [f for f in range(0, last + 1, frame_step) if f in dets]
    for f in wanted:
        subprocess.run([*program("raf-sim"), "--config", str(cfg), "--scenario", str(scenario),
                        "--out", str(frames_dir), "--first", str(f), "--frames", "1"],
                       check=True, capture_output=True, timeout=120)
    errs_x, errs_y, seen, visible = [], [], 0, 0
    annotated_lines = []
    intrinsics = None
    for f in wanted:
        truth_files = sorted(frames_dir.glob(f"*{f:06d}.json"))
        if not truth_files:
            continue
        truth = json.loads(truth_files[0].read_text())
        intrinsics = truth.get("intrinsics", intrinsics)
        measured = {p["id"]: p for p in dets[f]["parts"] if p.get("smoothing") != "invalid"}
        for p in truth.get("parts", []):
            if not p.get("visible"):
                continue
            visible += 1
            if p["id"] in measured:
                seen += 1
                errs_x.append(abs(measured[p["id"]]["x_mm"] - p["x_mm"]))
                errs_y.append(abs(measured[p["id"]]["y_mm"] - p["y_mm"]))
        image = truth_files[0].with_suffix(".png").name
        annotated_lines.append(json.dumps(dict(dets[f], source_name=image)))
    result = {"frames": len(wanted), "visible_parts": visible, "detected_parts": seen,
              "mean_abs_x_mm": statistics.fmean(errs_x) if errs_x else None,
              "mean_abs_y_mm": statistics.fmean(errs_y) if errs_y else None,
              "max_abs_x_mm": max(errs_x) if errs_x else None,
              "max_abs_y_mm": max(errs_y) if errs_y else None}
    if intrinsics and annotated_lines:
        (out / "annotated.jsonl").write_text("\n".join(annotated_lines) + "\n")
        write_intrinsics_yaml(out / "intrinsics.yml", intrinsics)
        subprocess.run([*program("raf-annotate"), "--config", str(cfg), "--frames", str(frames_dir),
                        "--detections", str(out / "annotated.jsonl"), "--intrinsics",
                        str(out / "intrinsics.yml"), "--out", str(out / "annotated"), "--format", "png"],
                       capture_output=True, timeout=300)
    return result


def fused_errors(out, cfg, views, taps, referee_tap, frame_step):
    """Each camera's and the referee's fused part positions against the simulator's truth, on the
    frames where the referee published a state caused by the first camera's frame; and how often a part
    that one camera saw was reported by the referee."""
    states = {}
    for r in read_jsonl(referee_tap):
        m = r.get("msg", {})
        f = m.get("last_frame") if r.get("topic") == "referee.state" else None
        if f and f["camera_id"] == "cam0":
            states.setdefault(f["frame"], m)
    per_camera = [{r["msg"]["frame"]: r["msg"] for r in read_jsonl(t) if r.get("topic") == "detections"}
                  for t in taps]
    # The cameras skip frames when the machine is slow: the frames all of them and the referee have,
    # about one in frame_step of the run's.
    common = [f for f in sorted(states) if all(f in c for c in per_camera)]
    last = max(common, default=0)
    step = max(1, len(common) * frame_step // max(1, last))
    wanted = common[::step]
    errs = {f"cam{i}": [] for i in range(len(views))}
    errs["fused"] = []
    seen_by_one = reported = 0
    for f in wanted:
        truths = []
        for i, view in enumerate(views):
            d = out / f"truth-cam{i}"
            d.mkdir(exist_ok=True)
            subprocess.run([*program("raf-sim"), "--config", str(cfg), "--scenario", str(view), "--out", str(d),
                            "--first", str(f), "--frames", "1"], check=True, capture_output=True, timeout=120)
            truths.append({p["id"]: p for p in json.loads((d / f"frame_{f:06d}.json").read_text())["parts"]})
        fused = {p["id"]: p for p in states[f]["parts"] if p.get("seen_by")}
        for pid, truth in truths[0].items():
            measured = [per_camera[i][f] for i in range(len(views))]
            sightings = [next((p for p in m["parts"] if p["id"] == pid and p.get("smoothing") != "invalid"), None)
                         for m in measured]
            if any(s is not None for s in sightings):
                seen_by_one += 1
                reported += pid in fused
            if not all(s is not None for s in sightings) or pid not in fused:
                continue  # the errors on the parts every camera and the referee report
            for i, s in enumerate(sightings):
                # The camera's own measurement of that frame (what the referee fuses), not its smoothing.
                x = s["raw_x_mm"] if s.get("raw_x_mm") is not None else s["x_mm"]
                y = s["raw_y_mm"] if s.get("raw_y_mm") is not None else s["y_mm"]
                errs[f"cam{i}"].append(math.hypot(x - truth["x_mm"], y - truth["y_mm"]))
            errs["fused"].append(math.hypot(fused[pid]["x_mm"] - truth["x_mm"], fused[pid]["y_mm"] - truth["y_mm"]))
    # Every state a frame caused: does it track each part that frame saw?
    by_id = {f"cam{i}": c for i, c in enumerate(per_camera)}
    frames_checked = frames_complete = 0
    for r in read_jsonl(referee_tap):
        m = r.get("msg", {})
        f = m.get("last_frame") if r.get("topic") == "referee.state" and m.get("run_active") else None
        d = by_id.get(f["camera_id"], {}).get(f["frame"]) if f else None
        if d is None:
            continue
        saw = {p["id"] for p in d["parts"] if p.get("smoothing") != "invalid"}
        tracked = {p["id"] for p in m["parts"] if p.get("cov_mm2")}
        frames_checked += 1
        frames_complete += saw <= tracked
    mean = {k: (statistics.fmean(v) if v else None) for k, v in errs.items()}
    lines = [f"fusion: {len(wanted)} frames compared with the truth; parts one camera saw and the referee "
             f"reported: {reported} of {seen_by_one}",
             "fusion: mean position error " + ", ".join(f"{k} {fmt(v, ' mm')}" for k, v in mean.items()),
             f"fusion: states tracking every part of the frame that caused them: {frames_complete} of "
             f"{frames_checked}"]
    return {"frames": len(wanted), "seen_by_a_camera": seen_by_one, "reported": reported,
            "states_checked": frames_checked, "states_complete": frames_complete,
            "mean_error_mm": mean, "lines": lines}


def usage_of(proc):
    if proc.rusage is None:
        return None
    return {"cpu_s": round(proc.rusage.ru_utime + proc.rusage.ru_stime, 2),
            "peak_rss_mb": round(proc.peak_rss_kb / 1024.0, 1)}


def run(args):
    out = pathlib.Path(args.out or ROOT / "out" / time.strftime("demo-%Y%m%d-%H%M%S")).resolve()
    # A run's journal and logs must not mix with an earlier run's (the referee would resume it).
    if out.exists() and any(out.iterdir()):
        if not args.overwrite:
            raise DemoFailed(f"{out} is not empty (choose another --out, or --overwrite)")
        shutil.rmtree(out)
    (out / "logs").mkdir(parents=True, exist_ok=True)
    scenario = pathlib.Path(args.scenario).resolve()
    sc = json.loads(scenario.read_text())
    timing = sc.get("timing", {})
    speed = args.speed
    ports = {k: free_tcp_port() for k in ("camera", "referee_pub", "referee_cmd", "clock_pub", "clock_cmd")}
    ports.update({camera_port(i): free_tcp_port() for i in range(1, args.cameras)})
    ports.update(display=free_udp_port(), robot=free_udp_port())
    cfg = make_config(out, ports, speed, args.cameras)
    views = [camera_scenario(scenario, i) for i in range(args.cameras)]
    taps = [out / ("detections.jsonl" if i == 0 else f"detections-cam{i}.jsonl") for i in range(args.cameras)]
    rules = json.loads((cfg / "rules.json").read_text())
    machine_delay = timing.get("machine_processing_delay_s", rules["machine_processing_delay_s"])
    dwell = rules["placement_dwell_s"]
    draw = "".join(p["type"] for p in sorted(sc["parts"], key=lambda p: p.get("slot", p["id"])))
    log(f"demo: {sc.get('name', scenario.stem)}: {sc.get('description', '')}")
    log(f"demo: output in {out}; speed x{speed:g}; draw {draw}")

    if args.image:
        CONTAINERS.update(image=args.image, mounts=sorted({str(out), str(ROOT / "config"), str(scenario.parent)}))
        log(f"demo: each program in its own container of {args.image} (host network)")
    make_keys(cfg)
    stack = Stack(out)
    try:
        stack.start("referee", [*program("raf-referee"), "--config", cfg,
                                "--machine-delay-s", machine_delay / speed, "--dwell-s", dwell / speed])
        stack.start("clock", [*program("raf-clock"), "--config", cfg, "--fixed-draw", draw])
        stack.start("tap-referee", [*program("raf-tap"), "--connect", f"tcp://127.0.0.1:{ports['referee_pub']}",
                                    "--topic", "referee.", "--out", out / "referee.jsonl"])
        stack.start("tap-clock", [*program("raf-tap"), "--connect", f"tcp://127.0.0.1:{ports['clock_pub']}",
                                  "--topic", "clock.run", "--out", out / "clock.jsonl"])
        for i in range(args.cameras):
            stack.start("tap-detections" + (f"-cam{i}" if i else ""),
                        [*program("raf-tap"), "--connect", f"tcp://127.0.0.1:{ports[camera_port(i)]}",
                         "--topic", "detections", "--out", taps[i]])
        stack.start("display", [*program("raf-clock-display"), "--config", cfg, "--port", ports["display"],
                                "--bind", "127.0.0.1", "--plain", "--no-color"])
        wait_for(lambda: last_referee_state(out / "referee.jsonl") is not None, startup_s(15),
                 "the referee's first state", stack)
        ctl(cfg, ports, "start-trial", "--round", "3")
        ctl(cfg, ports, "start-run")
        wait_for(lambda: (last_referee_state(out / "referee.jsonl") or {}).get("run_active"), startup_s(10),
                 "the referee to follow the run start", stack)
        # Several cameras get one epoch: the wall-clock instant of the scenario's time 0, a moment
        # ahead so that each has started by then. Every camera stamps a simulated frame at the
        # instant it stands for on this one timeline (counted from each camera's own start, two
        # cameras stamped the same frame up to 118 ms apart). One camera counts from its start.
        lead_s = startup_s(CAMERA_LEAD_S) if args.cameras > 1 else 0.0
        epoch = ["--epoch-ns", time.time_ns() + int(lead_s * 1e9)] if args.cameras > 1 else []
        cameras = [stack.start("camera" + (f"-cam{i}" if i else ""),
                               [*program("raf-camera"), "--config", cfg if i == 0 else out / f"config-cam{i}",
                                "--source", f"sim:{views[i]}", "--speed", speed, *epoch],
                               expect_exit=True)
                   for i in range(args.cameras)]
        t0 = time.monotonic() + lead_s
        last_print = 0.0
        while any(camera.poll() is None for camera in cameras):
            stack.check()
            if time.monotonic() - last_print >= args.progress_s:
                last_print = time.monotonic()
                st = last_referee_state(out / "referee.jsonl") or {}
                frames = sum(1 for _ in open(out / "detections.jsonl")) if (out / "detections.jsonl").exists() else 0
                match_s = max(0.0, time.monotonic() - t0) * speed
                log(f"  match {match_s:6.1f} s / {sc.get('duration_s', 0):.0f} s  frames {frames:5d}  "
                    f"score {st.get('score', 0)}  {parts_line(st)}")
            time.sleep(0.1)
        stack.check()
        time.sleep(1.5)  # the last frames reach the referee
        ctl(cfg, ports, "stop-run")
        time.sleep(1.0)
        final = last_referee_state(out / "referee.jsonl")
        history = subprocess.run([*program("raf-referee"), "--config", str(cfg), "history"],
                                 capture_output=True, text=True, timeout=startup_s(10)).stdout
    finally:
        stack.stop_all()
        remove_containers()

    if final is None:
        raise DemoFailed("no referee state was recorded")
    log("")
    log(f"FINAL SCORE: {final['score']}  (expected {timing.get('expected_points', '?')})")
    for p in final["parts"]:
        arrival = p.get("arrival_s")
        shown = f"arrived at {arrival * speed:6.1f} s" if arrival is not None else "not delivered"
        log(f"  part {p['id']}: started {p['initial_type']} now {p['type']} {p['state']:<10} {p['points']} pt  {shown}")

    errors = position_errors(out, scenario, out / "detections.jsonl", cfg, args.truth_every)
    lat = latency_ms(out / "referee.jsonl", taps)
    if args.cameras > 1:
        fused = fused_errors(out, cfg, views, taps, out / "referee.jsonl", args.truth_every)
        for line in fused["lines"]:
            log(line)
    report = {
        "scenario": str(scenario), "speed": speed, "score": final["score"],
        "expected_score": timing.get("expected_points"),
        "parts": [{"id": p["id"], "initial_type": p["initial_type"], "type": p["type"], "state": p["state"],
                   "points": p["points"],
                   "arrival_match_s": None if p.get("arrival_s") is None else round(p["arrival_s"] * speed, 2)}
                  for p in final["parts"]],
        "position_error": errors,
        "cameras": args.cameras,
        "fusion": fused if args.cameras > 1 else None,
        "latency_ms": {"frames": len(lat), "median": statistics.median(lat) if lat else None,
                       "p99": percentile(lat, 99)},
        "processes": {name: usage_of(p) for name, p in stack.procs.items()},
        "image": args.image,
        "history": history,
    }
    (out / "report.json").write_text(json.dumps(report, indent=2))
    write_report_md(out, report)
    log("")
    log((out / "report.md").read_text())
    # The figures (score and parts over time, latency, camera pose, frames at the events).
    figures = subprocess.run([str(ROOT / "services" / "report" / "raf-report"), "match", str(out)],
                             capture_output=True, text=True, env=dict(os.environ, BUILD_DIR=str(build_dir())))
    if figures.returncode != 0:
        raise DemoFailed(f"raf-report match {out} failed:\n{figures.stderr}")
    log(f"report: {figures.stdout.strip()}")
    expected = timing.get("expected_points")
    if expected is not None and final["score"] != expected:
        raise DemoFailed(f"the run scored {final['score']}, the scenario expects {expected}")
    return 0


def fmt(v, unit=""):
    return "n/a" if v is None else (f"{v:.2f}{unit}" if isinstance(v, float) else f"{v}{unit}")


def write_report_md(out, r):
    e, lat = r["position_error"], r["latency_ms"]
    lines = [
        f"# Demo report: {pathlib.Path(r['scenario']).name} at speed x{r['speed']:g}", "",
        f"Final score **{r['score']}** (the scenario expects {r['expected_score']}).", "",
        "| part | started | now | state | points | arrival (match s) |", "|---|---|---|---|---|---|"]
    for p in r["parts"]:
        lines.append(f"| {p['id']} | {p['initial_type']} | {p['type']} | {p['state']} | {p['points']} | "
                     f"{fmt(p['arrival_match_s'])} |")
    lines += ["", "## Part positions against the simulator's ground truth",
              f"{e.get('frames', 0)} frames compared; {e.get('detected_parts', 0)} of {e.get('visible_parts', 0)} "
              f"visible parts detected.", "",
              f"- mean |error| x: {fmt(e.get('mean_abs_x_mm'), ' mm')}, y: {fmt(e.get('mean_abs_y_mm'), ' mm')}",
              f"- max |error| x: {fmt(e.get('max_abs_x_mm'), ' mm')}, y: {fmt(e.get('max_abs_y_mm'), ' mm')}",
              "", "## Frame-to-score latency",
              f"From a frame's capture stamp to the referee's publication of the state it caused, over "
              f"{lat['frames']} frames: median {fmt(lat['median'], ' ms')}, p99 {fmt(lat['p99'], ' ms')}.",
              "", "## Processes (CPU time and peak memory over the run)", "",
              "| process | CPU s | peak RSS MB |", "|---|---|---|"]
    if r.get("image"):
        lines[-2:-2] = [f"Each program ran in a container of {r['image']}: the figures are those of its podman "
                        "client, not of the program.", ""]
    for name, u in r["processes"].items():
        if u:
            lines.append(f"| {name} | {u['cpu_s']} | {u['peak_rss_mb']} |")
    lines += ["", "Files: `detections.jsonl`, `referee.jsonl`, `clock.jsonl`, `referee.sqlite` (the journal), "
              "`annotated/` (frames with markers, zones and part positions), `logs/`."]
    (out / "report.md").write_text("\n".join(lines) + "\n")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default=str(ROOT / "config" / "scenarios" / "round3.json"))
    ap.add_argument("--speed", type=float, default=4.0, help="play the match this many times faster (default 4)")
    ap.add_argument("--out", help="output folder (default out/demo-DATE)")
    ap.add_argument("--overwrite", action="store_true", help="remove a non-empty --out folder first")
    ap.add_argument("--truth-every", type=int, default=100, help="compare every Nth frame with ground truth")
    ap.add_argument("--image", help="run each program in its own podman container of this image "
                    "(host network; e.g. localhost/raf:dev from scripts/images build)")
    ap.add_argument("--progress-s", type=float, default=2.0, help="seconds between progress lines")
    ap.add_argument("--cameras", type=int, default=1, choices=(1, 2),
                    help="cameras over the field: 2 adds a raf-camera at the opposite corner "
                    "(SCENARIO-corner-b.json), both fused by the one referee")
    args = ap.parse_args()
    if args.speed <= 0:
        ap.error("--speed must be positive")
    try:
        return run(args)
    except DemoFailed as e:
        print(f"demo FAILED: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("demo interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
