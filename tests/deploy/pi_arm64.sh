#!/usr/bin/env bash
# The Pi's arm64 image, built here and run under emulation (opt-in: the
# ctest deploy_pi_arm64_image exists only with -DRAF_ARM64_TESTS=ON; CI does
# not run it). scripts/images build --arch arm64 pi makes the arm64 root,
# cross-compiles raf-camera, raf-calibrate and raf-check against it, makes the
# arm64 base and the image. Then, in containers of that image (qemu-user):
#   - the programs are aarch64 ELF files and the container's machine is aarch64;
#   - each program starts (--help), and raf-check validates the shipped config;
#   - raf-camera on the simulator's static field gives the same parts as this
#     host's amd64 raf-camera on the same frames, to 0.5 mm;
#   - raf-calibrate on OpenCV's chessboard photos gives the same rms as amd64,
#     to 0.001 px.
set -euo pipefail
SRC=$(cd "$1" && pwd)
BUILD=$(cd "$2" && pwd)
DATA=${RAF_SHARED_DATA:-$SRC/../shared/data}
[ "$(id -u)" -eq 0 ] || { echo "SKIP: needs root (podman, mmdebstrap --format=directory)"; exit 77; }
arch-test arm64 >/dev/null 2>&1 || { echo "SKIP: arm64 programs do not run here: $(arch-test arm64 2>&1)"; exit 77; }
export CONTAINERS_CONF=$SRC/deploy/podman/containers.conf
WORK=$(mktemp -d /tmp/raf-pi-arm64.XXXXXX)
trap 'rm -rf "$WORK"' EXIT
fail() { echo "FAIL: $*"; exit 1; }

t0=$SECONDS
image=$(BUILD_DIR=$BUILD "$SRC/scripts/images" build --arch arm64 pi)
echo "pi_arm64: $image in $((SECONDS - t0)) s"
[ "$(podman image inspect --format '{{.Architecture}}' "$image")" = arm64 ] || fail "$image is not arm64"
run() { podman run --rm --arch arm64 --network host -v "$WORK:$WORK" "$image" "$@"; }

machine=$(run uname -m)
[ "$machine" = aarch64 ] || fail "the container's machine is $machine"
for p in raf-camera raf-calibrate raf-check; do
  podman run --rm --arch arm64 "$image" sh -c "head -c 20 /opt/raf/bin/$p" >"$WORK/$p.head"
  # ELF, 64-bit, e_machine 0xb7 (AArch64) at offset 18.
  [ "$(od -An -tx1 -j18 -N2 "$WORK/$p.head" | tr -d ' ')" = b700 ] || fail "$p is not an aarch64 program"
  t=$SECONDS
  run "$p" --help >/dev/null || fail "$p --help under emulation"
  echo "pi_arm64: $p is aarch64 and starts under emulation ($((SECONDS - t)) s)"
done
run raf-check --config /etc/raf >"$WORK/check.log" 2>&1 || { cat "$WORK/check.log"; fail "raf-check --config /etc/raf"; }

# The same frames through both architectures' camera.
host_camera=$(find "$BUILD/services" -maxdepth 2 -type f -name raf-camera -perm -u+x | head -1)
[ -n "$host_camera" ] || fail "no host raf-camera in $BUILD to compare with"
SCEN=scenarios/paper-static-binned.json
t=$SECONDS
run raf-camera --config /etc/raf --source "sim:/etc/raf/$SCEN" --max-frames 8 --jsonl "$WORK/arm64.jsonl" \
  >"$WORK/cam-arm64.log" 2>&1 || { tail "$WORK/cam-arm64.log"; fail "arm64 raf-camera"; }
arm_s=$((SECONDS - t))
t=$SECONDS
"$host_camera" --config "$SRC/config" --source "sim:$SRC/config/$SCEN" --max-frames 8 --jsonl "$WORK/amd64.jsonl" \
  >"$WORK/cam-amd64.log" 2>&1 || { tail "$WORK/cam-amd64.log"; fail "amd64 raf-camera"; }
echo "pi_arm64: 8 sim frames: arm64 under emulation $arm_s s, amd64 $((SECONDS - t)) s"
python3 - "$WORK/arm64.jsonl" "$WORK/amd64.jsonl" <<'PY' || exit 1
import json, sys
a, b = ([json.loads(l) for l in open(f) if l.strip()] for f in sys.argv[1:3])
if len(a) != len(b) or not a:
    sys.exit(f"FAIL: {len(a)} arm64 frames against {len(b)} amd64")
worst, parts = 0.0, 0
for fa, fb in zip(a, b):
    pa, pb = ({p["id"]: p for p in f["parts"]} for f in (fa, fb))
    if pa.keys() != pb.keys():
        sys.exit(f"FAIL: frame {fa['frame']}: parts {sorted(pa)} on arm64, {sorted(pb)} on amd64")
    for i in pa:
        worst = max(worst, abs(pa[i]["x"] - pb[i]["x"]), abs(pa[i]["y"] - pb[i]["y"]))
    parts += len(pa)
print(f"pi_arm64: {len(a)} frames, {parts} part sightings; largest arm64/amd64 difference {worst:.1e} mm")
if parts == 0:
    sys.exit("FAIL: no part seen")
if worst > 0.5:
    sys.exit("FAIL: arm64 and amd64 differ by more than 0.5 mm")
PY

# The same calibration through both.
boards="$DATA/opencv-samples/chessboard"
if [ -d "$boards" ]; then
  host_cal=$(find "$BUILD/services" -maxdepth 2 -type f -name raf-calibrate -perm -u+x | head -1)
  mkdir -p "$WORK/boards" && cp "$boards"/left*.jpg "$WORK/boards/"
  args=(--pattern chessboard --board 9x6 --square-mm 25 --images "$WORK/boards")
  t=$SECONDS
  run raf-calibrate "${args[@]}" --out "$WORK/arm64.yml" >"$WORK/cal-arm64.log" 2>&1 ||
    { tail "$WORK/cal-arm64.log"; fail "arm64 raf-calibrate"; }
  arm_s=$((SECONDS - t))
  "$host_cal" "${args[@]}" --out "$WORK/amd64.yml" >"$WORK/cal-amd64.log" 2>&1 || fail "amd64 raf-calibrate"
  ra=$(sed -n 's/^rms: *//p' "$WORK/arm64.yml")
  rb=$(sed -n 's/^rms: *//p' "$WORK/amd64.yml")
  echo "pi_arm64: calibration rms arm64 $ra px ($arm_s s under emulation), amd64 $rb px"
  python3 -c "import sys; sys.exit(0 if abs(float('$ra') - float('$rb')) < 1e-3 else 1)" ||
    fail "the two calibrations differ"
else
  echo "pi_arm64: no $boards: calibration not compared"
fi
echo "pi_arm64: ok in $((SECONDS - t0)) s"
