# Test hosts in network namespaces on one bridge (sourced by the multi-host
# test). Everything is named with a per-run prefix and removed by
# netns_cleanup, which the caller traps on EXIT so that a failure cleans up too.
# Addresses are in 10.251.0.0/24 inside namespaces this test makes; no traffic
# leaves them.

NETNS_PREFIX=${NETNS_PREFIX:-raf$$}
NETNS_SWITCH=${NETNS_PREFIX}-sw
NETNS_HOSTS=()

netns_make_switch() {
  ip netns add "$NETNS_SWITCH"
  ip -n "$NETNS_SWITCH" link add br0 type bridge
  ip -n "$NETNS_SWITCH" link set br0 up
}

# netns_add_host NAME ADDRESS: a namespace NAME with eth0 at ADDRESS/24 on the bridge.
netns_add_host() {
  local name=$1 addr=$2 ns=${NETNS_PREFIX}-$1
  ip netns add "$ns"
  # IPv4 only: no IPv6 autoconfiguration chatter, so a host's traffic is its programs'.
  ip netns exec "$ns" sysctl -qw net.ipv6.conf.all.disable_ipv6=1 net.ipv6.conf.default.disable_ipv6=1
  ip link add "v${NETNS_PREFIX: -4}$name" type veth peer name eth0 netns "$ns"
  ip link set "v${NETNS_PREFIX: -4}$name" netns "$NETNS_SWITCH"
  ip -n "$NETNS_SWITCH" link set "v${NETNS_PREFIX: -4}$name" master br0 up
  ip -n "$ns" addr add "$addr/24" brd + dev eth0
  ip -n "$ns" link set eth0 up
  ip -n "$ns" link set lo up
  # 255.255.255.255 goes out of eth0 (the only interface with a route).
  ip -n "$ns" route add default dev eth0
  NETNS_HOSTS+=("$ns")
}

# netns_run NAME CMD...: runs CMD inside host NAME.
netns_run() {
  local ns=${NETNS_PREFIX}-$1
  shift
  ip netns exec "$ns" "$@"
}

netns_cleanup() {
  local ns
  for ns in "${NETNS_HOSTS[@]}" "$NETNS_SWITCH"; do
    # Kill whatever still runs inside, then remove the namespace.
    for pid in $(ip netns pids "$ns" 2>/dev/null); do kill -9 "$pid" 2>/dev/null || true; done
    ip netns delete "$ns" 2>/dev/null || true
  done
}
