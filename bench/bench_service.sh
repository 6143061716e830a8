#!/usr/bin/env bash
# Service benchmarks: real poise-replay, poise-learner and poise-actor processes on
# loopback through `poise train`, each configuration for a fixed time, figures read back from
# the run's summary.json and stats files.
#   1. aggregate env steps/s with 1, 2 and 4 actors (rate limiter off, so the actors run free);
#   2. learner updates/s fed over DDS with the fast preset's networks (rate limiter off, replay
#      always ahead) next to the same Agent::update fed in-process (bench_learner, same batch);
#   3. median policy lag (how many updates behind the learner the actors act, sampled each
#      second by the launcher; and the median age of the sampled experience) and the observed
#      samples-per-insert with the rate limiter on (the configuration `poise train` uses);
#   4. replay insert rate (transitions/s received) and sample rate (rows/s served).
# Usage: bench/bench_service.sh [SECONDS_PER_RUN]   (default 40; needs a built build/)
set -euo pipefail
cd "$(dirname "$0")/.."
SECS=${1:-40}
BIN=build/bin
OUT=$(mktemp -d /tmp/poise_bench_service.XXXXXX)
PY=/usr/bin/python3
minutes=$($PY -c "print($SECS/60)")
run() {  # name, extra args...
  local name=$1; shift
  "$BIN/poise" train --out "$OUT/$name" --minutes "$minutes" --domain $((100 + RANDOM % 100)) "$@" > /dev/null 2> "$OUT/$name.log" || {
    echo "run $name failed:"; tail -5 "$OUT/$name.log"; exit 1; }
}
for n in 1 2 4; do run "actors$n" --actors "$n" --envs 1 --set rate.samples_per_insert=0; done
# Fed learner: steady-state rate between two readings of its stats (after start-up and warm-up,
# before the stop), evaluations off so only updates count.
"$BIN/poise" train --out "$OUT/fed" --minutes "$minutes" --domain $((100 + RANDOM % 100)) --actors 2 --envs 1 \
  --set rate.samples_per_insert=0 --actor-rate 2000 --set train.eval_every=1000000000 > /dev/null 2> "$OUT/fed.log" &
fed_pid=$!
sleep 10
u1=$($PY -c "import json; j=json.load(open('$OUT/fed/learner.json')); print(j['updates'], j['uptime_s'])")
sleep $((SECS - 14))
u2=$($PY -c "import json; j=json.load(open('$OUT/fed/learner.json')); print(j['updates'], j['uptime_s'])")
wait $fed_pid
run paced --actors 2 --envs 2
inproc=$("$BIN/bench_learner" --benchmark_filter='BM_FastUpdate/256' --benchmark_format=json 2>/dev/null |
  $PY -c "import json,sys; b=json.load(sys.stdin)['benchmarks']; print(b[0]['updates_per_s'] if b else 0)")
$PY - "$OUT" "$SECS" "$inproc" "$u1" "$u2" <<'PYEOF'
import json, sys, os
out, secs, inproc = sys.argv[1], float(sys.argv[2]), float(sys.argv[3])
(n1, t1), (n2, t2) = [map(float, a.split()) for a in sys.argv[4:6]]
def summ(n): return json.load(open(os.path.join(out, n, "summary.json")))
def stats(n, f): return json.load(open(os.path.join(out, n, f)))
print(f"| configuration | env steps/s (all actors) | learner updates/s | replay inserts/s | replay samples/s (rows) | median actor policy lag (updates) | median sampled-data age (updates) | observed samples per insert |")
print("| --- | --- | --- | --- | --- | --- | --- | --- |")
for n in ["actors1", "actors2", "actors4", "fed", "paced"]:
    s = summ(n); r = stats(n, "replay.json"); l = stats(n, "learner.json")
    el = s["elapsed_s"]
    rl = r.get("rate_limiter", {})
    label = {"actors1": "1 actor, limiter off", "actors2": "2 actors, limiter off", "actors4": "4 actors, limiter off",
             "fed": "2 actors at 2000 steps/s each, limiter off (learner always fed)",
             "paced": "2 actors x 2 envs, limiter on (default)"}[n]
    print(f"| {label} | {s['env_steps']/el:,.0f} | {l['updates']/max(l['uptime_s'],1e-9):,.1f} | "
          f"{r['inserted_since_start']/max(r['uptime_s'],1e-9):,.0f} | {r['samples_served']/max(r['uptime_s'],1e-9):,.0f} | "
          f"{s.get('actor_policy_lag_median', 0):.0f} | {l.get('policy_lag_median', 0):.0f} | {rl.get('observed_samples_per_insert', 0):.1f} |")
steady = (n2 - n1) / (t2 - t1)
print(f"learner fed over DDS (2 actors at 2000 steps/s, limiter and evaluations off), steady state between "
      f"{t1:.0f} s and {t2:.0f} s of its uptime: {steady:.1f} updates/s; the same Agent::update fed in-process "
      f"(bench_learner, fast networks, batch 256): {inproc:.1f} updates/s -> {100*steady/inproc if inproc else 0:.0f}%")
PYEOF
echo "runs kept in $OUT"
