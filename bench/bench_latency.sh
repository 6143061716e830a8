#!/usr/bin/env bash
# Latency benchmark (not a test): learner updates/s of the `fast` preset (batch 256, ~410 KB
# sample replies) with the replay, the learner and two actors on three namespace "hosts"
# (tools/netns_hosts.sh), at 0, 20 and 50 ms added to every packet each host receives (netdelay
# through NFQUEUE: this kernel has no netem; delaying on receipt, not on sending, because a packet
# held in an OUTPUT queue still counts against its sender's socket buffer, which throttled the
# replay's 410 KB replies to one per ~3 delays and measured the emulator, not the link), for three
# settings:
#   cyclone   Cyclone's write-history high-water mark (500 KiB) and 2 sample requests in flight
#   defaults  Poise's defaults (dds.whc_high_kib 8192, the learner's --prefetch default)
#   tuned     dds.whc_high_kib 8192 and 8 requests in flight (--prefetch 8)
# The replay's rate limiter is off (updates are not paced by the actors), the actors are held to
# 300 env steps/s each so they do not take the learner's core. One row per run: updates/s over
# the measured window after the learner's first update.
#
# usage: bench/bench_latency.sh BIN_DIR [SECONDS=30] [DELAYS="0 20 50"] [SETTINGS="cyclone defaults tuned"]
# Needs root, ip netns, iptables and BIN_DIR/netdelay (built where libnetfilter-queue-dev is).
set -euo pipefail
BIN=${1:?usage: bench_latency.sh BIN_DIR [SECONDS] [DELAYS] [SETTINGS]}
SECS=${2:-30}
DELAYS=${3:-"0 20 50"}
SETTINGS=${4:-"cyclone defaults tuned"}
ROOT=$(cd "$(dirname "$0")/.." && pwd)
source "$ROOT/tools/netns_hosts.sh"
netns_require
[ -x "$BIN/netdelay" ] || { echo "no $BIN/netdelay (install libnetfilter-queue-dev and rebuild)"; exit 2; }
command -v iptables > /dev/null || { echo "no iptables (Debian iptables)"; exit 2; }

WORK=$(mktemp -d /tmp/poise_bench_latency.XXXXXX)
PIDS=()
stopAll() {
  for p in "${PIDS[@]}"; do kill -TERM "$p" 2> /dev/null || true; done
  for p in "${PIDS[@]}"; do wait "$p" 2> /dev/null || true; done
  PIDS=()
  netns_hosts_down
}
trap 'stopAll; rm -rf "$WORK"' EXIT

updates() { /usr/bin/python3 -c "import json,sys; print(json.load(open(sys.argv[1])).get('updates', 0))" "$WORK/learner.json" 2> /dev/null || echo 0; }

PRESET="$ROOT/configs/fast.yaml"
NET=(--dds-interface eth0 --dds-peers 10.231.0.1,10.231.0.2,10.231.0.3)
printf "%-8s %-9s %12s  %s\n" "delay" "settings" "updates/s" "(window, updates)"
for delay in $DELAYS; do
  for setting in $SETTINGS; do
    case $setting in
      cyclone) extra=(--set dds.whc_high_kib=500); prefetch=(--prefetch 2) ;;
      defaults) extra=(); prefetch=() ;;
      tuned) extra=(); prefetch=(--prefetch 8) ;;
      *) echo "unknown setting $setting"; exit 2 ;;
    esac
    rm -rf "${WORK:?}"/*
    netns_hosts_up "poise_lat_$$" 3
    if [ "$delay" != 0 ]; then
      export NETNS_DELAY_LOG="$WORK/netdelay.log"
      for i in 1 2 3; do netns_delay "$i" 1 "$delay" "$BIN/netdelay"; done
    fi
    ip netns exec "${NETNS_HOSTS[0]}" "$BIN/poise-replay" --domain 3 --config "$PRESET" "${NET[@]}" "${extra[@]}" \
      --set rate.samples_per_insert=0 --set rate.min_size=2000 --stats "$WORK/replay.json" > "$WORK/replay.log" 2>&1 &
    PIDS+=($!)
    ip netns exec "${NETNS_HOSTS[1]}" "$BIN/poise-learner" --domain 3 --preset "$PRESET" "${NET[@]}" "${extra[@]}" \
      "${prefetch[@]}" --set train.warmup_steps=2000 --out "$WORK/learner" --stats "$WORK/learner.json" > "$WORK/learner.log" 2>&1 &
    PIDS+=($!)
    for id in 1 2; do
      ip netns exec "${NETNS_HOSTS[2]}" "$BIN/poise-actor" --id $id --envs 1 --domain 3 --config "$PRESET" "${NET[@]}" "${extra[@]}" \
        --max-steps-per-s 300 --stats "$WORK/actor$id.json" > "$WORK/actor$id.log" 2>&1 &
      PIDS+=($!)
    done
    deadline=$((SECONDS + 180))
    while [ "$(updates)" -lt 50 ] && [ $SECONDS -lt $deadline ]; do sleep 1; done
    u0=$(updates); t0=$(date +%s.%N)
    sleep "$SECS"
    u1=$(updates); t1=$(date +%s.%N)
    rate=$(/usr/bin/python3 -c "print('%.1f' % (($u1 - $u0) / ($t1 - $t0)))")
    printf "%-8s %-9s %12s  (%.0f s, %d -> %d)\n" "${delay} ms" "$setting" "$rate" "$(/usr/bin/python3 -c "print($t1 - $t0)")" "$u0" "$u1"
    [ "$u0" -ge 50 ] || { echo "  (the learner never started: see below)"; tail -3 "$WORK"/learner.log "$WORK"/replay.log; }
    stopAll
    [ "$delay" != 0 ] && grep -h "packets delayed" "$WORK/netdelay.log" | sed 's/^/  /'
  done
done
