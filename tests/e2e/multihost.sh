#!/usr/bin/env bash
# Multi-host test: three hosts in network namespaces on one bridge.
#   pi          10.251.0.1  raf-camera on simulator frames of the round-3 run
#   workstation 10.251.0.2  raf-referee and raf-clock (and raf-ctl to drive them)
#   display     10.251.0.3  raf-clock-display, listening to the UDP broadcast only
# The namespaces share one clock, so the Pi's clock is made to differ with
# raf-camera's test-only stamp offset: the round-3 run is played four times,
# one trial each, with the Pi's stamps as they are, an hour ahead, an hour
# behind, and stepping 30 s ahead mid-run (an NTP step). Every run must end
# with the right score on the display host, each part's arrival must be the
# time of the camera frame that delivered it (within 0.1 s, whatever the
# stamps said), and near that of the run without offset (which frame
# completes a placement varies from run to run by itself). Namespaces and
# processes are removed on exit, also when the test fails.
set -euo pipefail
SRC=$(cd "$1" && pwd)
BUILD=$(cd "$2" && pwd)
SPEED=${RAF_E2E_SPEED:-4}
[ "$(id -u)" -eq 0 ] || { echo "SKIP: needs root for ip netns"; exit 77; }
ip netns list >/dev/null 2>&1 || { echo "SKIP: ip netns is not available"; exit 77; }

bin() { find "$BUILD/services" -maxdepth 2 -type f -name "$1" -perm -u+x | head -1; }
for b in raf-camera raf-referee raf-clock raf-clock-display raf-ctl; do
  [ -n "$(bin $b)" ] || { echo "FAIL: $b is not built"; exit 1; }
done

source "$SRC/tests/e2e/netns_lib.sh"
WORK=$(mktemp -d /tmp/raf-multihost.XXXXXX)
cleanup() {
  netns_cleanup
  if [ "${KEEP_WORK:-0}" = 1 ]; then echo "work folder: $WORK"; else rm -rf "$WORK"; fi
}
trap cleanup EXIT

netns_make_switch
netns_add_host pi 10.251.0.1
netns_add_host ws 10.251.0.2
netns_add_host disp 10.251.0.3

# The site's configuration: the workstation subscribes to the Pi's camera,
# the clock broadcasts on the LAN.
cp -r "$SRC/config" "$WORK/config"
python3 - "$WORK" <<'PY'
import json, sys
work = sys.argv[1]
p = f"{work}/config/services.json"
s = json.load(open(p))
s["camera"]["pub_bind"] = "tcp://10.251.0.1:5551"
s["referee"]["detections_connect"] = "tcp://10.251.0.1:5551"
s["referee"]["journal"] = f"{work}/referee.sqlite"
s["clock"]["journal"] = f"{work}/clock.sqlite"
s["clock"]["broadcast"].update(mode="broadcast", address="10.251.0.255", port=44833)
s["auth"] = {"keys_dir": f"{work}/keys", "insecure": False}
json.dump(s, open(p, "w"), indent=2)
PY
# The site's keys: commands authenticated, display datagrams signed.
"$(bin raf-ctl)" --config "$WORK/config" keygen --setup >/dev/null
SCENARIO="$SRC/config/scenarios/round3.json"
DELAY=$(python3 -c "import json;print(json.load(open('$SCENARIO'))['timing']['machine_processing_delay_s']/$SPEED)")
DWELL=$(python3 -c "import json;print(json.load(open('$SRC/config/rules.json'))['placement_dwell_s']/$SPEED)")
EXPECTED=$(python3 -c "import json;print(json.load(open('$SCENARIO'))['timing']['expected_points'])")
CFG=(--config "$WORK/config")

netns_run ws "$(bin raf-referee)" "${CFG[@]}" --machine-delay-s "$DELAY" --dwell-s "$DWELL" \
  >"$WORK/referee.log" 2>&1 &
netns_run ws "$(bin raf-clock)" "${CFG[@]}" --fixed-draw BGGR >"$WORK/clock.log" 2>&1 &
netns_run disp "$(bin raf-clock-display)" "${CFG[@]}" --plain --no-color --bind 0.0.0.0 --port 44833 \
  >"$WORK/display.log" 2>&1 &
sleep 1.5
ctl() { netns_run ws "$(bin raf-ctl)" "${CFG[@]}" "$@" >>"$WORK/ctl.log" 2>&1 || { echo "FAIL: raf-ctl $*"; cat "$WORK/ctl.log"; exit 1; }; }
FPS=$(python3 -c "import json;print(json.load(open('$SCENARIO'))['fps'])")
FRAMES=$(python3 -c "import json;s=json.load(open('$SCENARIO'));print(int(s['fps']*s['duration_s']))")

