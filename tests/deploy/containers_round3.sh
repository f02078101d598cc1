#!/usr/bin/env bash
# The round-3 demo with every program in its own container (podman, host
# networking) of the workstation image built from this build: ends with 8.
# The demo runs with no build directory at all, so nothing can come from the
# host's binaries.
set -euo pipefail
SRC=$1
BUILD=$2
if [ "$(id -u)" -ne 0 ]; then
  echo "SKIP: podman here runs as root only (CI and these machines are root)"
  exit 77
fi
t0=$SECONDS
image=$(BUILD_DIR=$BUILD "$SRC/scripts/images" build workstation)
echo "image $image ready in $((SECONDS - t0)) s"
export CONTAINERS_CONF=$SRC/deploy/podman/containers.conf
out=$BUILD/artefacts/demo-containers
mkdir -p "$BUILD/artefacts"
t1=$SECONDS
BUILD_DIR=/nonexistent python3 "$SRC/scripts/demo.py" --image "$image" --speed 4 --out "$out" \
  --overwrite --progress-s 10 | tee "$BUILD/artefacts/demo-containers.log"
grep -q '^FINAL SCORE: 8 ' "$BUILD/artefacts/demo-containers.log" || { echo "FAIL: the score is not 8"; exit 1; }
echo "demo in containers in $((SECONDS - t1)) s; total $((SECONDS - t0)) s"
