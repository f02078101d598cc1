#!/usr/bin/env bash
# The deployment files mean what they say: the compose file parses with the
# right services per profile, every systemd unit verifies (Type=notify with a
# watchdog, restart on failure) and names a binary this build produces.
set -euo pipefail
SRC=$1
BUILD=$2
fail() { echo "FAIL: $*"; exit 1; }

cd "$SRC"
if command -v docker-compose >/dev/null; then
  # docker-compose 1.29 lists every service under `config --services`; read
  # each service's profiles from the resolved file instead.
  services_of() {
    docker-compose --profile "$1" config | python3 -c '
import sys, yaml
doc = yaml.safe_load(sys.stdin)
print(" ".join(sorted(n for n, s in doc["services"].items() if sys.argv[1] in s.get("profiles", []))) + " ")' "$1"
  }
  pi=$(services_of pi)
  ws=$(services_of workstation)
  [ "$pi" = "camera " ] || fail "pi profile runs '$pi', expected 'camera'"
  [ "$ws" = "clock mechatag referee web " ] || fail "workstation profile runs '$ws'"
  docker-compose --profile pi --profile workstation config -q || fail "compose config"
  echo "compose: pi -> $pi; workstation -> $ws"
else
  fail "docker-compose is missing (scripts/setup installs it)"
fi

tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
for unit in deploy/systemd/*.service; do
  name=$(basename "$unit")
  grep -q '^Type=notify$' "$unit" || fail "$name: not Type=notify"
  grep -q '^WatchdogSec=' "$unit" || fail "$name: no WatchdogSec"
  grep -q '^Restart=on-failure$' "$unit" || fail "$name: no Restart=on-failure"
  exe=$(sed -n 's|^ExecStart=/opt/raf/bin/\([^ ]*\).*|\1|p' "$unit")
  built=$(find "$BUILD/services" -maxdepth 2 -type f -name "$exe" -perm -u+x | head -1)
  [ -n "$built" ] || fail "$name: ExecStart names $exe, which this build does not produce"
  sed "s|/opt/raf/bin/$exe|$built|" "$unit" > "$tmp/$name"
  out=$(systemd-analyze verify "$tmp/$name" 2>&1 | grep -v -e "raf.*User" -e "^$" || true)
  [ -z "$out" ] || fail "$name: systemd-analyze verify: $out"
  echo "systemd: $name ok ($exe)"
done
