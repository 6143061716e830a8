#!/usr/bin/env bash
# The main job, all on this machine: installs what is missing, builds, prints the default robot's
# summary, trains through the distributed service for a few minutes (poise-replay, poise-learner
# and two poise-actor processes over DDS on loopback, `poise train`), evaluates the three shipped
# policies on the 300 held-out trials (paper Table I measure), raw and through the safety shield,
# each reproducing its committed models/*.eval.json: the IK service's second route
# (poise_fast_policy.bin), the residual on the classical base (poise_fast_residual_policy.bin) and
# the paper networks' (poise_paper_td3_policy.bin); then the classical yardsticks on the same trials; and
# serves one IK query through poise-ik-server with the `poise ik` client.
# TRAIN_MINUTES (default 3) sets the length of the training run. IK_ROBOT=CFG serves the IK query on
# another robot (refinement only, no policy: the shipped ones are the default robot's).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
bash scripts/build.sh
BIN=build/bin
$BIN/poise robot --robot models/poise_humanoid.yaml

run_dir=runs/main-job-$(date +%Y%m%d-%H%M%S)
$BIN/poise train --preset fast --actors 2 --envs 2 --minutes "${TRAIN_MINUTES:-3}" --out "$run_dir"
/usr/bin/python3 -c "
import json, sys
s = json.load(open('$run_dir/summary.json'))
e = s['evaluation']
print('service run: %d env steps received, %d learner updates, weights v%d, actors ended on %s, actor lag %.0f updates'
      % (s['env_steps_received'], s['learner']['updates'], s['learner']['weights_version'],
         [a['final_policy_version'] for a in s['actors']], s['actor_policy_lag_median']))
if e.get('available'):
    print('its policy after %d env steps: success %.0f%% / %.0f%% / %.0f%% at 1 / 2 / 5 cm (%s)'
          % (e['env_steps'], 100 * e['success_0.01'], 100 * e['success_0.02'], 100 * e['success_0.05'], s['policy_path']))
"

$BIN/poise eval --policy models/poise_fast_policy.bin --trials 300 --seed 7
echo "through the safety shield:"
$BIN/poise eval --policy models/poise_fast_policy.bin --trials 300 --seed 7 --shield
echo "the residual policy on the guarded yardstick (models/poise_fast_residual_policy.bin; level with its base trial by trial), raw and through the shield:"
$BIN/poise eval --policy models/poise_fast_residual_policy.bin --trials 300 --seed 7
$BIN/poise eval --policy models/poise_fast_residual_policy.bin --trials 300 --seed 7 --shield
echo "the paper's networks with TD3's critic and hindsight (models/poise_paper_td3_policy.bin), raw and through the shield:"
$BIN/poise eval --policy models/poise_paper_td3_policy.bin --trials 300 --seed 7
$BIN/poise eval --policy models/poise_paper_td3_policy.bin --trials 300 --seed 7 --shield
echo "the classical yardsticks on the same trials (poise eval --baseline dls; dls-balanced with its CoM step; dls-guarded also with its collision damper and limit step):"
$BIN/poise eval --baseline dls --trials 300 --seed 7
$BIN/poise eval --baseline dls-balanced --trials 300 --seed 7
$BIN/poise eval --baseline dls-guarded --baseline-limit-gain 0.75 --trials 300 --seed 7
echo "the residual policy's base alone (the guarded yardstick with its ramp on the summed step):"
$BIN/poise eval --baseline dls-guarded --baseline-limit-gain 0.75 --baseline-ramp-on sum --trials 300 --seed 7

# The IK service: a real server on a free loopback port, one query, then a clean stop.
port_file=$(mktemp)
ik_args=()
[ -n "${IK_ROBOT:-}" ] && ik_args=(--robot "$IK_ROBOT" --policy none)
$BIN/poise-ik-server --port 0 "${ik_args[@]}" > "$port_file" 2> "$run_dir/ik-server.log" &
server=$!
trap 'kill $server 2> /dev/null || true; rm -f "$port_file"' EXIT
for _ in $(seq 100); do grep -q listening "$port_file" && break; sleep 0.1; done
address=$(awk '/listening on/ {print $3}' "$port_file")
$BIN/poise ik --server "$address" --hand right --goal 0.15 -0.12 0.55
kill -TERM $server
wait $server
