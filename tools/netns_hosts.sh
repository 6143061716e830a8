# Sourced by tests/test_multihost.sh and bench/bench_latency.sh: "hosts" as network namespaces
# joined by a bridge in a namespace of its own, so nothing is added to the machine's network.
# Host i (1-based) is namespace ${NETNS_PREFIX}_h$i with interface eth0 at 10.231.0.$i/24; the
# addresses exist only inside these namespaces.
#   netns_hosts_up PREFIX N   creates them (NETNS_HOSTS lists the namespaces)
#   netns_hosts_down          deletes every namespace netns_hosts_up made (safe to call twice)
#   netns_delay HOST_INDEX QUEUE DELAY_MS NETDELAY_BIN   delays the packets host i receives on eth0
#                             (an NFQUEUE rule on INPUT and netdelay; NETNS_DELAY_PIDS lists the
#                             holders). On INPUT, not OUTPUT: a packet held on OUTPUT still counts
#                             against the sender's socket buffer, which no real link does.
NETNS_HOSTS=()
NETNS_SWITCH=""
NETNS_DELAY_PIDS=()

netns_hosts_up() {
  local prefix=$1 n=$2 i ns
  NETNS_SWITCH="${prefix}_switch"
  ip netns add "$NETNS_SWITCH"
  ip -n "$NETNS_SWITCH" link add br0 type bridge
  ip -n "$NETNS_SWITCH" link set br0 up
  for i in $(seq 1 "$n"); do
    ns="${prefix}_h$i"
    ip netns add "$ns"
    NETNS_HOSTS+=("$ns")
    ip -n "$ns" link add eth0 type veth peer name "port$i" netns "$NETNS_SWITCH"
    ip -n "$NETNS_SWITCH" link set "port$i" master br0 up
    ip -n "$ns" addr add "10.231.0.$i/24" dev eth0
    ip -n "$ns" link set eth0 up
    ip -n "$ns" link set lo up
  done
}

netns_delay() {
  local i=$1 queue=$2 delay=$3 bin=$4 ns="${NETNS_HOSTS[$(($1 - 1))]}"
  ip netns exec "$ns" iptables -A INPUT -i eth0 -j NFQUEUE --queue-num "$queue" --queue-bypass
  ip netns exec "$ns" "$bin" "$queue" "$delay" 2>> "${NETNS_DELAY_LOG:-/dev/null}" &
  NETNS_DELAY_PIDS+=($!)
}

netns_hosts_down() {
  local p ns
  for p in "${NETNS_DELAY_PIDS[@]}"; do kill -TERM "$p" 2> /dev/null || true; done
  for p in "${NETNS_DELAY_PIDS[@]}"; do wait "$p" 2> /dev/null || true; done
  NETNS_DELAY_PIDS=()
  for ns in "${NETNS_HOSTS[@]}" "$NETNS_SWITCH"; do
    [ -n "$ns" ] && ip netns delete "$ns" 2> /dev/null || true
  done
  NETNS_HOSTS=()
  NETNS_SWITCH=""
}

# Exits 77 (skipped) with the reason when network namespaces cannot be made here.
netns_require() {
  if [ "$(id -u)" -ne 0 ]; then echo "SKIPPED: needs root for ip netns (running as uid $(id -u))"; exit 77; fi
  command -v ip > /dev/null || { echo "SKIPPED: no ip command (Debian iproute2)"; exit 77; }
  local probe="poise_probe_$$"
  ip netns add "$probe" 2> /dev/null || { echo "SKIPPED: ip netns add failed (no permission for network namespaces here)"; exit 77; }
  ip netns delete "$probe"
}