# One run of the scenario in a new trial; CASE names it, the rest are
# raf-camera's test-only stamp options.
TRIAL=0
run_case() {
  local name=$1
  shift
  TRIAL=$((TRIAL + 1))
  [ "$TRIAL" -gt 1 ] && ctl stop-trial
  ctl start-trial --round 3
  ctl start-run
  # The display host hears the broadcast: the run is on before the camera starts.
  local lines
  lines=$(wc -l <"$WORK/display.log")
  for _ in $(seq 50); do tail -n +"$lines" "$WORK/display.log" | grep -q "run_active: yes" && break; sleep 0.1; done
  tail -n +"$lines" "$WORK/display.log" | grep -q "run_active: yes" ||
    { echo "FAIL: $name: the display host never saw the run start"; tail -20 "$WORK/display.log"; exit 1; }
  echo "multihost: $name: camera on the pi host, speed x$SPEED $*"
  netns_run pi "$(bin raf-camera)" "${CFG[@]}" --source "sim:$SCENARIO" --speed "$SPEED" "$@" \
    >"$WORK/camera-$name.log" 2>&1 ||
    { echo "FAIL: $name: raf-camera exited with an error"; tail -20 "$WORK/camera-$name.log"; exit 1; }
  sleep 1
  ctl stop-run
  sleep 0.5
  local score
  score=$(grep '^score: ' "$WORK/display.log" | tail -1 | awk '{print $2}')
  echo "multihost: $name: the display host shows score ${score:-none} (expected $EXPECTED)"
  netns_run ws "$(bin raf-ctl)" "${CFG[@]}" --to referee status >"$WORK/status-$name.json" 2>>"$WORK/ctl.log" || true
  if [ "$score" != "$EXPECTED" ]; then
    echo "--- display (last block)"; tail -25 "$WORK/display.log"
    echo "--- referee"; tail -20 "$WORK/referee.log"
    echo "--- camera"; tail -10 "$WORK/camera-$name.log"
    exit 1
  fi
  CASES+=("$name")
}

CASES=()
run_case plain
run_case ahead-1h --test-stamp-offset-s=3600
run_case behind-1h --test-stamp-offset-s=-3600
run_case step-30s --test-stamp-step-s=30 --test-stamp-step-at-frame=$((FRAMES / 2))

# Arrivals from the referee's journal: each delivery's run time and the
# camera frame that completed it. The sim stamps frame F at F/(fps*speed)
# after its start, so `arrival - F/(fps*speed)` is when the camera started,
# in the referee's run time: the same for every delivery when no camera clock
# leaks into the times, whatever the stamps say.
python3 - "$WORK/referee.sqlite" "$FPS" "$SPEED" "$FRAMES" "$WORK" "${CASES[@]}" <<'PY' || exit 1
import json, sqlite3, statistics, sys
db, fps, speed, frames, work, cases = sys.argv[1], float(sys.argv[2]), float(sys.argv[3]), int(sys.argv[4]), sys.argv[5], sys.argv[6:]
frame_s = 1.0 / (fps * speed)  # one scenario frame in wall time
rows = sqlite3.connect(db).execute("SELECT body FROM events ORDER BY journal_seq, idx").fetchall()
trials, cur = {}, None
for (body,) in rows:
    e = json.loads(body)
    d = e.get("detail") or {}
    if e["type"] == "run_started":
        cur = trials.setdefault(d["trial_id"], {})
    elif cur is not None and e["type"] == "delivered":
        cur[e["part_id"]] = (e["run_time_s"], d["frame"])
fail, base = False, None
for trial, name in enumerate(cases, start=1):
    t = trials.get(trial, {})
    if len(t) != 4:
        print(f"FAIL: {name}: trial {trial}: expected 4 deliveries, got {t}"); fail = True; continue
    log = open(f"{work}/camera-{name}.log").read()
    sent = int(log.split("ended after ")[1].split()[0]) if "ended after " in log else frames
    interval_s = frames / max(1, sent) * frame_s  # the mean spacing of the frames it sent
    starts = {p: a - f * frame_s for p, (a, f) in t.items()}
    start = statistics.median(starts.values())
    status = json.load(open(f"{work}/status-{name}.json"))["result"]
    print(f"multihost: {name}: {sent} frames sent; the referee sees camera "
          f"{json.dumps(status.get('cameras', []))}")
    rel = {}
    for p, (a, f) in sorted(t.items()):
        rel[p] = a - start
        # The offset is the fastest path of the last 10 s: it moves with the
        # transport's jitter (measured up to 0.07 s off at x4 on a loaded
        # 2-core machine, with the Pi an hour off or stepping).
        ok = abs(starts[p] - start) <= 0.1
        print(f"multihost: {name}: part {p} arrival {a:.3f} s, its frame {f} at {rel[p]:.3f} s "
              f"after the camera's start ({starts[p] - start:+.3f}){'' if ok else '  <- FAIL'}")
        fail |= not ok
    if base is None:
        base = (name, rel, interval_s)
        continue
    for p, r in rel.items():
        # Which frame completes a placement varies from run to run without
        # any offset: the sim sends the frames it renders in time (a few
        # scenario frames apart, more on a loaded machine) and the camera's
        # smoothing settles over frames, not seconds; measured up to 1.3 s
        # at x4 on a loaded 2-core machine. A clock leaking into the times
        # moves arrivals by 30 s or an hour.
        tol = max(2.0, 2 * max(interval_s, base[2]))
        ok = abs(r - base[1][p]) <= tol
        print(f"multihost: {name}: part {p}: {r - base[1][p]:+.3f} s against {base[0]} "
              f"(within {tol:.3f} s){'' if ok else '  <- FAIL'}")
        fail |= not ok
sys.exit(1 if fail else 0)
PY

# The display host only listened: it sent nothing to anyone.
tx=$(netns_run disp cat /sys/class/net/eth0/statistics/tx_packets)
echo "multihost: display host sent $tx packets"
[ "$tx" -le 3 ] || { echo "FAIL: the display host sent $tx packets"; exit 1; }
echo "multihost: ok"
