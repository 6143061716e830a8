#!/usr/bin/env bash
# The training service across hosts: three network namespaces ("hosts") joined by a bridge in a
# fourth, with addresses that exist only inside them (10.231.0.0/24), the replay on one, the
# learner on another, two actors on the third, each started with the project's own network flags
# (--dds-interface eth0 --dds-peers <the three addresses>). Checks that both actors' transitions
# reach the replay, the learner updates and both actors receive its weights; then takes the actors'
# link down for 10 s, checks that training resumes and that `poise stats` on one host summarises all
# four processes, stops everything and checks, per actor, that
# every transition it published was received or counted (published = received + unmatched) with
# no missing batch. Deletes the namespaces and every process it started, on every path.
#
# usage: tests/test_multihost.sh BIN_DIR [DOWN_SECONDS]   (POISE_MULTIHOST_NET: extra network flags)
# Needs root and `ip netns`; without them it prints SKIPPED and the reason and exits 77 (ctest
# reports the test as skipped, never as passed).
set -euo pipefail
BIN=${1:?usage: test_multihost.sh BIN_DIR [DOWN_SECONDS]}
DOWN_S=${2:-10}
ROOT=$(cd "$(dirname "$0")/.." && pwd)

source "$ROOT/tools/netns_hosts.sh"
netns_require

WORK=$(mktemp -d /tmp/poise_multihost.XXXXXX)
PIDS=()

