#!/usr/bin/env bash
# Multi-host test (issue 7): three hosts in network namespaces on one bridge.
#   pi          10.251.0.1  raf-camera on simulator frames of the round-3 run
#   workstation 10.251.0.2  raf-referee and raf-clock (and raf-ctl to drive them)
#   display     10.251.0.3  raf-clock-display, listening to the UDP broadcast only
# The run must end with the right score on the display host. Namespaces and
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
json.dump(s, open(p, "w"), indent=2)
PY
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
ctl start-trial --round 3
ctl start-run

# The display host hears the broadcast: the run is on before the camera starts.
for _ in $(seq 50); do grep -q "run_active: yes" "$WORK/display.log" 2>/dev/null && break; sleep 0.1; done
grep -q "run_active: yes" "$WORK/display.log" || { echo "FAIL: the display host never saw the run start"; tail -20 "$WORK/display.log"; exit 1; }

echo "multihost: camera on the pi host, speed x$SPEED"
netns_run pi "$(bin raf-camera)" "${CFG[@]}" --source "sim:$SCENARIO" --speed "$SPEED" >"$WORK/camera.log" 2>&1 ||
  { echo "FAIL: raf-camera exited with an error"; tail -20 "$WORK/camera.log"; exit 1; }
sleep 2
ctl stop-run
sleep 1

score=$(grep '^score: ' "$WORK/display.log" | tail -1 | awk '{print $2}')
echo "multihost: the display host shows score ${score:-none} (expected $EXPECTED)"
if [ "$score" != "$EXPECTED" ]; then
  echo "--- display (last block)"; tail -25 "$WORK/display.log"
  echo "--- referee"; tail -20 "$WORK/referee.log"
  echo "--- camera"; tail -10 "$WORK/camera.log"
  exit 1
fi
# The display host only listened: it sent nothing to anyone.
tx=$(netns_run disp cat /sys/class/net/eth0/statistics/tx_packets)
echo "multihost: display host sent $tx packets"
[ "$tx" -le 3 ] || { echo "FAIL: the display host sent $tx packets"; exit 1; }
echo "multihost: ok"