cleanup() {
  for p in "${PIDS[@]}"; do kill -TERM "$p" 2> /dev/null || true; done
  for _ in $(seq 50); do
    alive=0
    for p in "${PIDS[@]}"; do kill -0 "$p" 2> /dev/null && alive=1; done
    [ $alive -eq 0 ] && break
    sleep 0.2
  done
  for p in "${PIDS[@]}"; do kill -KILL "$p" 2> /dev/null || true; done
  netns_hosts_down
  if [ "${KEEP:-0}" = 1 ]; then echo "logs kept in $WORK"; else rm -rf "$WORK"; fi
}
trap cleanup EXIT
fail() {
  echo "FAILED: $*"
  for f in "$WORK"/*.log; do echo "--- $f (tail)"; tail -5 "$f"; done
  KEEP=1
  exit 1
}

netns_hosts_up "poise_$$" 3
NS_R=${NETNS_HOSTS[0]}; NS_L=${NETNS_HOSTS[1]}; NS_A=${NETNS_HOSTS[2]}

NET=(--dds-interface eth0 --dds-peers 10.231.0.1,10.231.0.2,10.231.0.3)
# Extra network settings for experiments, e.g. POISE_MULTIHOST_NET="--set dds.lease_duration_s=10".
read -r -a extra <<< "${POISE_MULTIHOST_NET:-}"
NET+=("${extra[@]}")
PRESET="$ROOT/configs/fast.yaml"
SMALL=(--set learner.batch_size=32 --set train.warmup_steps=256)
DOMAIN=3

ip netns exec "$NS_R" "$BIN/poise-replay" --domain $DOMAIN --config "$PRESET" "${SMALL[@]}" "${NET[@]}" \
  --stats "$WORK/replay.json" > "$WORK/replay.log" 2>&1 &
PIDS+=($!); REPLAY=$!
ip netns exec "$NS_L" "$BIN/poise-learner" --domain $DOMAIN --preset "$PRESET" "${SMALL[@]}" --set learner.hidden=32,32 \
  "${NET[@]}" --out "$WORK/learner" --stats "$WORK/learner.json" > "$WORK/learner.log" 2>&1 &
PIDS+=($!); LEARNER=$!
ACTORS=()
for id in 1 2; do
  ip netns exec "$NS_A" "$BIN/poise-actor" --id $id --envs 1 --domain $DOMAIN --config "$PRESET" "${NET[@]}" \
    --stats "$WORK/actor$id.json" > "$WORK/actor$id.log" 2>&1 &
  PIDS+=($!); ACTORS+=($!)
done

# Reads the stats files and prints one line; exits 0 when the condition given holds.
stats() {
  /usr/bin/python3 - "$WORK" "$1" << 'EOF'
import json, sys
work, what = sys.argv[1], sys.argv[2]
def load(name):
    try:
        return json.load(open(f"{work}/{name}.json"))
    except (OSError, ValueError):
        return {}
r, l, a1, a2 = load("replay"), load("learner"), load("actor1"), load("actor2")
got = r.get("per_actor", {})
line = "received %s/%s, updates %s, weights at the actors v%s/v%s" % (
    got.get("1", 0), got.get("2", 0), l.get("updates", 0), a1.get("policy_version", 0), a2.get("policy_version", 0))
if what == "started":
    ok = got.get("1", 0) > 0 and got.get("2", 0) > 0 and l.get("updates", 0) > 0 and a1.get("policy_version", 0) > 0 and a2.get("policy_version", 0) > 0
elif what.startswith("beyond:"):
    base = json.loads(what[7:])
    ok = all(got.get(k, 0) > v for k, v in base.items()) and l.get("updates", 0) > 0
elif what == "received":
    print(json.dumps({k: got.get(k, 0) for k in ("1", "2")}))
    sys.exit(0)
else:
    ok = True
print(line)
sys.exit(0 if ok else 1)
EOF
}
waitFor() {  # waitFor CONDITION SECONDS
  local deadline=$((SECONDS + $2))
  while [ $SECONDS -lt $deadline ]; do
    for p in "$REPLAY" "$LEARNER" "${ACTORS[@]}"; do kill -0 "$p" 2> /dev/null || fail "process $p exited early"; done
    if line=$(stats "$1"); then echo "  $line"; return 0; fi
    sleep 1
  done
  fail "not within $2 s: $(stats show || true)"
}

echo "[multihost] replay 10.231.0.1, learner 10.231.0.2, actors 10.231.0.3 (domain $DOMAIN)"
waitFor started 180
before=$(stats received)
echo "[multihost] actors' link down for $DOWN_S s"
ip -n "$NS_A" link set eth0 down
sleep "$DOWN_S"
ip -n "$NS_A" link set eth0 up
echo "[multihost] link up; waiting for both actors' transitions to arrive again"
waitFor "beyond:$before" 120

# One summary of the three hosts, gathered from the heartbeats by poise stats on the replay's host.
# A new participant discovers the other hosts' processes within a few seconds; on a loaded machine
# (CI runs two tests at once) one 3 s window can close first, so up to four windows.
summarise() {
ip netns exec "$NS_R" "$BIN/poise-stats" --domain $DOMAIN "${NET[@]}" --seconds 3 --out "$WORK/summary.json" > /dev/null ||
  fail "poise stats heard no process"
/usr/bin/python3 - "$WORK/summary.json" << 'EOF'
import json, sys
s = json.load(open(sys.argv[1]))
ok = len(s["replay"]) == 1 and len(s["learner"]) == 1 and sorted(s["actors"]) == ["1", "2"]
ok = ok and all(a["published"] > 0 and a["received"] > 0 for a in s["accounting"].values())
print("  poise stats: %d processes, %d actors; published %d, received %d, unmatched %d" % (
    s["totals"]["processes"], s["totals"]["actors"], s["totals"]["published"], s["totals"]["received"], s["totals"]["unmatched"]))
sys.exit(0 if ok else 1)
EOF
}
for attempt in 1 2 3 4; do
  summarise && break
  [ $attempt -eq 4 ] && fail "poise stats: not every process in the summary after 4 windows of 3 s"
done

# Stop the actors first with the replay draining (it admits every batch), then read the counts.
kill -USR1 "$REPLAY"
for p in "${ACTORS[@]}"; do kill -TERM "$p"; done
for p in "${ACTORS[@]}"; do
  for _ in $(seq 100); do kill -0 "$p" 2> /dev/null || break; sleep 0.2; done
  kill -0 "$p" 2> /dev/null && fail "actor $p did not stop within 20 s"
  wait "$p" || fail "actor $p exited with status $?"
done
sleep 3  # the replay takes what is still in flight, then writes its stats
/usr/bin/python3 - "$WORK" << 'EOF' || fail "transitions unaccounted for"
import json, sys, time
work = sys.argv[1]
time.sleep(0)
r = json.load(open(f"{work}/replay.json"))
bad = False
for id in ("1", "2"):
    a = json.load(open(f"{work}/actor{id}.json"))
    pub, unmatched = a["published_transitions"], a["unmatched_transitions"]
    got = r.get("per_actor", {}).get(id, 0)
    missing = r.get("missing_batches", {}).get(id, 0)
    print(f"  actor {id}: published {pub}, received {got}, counted unmatched {unmatched}, missing batches {missing}")
    if pub != got + unmatched or missing != 0:
        bad = True
sys.exit(1 if bad else 0)
EOF
echo "[multihost] ok: every published transition received or counted, no missing batch"
